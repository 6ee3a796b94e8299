//! The pinhole camera: one primary ray through each pixel centre, scalar and 8-wide.
//!
//! The basis and scale factors are computed once in the renderer's precision; both forms then use
//! the same operations, so the f32 scalar and packet paths shoot bit-identical primary rays.

use crate::geometry::KernelConfig;
use crate::real::{Real, Vec3R};
use crate::scene::Camera;
use crate::simd::{self, F8, Vec3x8};

/// The camera reduced to what ray generation needs, in precision `R`.
#[derive(Clone, Copy, Debug)]
pub struct CameraBasis<R: Real> {
    pub origin: R::V,
    pub forward: R::V,
    pub right: R::V,
    pub up: R::V,
    /// `2 / width` and `2 / height`.
    pub inv_w2: R,
    pub inv_h2: R,
    /// `tan(vfov / 2) · aspect` and `tan(vfov / 2)`.
    pub scale_x: R,
    pub scale_y: R,
}

impl<R: Real> CameraBasis<R> {
    pub fn new(cam: &Camera) -> Self {
        let v = |a: [f32; 3]| R::v_f32(a);
        let origin = v(cam.position);
        let forward = R::normalize(v(cam.look_at) - origin);
        let right = R::normalize(R::cross(forward, v(cam.up)));
        let up = R::cross(right, forward);
        let tan_half = ((cam.vfov_deg as f64).to_radians() * 0.5).tan();
        let aspect = cam.width as f64 / cam.height as f64;
        CameraBasis {
            origin,
            forward,
            right,
            up,
            inv_w2: R::from_f64(2.0 / cam.width as f64),
            inv_h2: R::from_f64(2.0 / cam.height as f64),
            scale_x: R::from_f64(tan_half * aspect),
            scale_y: R::from_f64(tan_half),
        }
    }

    /// The unit direction through the centre of pixel `(x, y)`; y grows downwards.
    #[inline]
    pub fn dir1(&self, x: u32, y: u32) -> R::V {
        let half = R::from_f32(0.5);
        let px = R::from_f64(x as f64) + half;
        let py = R::from_f64(y as f64) + half;
        let sx = (px * self.inv_w2 - R::ONE) * self.scale_x;
        let sy = (R::ONE - py * self.inv_h2) * self.scale_y;
        R::normalize(self.forward + self.right * sx + self.up * sy)
    }
}

impl CameraBasis<f32> {
    /// `dir8`, normalized as `kernels` says (`KernelConfig::normalize8`: with approximate math,
    /// the speed-against-error knob); exact math gives `dir8`.
    #[inline]
    pub fn dir8_with(&self, x: F8, y: F8, kernels: &KernelConfig) -> Vec3x8 {
        kernels.normalize8(self.unnormalized8(x, y))
    }

    /// `dir1` for eight pixels at once; lane for lane bit-identical to it.
    #[inline]
    pub fn dir8(&self, x: F8, y: F8) -> Vec3x8 {
        self.unnormalized8(x, y).normalize()
    }

    #[inline]
    fn unnormalized8(&self, x: F8, y: F8) -> Vec3x8 {
        let half = simd::splat(0.5);
        let one = simd::splat(1.0);
        let px = x + half;
        let py = y + half;
        let sx = (px * simd::splat(self.inv_w2) - one) * simd::splat(self.scale_x);
        let sy = (one - py * simd::splat(self.inv_h2)) * simd::splat(self.scale_y);
        let f = Vec3x8::splat([self.forward.x(), self.forward.y(), self.forward.z()]);
        let r = Vec3x8::splat([self.right.x(), self.right.y(), self.right.z()]);
        let u = Vec3x8::splat([self.up.x(), self.up.y(), self.up.z()]);
        f + r * sx + u * sy
    }
}
