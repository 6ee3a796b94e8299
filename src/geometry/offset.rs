//! Where a secondary ray starts: the hit point pushed off the surface along the normal, on the
//! side the new ray leaves by, so that it cannot re-hit the surface it left ("shadow acne").
//!
//! `Scaled` (the default) is an error-bound offset in the manner of pbrt-v4 (`OffsetRayOrigin`):
//! the push is `OFFSET_ERROR_ULPS · ε · max(|P|∞, s)`, where `s` (see `hit_scale1`) bounds the
//! magnitudes whose rounding the hit point carries (`point_scale1`): `|O|∞ + t·|d|∞` for `P = O + t·d` (a root `t`
//! good to a few ulps still moves `P` by a few ε·t), and the magnitude the kernels work at for
//! the primitive — `max(|C|∞, r)` for a sphere (its kernel forms `O − C` and `|O − C|² − r²`),
//! `|D|` for a plane. So the offset grows
//! with coordinate magnitude, as Wächter & Binder's (Ray Tracing Gems, ch. 6) does, but is also
//! large enough near a huge sphere whose centre is far from the hit point, and no larger than the
//! error needs: Wächter & Binder's 256 ULPs moved origins by 2 world units at 1e5 and 7.8e-3 at
//! 450, which lost contact shadows (tests/integration/stability.rs `translated_by_1e5_*`), while their
//! absolute step near the origin was too small under a sphere of radius 1e4 (`huge_floor_*`).
//!
//! A fixed `Epsilon` breaks at both ends: it is too small at 1e4 scale and swallows the geometry
//! at 1e-3 scale.

use super::{Hit1, Hit8, Ray1, RayPacket8, triangle};
use crate::real::{Real, Vec3R};
use crate::scene::{OffsetMode, Scene, Triangles, prim_id};
use crate::simd::{self, F8, Vec3x8};

/// The offset in units of `ε · max(|P|∞, s)`. The hit point and the kernel's `O − C` each carry
/// a few ε of relative error (Ray Tracing Gems ch. 7 bounds the robust sphere root at a few
/// ULPs). Measured with tests/integration/stability.rs: 1 let reflection and shadow rays re-hit their own
/// sphere; 2 was the smallest power of two with no re-hit; 4 keeps a 2× margin over that; 8
/// left the scene translated by 1e5 with 2.8× the mean image error of the f64 reference
/// (contact shadows lost), where 4 stays within 2×.
pub const OFFSET_ERROR_ULPS: f32 = 4.0;

/// The error scale of a sphere for `offset1`: `max(|C|∞, r)`.
#[inline]
pub fn sphere_scale<R: Real>(c: R::V, r: R) -> R {
    c.x().abs().max(c.y().abs()).max(c.z().abs()).max(r)
}

/// The error scale of a hit at distance `t` along `origin + t·dir` on a primitive whose own scale
/// is `prim_scale` (`sphere_scale`, or `|D|` for a plane): `max(|O|∞ + t·|d|∞, prim_scale)`.
#[inline]
pub fn point_scale1<R: Real>(origin: R::V, dir: R::V, t: R, prim_scale: R) -> R {
    let o = origin.x().abs().max(origin.y().abs()).max(origin.z().abs());
    let d = dir.x().abs().max(dir.y().abs()).max(dir.z().abs());
    (o + t * d).max(prim_scale)
}

/// `point_scale1` for eight lanes.
#[inline]
pub fn point_scale8(origin: Vec3x8, dir: Vec3x8, t: F8, prim_scale: F8) -> F8 {
    let o = simd::max(simd::max(origin.x.abs(), origin.y.abs()), origin.z.abs());
    let d = simd::max(simd::max(dir.x.abs(), dir.y.abs()), dir.z.abs());
    simd::max(o + t * d, prim_scale)
}

/// The error scale of a triangle: the largest vertex coordinate magnitude, the scale at which
/// its kernel forms `P − O`. (It also pads the triangle's BVH box, see `accel`.)
#[inline]
pub fn triangle_scale<R: Real>(tris: &Triangles, i: usize) -> R {
    let mut m = R::ZERO;
    for p in triangle::corners1::<R>(tris, i) {
        m = m.max(p.x().abs()).max(p.y().abs()).max(p.z().abs());
    }
    m
}

/// The error scale of primitive `prim` of `scene`: `sphere_scale` for a sphere, `|D|` for a
/// plane, `triangle_scale` for a triangle.
#[inline]
pub fn prim_scale<R: Real>(scene: &Scene, prim: u32) -> R {
    let i = (prim & prim_id::INDEX_MASK) as usize;
    match prim & !prim_id::INDEX_MASK {
        prim_id::SPHERE => {
            let s = &scene.spheres;
            sphere_scale::<R>(R::v_f32(s.center(i)), R::from_f32(s.r[i]))
        }
        prim_id::TRIANGLE => triangle_scale::<R>(&scene.triangles, i),
        _ => R::from_f32(scene.planes.d[i]).abs(),
    }
}

/// The error scale for offsetting secondary rays from `hit` of `ray` (`point_scale1` with the
/// hit primitive's `prim_scale`).
#[inline]
pub fn hit_scale1<R: Real>(scene: &Scene, ray: &Ray1<R>, hit: &Hit1<R>) -> R {
    point_scale1::<R>(ray.origin, ray.dir, hit.t, prim_scale::<R>(scene, hit.prim))
}

/// `hit_scale1` for the lanes of `hit` in `bits` (other lanes get the ray term alone).
#[inline]
pub fn hit_scale8(scene: &Scene, p: &RayPacket8, hit: &Hit8, bits: u32) -> F8 {
    hit_scale8_known(scene, p, hit, bits, 0, &[0.0; simd::LANES])
}

/// `hit_scale8`, with the primitive scales of the lanes in `known` given (`known_scale`, as
/// `prim_scale` forms them) instead of looked up in the scene.
#[inline]
pub fn hit_scale8_known(
    scene: &Scene,
    p: &RayPacket8,
    hit: &Hit8,
    bits: u32,
    known: u32,
    known_scale: &[f32; simd::LANES],
) -> F8 {
    let prim = simd::u_to_array(hit.prim);
    let mut scale = [0.0f32; simd::LANES];
    simd::for_each_lane(bits, |lane| {
        scale[lane] = if known & (1 << lane) != 0 {
            known_scale[lane]
        } else {
            prim_scale::<f32>(scene, prim[lane])
        }
    });
    point_scale8(p.origin, p.dir, hit.t, simd::from_array(scale))
}

/// `p` pushed off the surface along `n` (which must point to the side the new ray leaves by);
/// `scale` is the hit's error scale (`hit_scale1`).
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
            let m = simd::max(simd::max(simd::max(p.x.abs(), p.y.abs()), p.z.abs()), scale);
            let delta = simd::splat(OFFSET_ERROR_ULPS) * simd::splat(f32::EPSILON) * m;
            p + n * delta
        }
        OffsetMode::Epsilon(eps) => p + n * simd::splat(eps),
    }
}

/// Where a shadow ray from `origin` along the unit `dir` toward a light at distance `d` stops:
/// `d − OFFSET_ERROR_ULPS · ε · (|O|∞ + d·|l|∞)`.
///
/// The rule: the segment ends short of the light by the error bound of the light's position in
/// the ray's own coordinates — `d`, `l` and any occluder's `t` are each a few roundings at the
/// magnitude `|O|∞ + d·|l|∞` (the same bound, and the same 4 ε, as the origin's offset above).
/// So a surface through the light itself (within rounding) does not shadow it, while any
/// occluder farther from the light than the bound does: a light inside a closed sphere of
/// radius r is blocked whenever r exceeds the bound (4.8e-7 · scale: r = 1e-3 up to a scale of
/// ~2000). It replaced the fixed fraction d·(1 − 1/4096), which let a sphere of r = 1e-3 around a
/// light leak wherever d > 4.096.
#[inline]
pub fn shadow_tmax1<R: Real>(origin: R::V, dir: R::V, d: R) -> R {
    let o = origin.x().abs().max(origin.y().abs()).max(origin.z().abs());
    let l = dir.x().abs().max(dir.y().abs()).max(dir.z().abs());
    d - R::from_f32(OFFSET_ERROR_ULPS) * R::EPSILON * (o + d * l)
}

/// The 8-wide `shadow_tmax1::<f32>`, lane for lane bit-identical.
#[inline]
pub fn shadow_tmax8(origin: Vec3x8, dir: Vec3x8, d: F8) -> F8 {
    let o = simd::max(simd::max(origin.x.abs(), origin.y.abs()), origin.z.abs());
    let l = simd::max(simd::max(dir.x.abs(), dir.y.abs()), dir.z.abs());
    d - simd::splat(OFFSET_ERROR_ULPS) * simd::splat(f32::EPSILON) * (o + d * l)
}
