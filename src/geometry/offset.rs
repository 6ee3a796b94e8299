//! Where a secondary ray starts: the hit point pushed off the surface along the normal, on the
//! side the new ray leaves by, so that it cannot re-hit the surface it left ("shadow acne").
//!
//! `Scaled` (the default) is an error-bound offset in the manner of pbrt-v4 (`OffsetRayOrigin`):
//! the push is `OFFSET_ERROR_ULPS · ε · max(|P|∞, s)`, where `s` is the magnitude the kernels
//! work at for this primitive — `max(|C|∞, r)` for a sphere (its kernel forms `O − C` and
//! `|O − C|² − r²`, whose rounding is relative to those), `|D|` for a plane. So the offset grows
//! with coordinate magnitude, as Wächter & Binder's (Ray Tracing Gems, ch. 6) does, but is also
//! large enough near a huge sphere whose centre is far from the hit point, and no larger than the
//! error needs: Wächter & Binder's 256 ULPs moved origins by 2 world units at 1e5 and 7.8e-3 at
//! 450, which lost contact shadows (tests/stability.rs `translated_by_1e5_*`), while their
//! absolute step near the origin was too small under a sphere of radius 1e4 (`huge_floor_*`).
//!
//! A fixed `Epsilon` breaks at both ends: it is too small at 1e4 scale and swallows the geometry
//! at 1e-3 scale.

use crate::real::{Real, Vec3R};
use crate::scene::OffsetMode;
use crate::simd::{self, F8, Vec3x8};

/// The offset in units of `ε · max(|P|∞, s)`. The hit point and the kernel's `O − C` each carry
/// a few ε of relative error (Ray Tracing Gems ch. 7 bounds the robust sphere root at a few
/// ULPs), so 8 leaves a margin of about 2×; 4 let 3 of 12,800 re-intersection rays at scale 1e5
/// re-hit their sphere in tests/stability.rs.
pub const OFFSET_ERROR_ULPS: f32 = 8.0;

/// The error scale of a sphere for `offset1`: `max(|C|∞, r)`.
#[inline]
pub fn sphere_scale<R: Real>(c: R::V, r: R) -> R {
    c.x().abs().max(c.y().abs()).max(c.z().abs()).max(r)
}

/// `p` pushed off the surface along `n` (which must point to the side the new ray leaves by);
/// `scale` is the primitive's error scale (`sphere_scale`, or `|D|` for a plane).
#[inline]
pub fn offset1<R: Real>(p: R::V, n: R::V, scale: R, mode: OffsetMode) -> R::V {
    match mode {
        OffsetMode::Scaled => {
            let m = p.x().abs().max(p.y().abs()).max(p.z().abs()).max(scale);
            let delta = R::from_f32(OFFSET_ERROR_ULPS) * R::EPSILON * m;
            p + n * delta
        }
        OffsetMode::Epsilon(eps) => p + n * R::from_f32(eps),
    }
}

/// The 8-wide `offset1::<f32>`, lane for lane bit-identical.
#[inline]
pub fn offset8(p: Vec3x8, n: Vec3x8, scale: F8, mode: OffsetMode) -> Vec3x8 {
    match mode {
        OffsetMode::Scaled => {
            let m = simd::max(
                simd::max(simd::max(p.x.abs(), p.y.abs()), p.z.abs()),
                scale,
            );
            let delta = simd::splat(OFFSET_ERROR_ULPS) * simd::splat(f32::EPSILON) * m;
            p + n * delta
        }
        OffsetMode::Epsilon(eps) => p + n * simd::splat(eps),
    }
}
