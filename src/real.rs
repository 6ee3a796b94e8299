//! The precision the scalar reference runs at: `f32` (bit-matched to the packet path) or `f64`
//! (the ground truth of every accuracy report).
//!
//! Vectors are glam's `Vec3A` and `DVec3`. `dot` is written out here rather than taken from glam
//! so that its order of operations, `(x·x' + y·y') + z·z'`, is the one the 8-wide kernels use.

use glam::{DVec3, Vec3A};
use std::fmt::Debug;
use std::ops::{Add, Div, Mul, Neg, Sub};

/// A 3-vector of some `Real`.
pub trait Vec3R<R>:
    Copy
    + Debug
    + Send
    + Sync
    + Add<Output = Self>
    + Sub<Output = Self>
    + Neg<Output = Self>
    + Mul<R, Output = Self>
    + Mul<Self, Output = Self>
{
    fn new(x: R, y: R, z: R) -> Self;
    fn x(self) -> R;
    fn y(self) -> R;
    fn z(self) -> R;
}

macro_rules! impl_vec3r {
    ($v:ty, $r:ty) => {
        impl Vec3R<$r> for $v {
            #[inline]
            fn new(x: $r, y: $r, z: $r) -> Self {
                <$v>::new(x, y, z)
            }
            #[inline]
            fn x(self) -> $r {
                self.x
            }
            #[inline]
            fn y(self) -> $r {
                self.y
            }
            #[inline]
            fn z(self) -> $r {
                self.z
            }
        }
    };
}
impl_vec3r!(Vec3A, f32);
impl_vec3r!(DVec3, f64);

/// A floating-point type the scalar reference can run at.
pub trait Real:
    Copy
    + Debug
    + PartialOrd
    + Send
    + Sync
    + 'static
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    type V: Vec3R<Self>;
    const ZERO: Self;
    const ONE: Self;
    const INFINITY: Self;
    /// Machine epsilon (the gap between 1 and the next number).
    const EPSILON: Self;
    /// The name used in reports: "f32" or "f64".
    const NAME: &'static str;

    fn from_f32(x: f32) -> Self;
    fn from_f64(x: f64) -> Self;
    fn to_f32(self) -> f32;
    fn to_f64(self) -> f64;
    fn sqrt(self) -> Self;
    fn abs(self) -> Self;
    fn max(self, other: Self) -> Self;
    fn min(self, other: Self) -> Self;
    fn is_finite(self) -> bool;
    /// `|v|² − r²` with no loss to cancellation at this precision's rounding (see the impls).
    fn norm2_minus_sq(v: Self::V, r: Self) -> Self;

    #[inline]
    fn v(x: Self, y: Self, z: Self) -> Self::V {
        Self::V::new(x, y, z)
    }
    #[inline]
    fn v_f32(a: [f32; 3]) -> Self::V {
        Self::V::new(
            Self::from_f32(a[0]),
            Self::from_f32(a[1]),
            Self::from_f32(a[2]),
        )
    }
    #[inline]
    fn dot(a: Self::V, b: Self::V) -> Self {
        a.x() * b.x() + a.y() * b.y() + a.z() * b.z()
    }
    #[inline]
    fn cross(a: Self::V, b: Self::V) -> Self::V {
        Self::v(
            a.y() * b.z() - a.z() * b.y(),
            a.z() * b.x() - a.x() * b.z(),
            a.x() * b.y() - a.y() * b.x(),
        )
    }
    /// `a / |a|`, dividing each component by the length (the 8-wide `normalize` does the same).
    #[inline]
    fn normalize(a: Self::V) -> Self::V {
        let len = Self::dot(a, a).sqrt();
        Self::v(a.x() / len, a.y() / len, a.z() / len)
    }
}

impl Real for f32 {
    type V = Vec3A;
    const ZERO: f32 = 0.0;
    const ONE: f32 = 1.0;
    const INFINITY: f32 = f32::INFINITY;
    const EPSILON: f32 = f32::EPSILON;
    const NAME: &'static str = "f32";

    #[inline]
    fn from_f32(x: f32) -> f32 {
        x
    }
    #[inline]
    fn from_f64(x: f64) -> f32 {
        x as f32
    }
    #[inline]
    fn to_f32(self) -> f32 {
        self
    }
    #[inline]
    fn to_f64(self) -> f64 {
        self as f64
    }
    #[inline]
    fn sqrt(self) -> f32 {
        f32::sqrt(self)
    }
    #[inline]
    fn abs(self) -> f32 {
        f32::abs(self)
    }
    #[inline]
    fn max(self, o: f32) -> f32 {
        f32::max(self, o)
    }
    #[inline]
    fn min(self, o: f32) -> f32 {
        f32::min(self, o)
    }
    #[inline]
    fn is_finite(self) -> bool {
        f32::is_finite(self)
    }
    /// Evaluated in f64, where the squares of f32 values are exact, then rounded once: the
    /// scalar twin of `simd::norm2_minus_sq`, in the same order `((x² + y²) + z²) − r²`.
    #[inline]
    fn norm2_minus_sq(v: Vec3A, r: f32) -> f32 {
        let (x, y, z, r) = (v.x as f64, v.y as f64, v.z as f64, r as f64);
        ((x * x + y * y) + z * z - r * r) as f32
    }
}

impl Real for f64 {
    type V = DVec3;
    const ZERO: f64 = 0.0;
    const ONE: f64 = 1.0;
    const INFINITY: f64 = f64::INFINITY;
    const EPSILON: f64 = f64::EPSILON;
    const NAME: &'static str = "f64";

    #[inline]
    fn from_f32(x: f32) -> f64 {
        x as f64
    }
    #[inline]
    fn from_f64(x: f64) -> f64 {
        x
    }
    #[inline]
    fn to_f32(self) -> f32 {
        self as f32
    }
    #[inline]
    fn to_f64(self) -> f64 {
        self
    }
    #[inline]
    fn sqrt(self) -> f64 {
        f64::sqrt(self)
    }
    #[inline]
    fn abs(self) -> f64 {
        f64::abs(self)
    }
    #[inline]
    fn max(self, o: f64) -> f64 {
        f64::max(self, o)
    }
    #[inline]
    fn min(self, o: f64) -> f64 {
        f64::min(self, o)
    }
    #[inline]
    fn is_finite(self) -> bool {
        f64::is_finite(self)
    }
    /// The f64 ground truth evaluates the same expression in its own precision.
    #[inline]
    fn norm2_minus_sq(v: DVec3, r: f64) -> f64 {
        (v.x * v.x + v.y * v.y) + v.z * v.z - r * r
    }
}
