//! Ray/plane kernels for the planes `P·N + D = 0`, scalar and 8-wide side by side.
//!
//! `t = −(N·O + D) / (N·d)`. A ray parallel to the plane gives `N·d = 0` and `t = ±inf` or NaN,
//! which the `0 < t < tmax` test rejects, so no special case is needed.

use super::{Hit1, Hit8, Ray1, RayPacket8};
use crate::real::Real;
use crate::scene::{Planes, prim_id};
use crate::simd::{self, F8, Mask8, Vec3x8};

#[inline]
fn plane1<R: Real>(pl: &Planes, i: usize) -> (R::V, R) {
    (
        R::v(
            R::from_f32(pl.nx[i]),
            R::from_f32(pl.ny[i]),
            R::from_f32(pl.nz[i]),
        ),
        R::from_f32(pl.d[i]),
    )
}

#[inline]
pub fn plane_t1<R: Real>(o: R::V, d: R::V, n: R::V, off: R) -> R {
    -(R::dot(n, o) + off) / R::dot(n, d)
}

#[inline]
pub fn plane_t8(o: Vec3x8, d: Vec3x8, n: Vec3x8, off: F8) -> F8 {
    -(n.dot(o) + off) / n.dot(d)
}

#[inline]
pub fn intersect1<R: Real>(ray: &Ray1<R>, pl: &Planes, i: usize, hit: &mut Hit1<R>) {
    let (n, off) = plane1::<R>(pl, i);
    let t = plane_t1(ray.origin, ray.dir, n, off);
    if t > R::ZERO && t < hit.t {
        hit.t = t;
        hit.prim = prim_id::PLANE | i as u32;
    }
}

#[inline]
pub fn intersect8(p: &RayPacket8, pl: &Planes, i: usize, hit: &mut Hit8) {
    let n = Vec3x8::splat([pl.nx[i], pl.ny[i], pl.nz[i]]);
    let t = plane_t8(p.origin, p.dir, n, simd::splat(pl.d[i]));
    let closer = simd::and(
        p.active,
        simd::and(simd::gt(t, simd::splat(0.0)), simd::lt(t, hit.t)),
    );
    if simd::any(closer) {
        hit.t = simd::select(closer, t, hit.t);
        hit.prim = simd::select_u(closer, simd::u_splat(prim_id::PLANE | i as u32), hit.prim);
    }
}

#[inline]
pub fn occluded1<R: Real>(ray: &Ray1<R>, pl: &Planes, i: usize) -> bool {
    let (n, off) = plane1::<R>(pl, i);
    let t = plane_t1(ray.origin, ray.dir, n, off);
    t > R::ZERO && t < ray.tmax
}

#[inline]
pub fn occluded8(p: &RayPacket8, pl: &Planes, i: usize) -> Mask8 {
    let n = Vec3x8::splat([pl.nx[i], pl.ny[i], pl.nz[i]]);
    let t = plane_t8(p.origin, p.dir, n, simd::splat(pl.d[i]));
    simd::and(
        p.active,
        simd::and(simd::gt(t, simd::splat(0.0)), simd::lt(t, p.tmax)),
    )
}

/// The plane's unit normal (not yet flipped to face the ray).
#[inline]
pub fn normal1<R: Real>(pl: &Planes, i: usize) -> R::V {
    plane1::<R>(pl, i).0
}

/// A plane's normal `n` flipped, where it points along the ray's `dir`, to face the ray: the
/// normal a plane is shaded with.
#[inline]
pub fn facing1<R: Real>(n: R::V, dir: R::V) -> R::V {
    if R::dot(n, dir) > R::ZERO { -n } else { n }
}

/// The 8-wide `facing1::<f32>`, lane for lane identical.
#[inline]
pub fn facing8(n: Vec3x8, dir: Vec3x8) -> Vec3x8 {
    let away = simd::gt(n.dot(dir), simd::splat(0.0));
    Vec3x8::select(away, -n, n)
}
