//! Where a secondary ray starts: the hit point pushed off the surface along the normal, on the
//! side the new ray leaves by, so that it cannot re-hit the surface it left ("shadow acne").
//!
//! `Scaled` (the default) is Wächter & Binder's offset (Ray Tracing Gems, ch. 6): a fixed number
//! of units in the last place of each coordinate, so the offset grows with coordinate magnitude,
//! and a small absolute step near the origin where ULPs vanish. A fixed `Epsilon` breaks at both
//! ends: it is too small at 1e4 scale and swallows the geometry at 1e-3 scale.

use crate::real::{Real, Vec3R};
use crate::scene::OffsetMode;
use crate::simd::{self, F8, Vec3x8};

/// One coordinate of the scaled offset.
#[inline]
fn offset_coord<R: Real>(p: R, n: R) -> R {
    if p.abs() < R::OFFSET_ORIGIN {
        p + R::OFFSET_FLOAT_SCALE * n
    } else {
        let of = (R::OFFSET_INT_SCALE * n).to_ulps();
        p.offset_ulps(of)
    }
}

/// `p` pushed off the surface along `n` (which must point to the side the new ray leaves by).
#[inline]
pub fn offset1<R: Real>(p: R::V, n: R::V, mode: OffsetMode) -> R::V {
    match mode {
        OffsetMode::Scaled => R::v(
            offset_coord(p.x(), n.x()),
            offset_coord(p.y(), n.y()),
            offset_coord(p.z(), n.z()),
        ),
        OffsetMode::Epsilon(eps) => p + n * R::from_f32(eps),
    }
}

#[inline]
fn offset_coord8(p: F8, n: F8) -> F8 {
    let near_origin = simd::lt(p.abs(), simd::splat(f32::OFFSET_ORIGIN));
    let small = p + simd::splat(f32::OFFSET_FLOAT_SCALE) * n;
    let large = simd::offset_ulps(p, n, f32::OFFSET_INT_SCALE);
    simd::select(near_origin, small, large)
}

/// The 8-wide `offset1::<f32>`, lane for lane bit-identical.
#[inline]
pub fn offset8(p: Vec3x8, n: Vec3x8, mode: OffsetMode) -> Vec3x8 {
    match mode {
        OffsetMode::Scaled => Vec3x8::new(
            offset_coord8(p.x, n.x),
            offset_coord8(p.y, n.y),
            offset_coord8(p.z, n.z),
        ),
        OffsetMode::Epsilon(eps) => p + n * simd::splat(eps),
    }
}
