//! Ray/sphere kernels over the SoA sphere set: `intersect1`/`intersect8` (closest hit) and
//! `occluded1`/`occluded8` (any hit), robust by default.
//!
//! Robust form (Ray Tracing Gems, ch. 7, "Precision Improvements for Ray/Sphere Intersection"):
//! with `f = O − C`, `a = d·d`, `b = −f·d` and `c = f·f − r²`,
//! - the discriminant is Hearn & Baker's `a·(r² − |f + (b/a)·d|²)`, which equals `b² − a·c` but does
//!   not lose `r` to cancellation when the sphere is small and far away;
//! - the roots are `c/q` and `q/a` with `q = b + sign(b)·√disc` (Press et al.), so neither root is
//!   formed by cancelling `b` against `√disc` near a huge sphere.
//!
//! When the origin is inside or on the sphere (`c ≤ 0`), `b² − a·c` is a sum of two
//! non-negative terms and exact to rounding, whereas Hearn & Baker's `r² − |l|²` cancels down to
//! `r²·(w·n)²` for rays leaving the surface at a grazing angle (60% error in t measured in
//! tests/stability.rs); so the robust form uses `b² − a·c` there.
//!
//! The naive form (`b² − a·c` always, `(b ± √disc)/a`) is kept as a speed-against-error knob.

use super::{Hit1, Hit8, Ray1, RayPacket8};
use crate::real::{Real, Vec3R};
use crate::scene::{SphereFormula, Spheres, prim_id};
use crate::simd::{self, F8, Mask8, Vec3x8};

/// What the sphere kernels need of a ray beyond origin and direction: `a = d·d` and `1/a`,
/// computed once per ray instead of once per sphere. Dividing by `a` twice per sphere cost as
/// much divider throughput as the rest of the test; multiplying by `1/a` rounds once more (one
/// ulp at most), the same in both widths.
#[derive(Clone, Copy, Debug)]
pub struct SphereRay1<R: Real> {
    pub a: R,
    pub inv_a: R,
}

impl<R: Real> SphereRay1<R> {
    #[inline]
    pub fn new(d: R::V) -> Self {
        let a = R::dot(d, d);
        SphereRay1 {
            a,
            inv_a: R::ONE / a,
        }
    }
}

/// The 8-wide `SphereRay1`.
#[derive(Clone, Copy, Debug)]
pub struct SphereRay8 {
    pub a: F8,
    pub inv_a: F8,
}

impl SphereRay8 {
    #[inline]
    pub fn new(d: Vec3x8) -> Self {
        let a = d.dot(d);
        SphereRay8 {
            a,
            inv_a: simd::splat(1.0) / a,
        }
    }
}

/// The nearest positive root of the ray/sphere quadratic, or `None` when the ray's line misses.
/// The caller still checks `0 < t < tmax`: `t` may be ≤ 0 when the sphere lies behind.
#[inline]
pub fn sphere_t1<R: Real>(
    o: R::V,
    d: R::V,
    pre: &SphereRay1<R>,
    c: R::V,
    r: R,
    formula: SphereFormula,
) -> Option<R> {
    let f = o - c;
    let b = -R::dot(f, d);
    let cc = R::dot(f, f) - r * r;
    let (tn, tf) = match formula {
        SphereFormula::Robust => {
            let disc = if cc <= R::ZERO {
                b * b - pre.a * cc
            } else {
                let l = f + d * (b * pre.inv_a);
                pre.a * (r * r - R::dot(l, l))
            };
            if !(disc >= R::ZERO) {
                return None;
            }
            let s = disc.sqrt();
            let q = if b >= R::ZERO { b + s } else { b - s };
            let t0 = cc / q;
            let t1 = q * pre.inv_a;
            if t0 < t1 { (t0, t1) } else { (t1, t0) }
        }
        SphereFormula::Naive => {
            let disc = b * b - pre.a * cc;
            if !(disc >= R::ZERO) {
                return None;
            }
            let s = disc.sqrt();
            ((b - s) * pre.inv_a, (b + s) * pre.inv_a)
        }
    };
    Some(if tn > R::ZERO { tn } else { tf })
}

/// The 8-wide `sphere_t1`: the same operations in the same order. Lanes outside the returned mask
/// missed the sphere's line (or were NaN) and their `t` is meaningless.
#[inline]
pub fn sphere_t8(
    o: Vec3x8,
    d: Vec3x8,
    pre: &SphereRay8,
    c: Vec3x8,
    r: F8,
    formula: SphereFormula,
) -> (F8, Mask8) {
    let zero = simd::splat(0.0);
    let f = o - c;
    let b = -f.dot(d);
    let cc = f.dot(f) - r * r;
    let (tn, tf, valid) = match formula {
        SphereFormula::Robust => {
            let l = f + d * (b * pre.inv_a);
            let outside = pre.a * (r * r - l.dot(l));
            let inside = b * b - pre.a * cc;
            let disc = simd::select(simd::le(cc, zero), inside, outside);
            let valid = simd::ge(disc, zero);
            // Embree-style: mask, then leave early when no lane's line meets the sphere.
            // (Dropping the early-out measured no different: million_spheres, 1 thread,
            // 109–121 ms per frame either way.)
            if simd::none(valid) {
                return (zero, valid);
            }
            let s = simd::sqrt(disc);
            let q = simd::select(simd::ge(b, zero), b + s, b - s);
            let t0 = cc / q;
            let t1 = q * pre.inv_a;
            let near0 = simd::lt(t0, t1);
            (
                simd::select(near0, t0, t1),
                simd::select(near0, t1, t0),
                valid,
            )
        }
        SphereFormula::Naive => {
            let disc = b * b - pre.a * cc;
            let valid = simd::ge(disc, zero);
            if simd::none(valid) {
                return (zero, valid);
            }
            let s = simd::sqrt(disc);
            ((b - s) * pre.inv_a, (b + s) * pre.inv_a, valid)
        }
    };
    (simd::select(simd::gt(tn, zero), tn, tf), valid)
}

#[inline]
fn center1<R: Real>(s: &Spheres, i: usize) -> (R::V, R) {
    (
        R::V::new(
            R::from_f32(s.cx[i]),
            R::from_f32(s.cy[i]),
            R::from_f32(s.cz[i]),
        ),
        R::from_f32(s.r[i]),
    )
}

#[inline]
fn center8(s: &Spheres, i: usize) -> (Vec3x8, F8) {
    (
        Vec3x8::splat([s.cx[i], s.cy[i], s.cz[i]]),
        simd::splat(s.r[i]),
    )
}

/// Closest hit of one ray against sphere `i`: updates `hit` when `0 < t < hit.t`.
#[inline]
pub fn intersect1<R: Real>(
    ray: &Ray1<R>,
    s: &Spheres,
    i: usize,
    formula: SphereFormula,
    hit: &mut Hit1<R>,
) {
    intersect1_pre(ray, &SphereRay1::new(ray.dir), s, i, formula, hit)
}

/// `intersect1` with the per-ray terms already computed (what traversal calls).
#[inline]
pub fn intersect1_pre<R: Real>(
    ray: &Ray1<R>,
    pre: &SphereRay1<R>,
    s: &Spheres,
    i: usize,
    formula: SphereFormula,
    hit: &mut Hit1<R>,
) {
    let (c, r) = center1::<R>(s, i);
    let id = prim_id::SPHERE | i as u32;
    if let Some(t) = sphere_t1(ray.origin, ray.dir, pre, c, r, formula)
        && t > R::ZERO
        && hit.closer(t, id)
    {
        hit.t = t;
        hit.prim = id;
    }
}

/// Closest hit of eight rays against sphere `i` (broadcast). Inactive lanes are never changed.
#[inline]
pub fn intersect8(p: &RayPacket8, s: &Spheres, i: usize, formula: SphereFormula, hit: &mut Hit8) {
    intersect8_pre(p, &SphereRay8::new(p.dir), s, i, formula, hit)
}

/// `intersect8` with the per-ray terms already computed (what traversal calls).
#[inline]
pub fn intersect8_pre(
    p: &RayPacket8,
    pre: &SphereRay8,
    s: &Spheres,
    i: usize,
    formula: SphereFormula,
    hit: &mut Hit8,
) {
    let (c, r) = center8(s, i);
    let (t, valid) = sphere_t8(p.origin, p.dir, pre, c, r, formula);
    let id = prim_id::SPHERE | i as u32;
    let closer = simd::and(
        simd::and(p.active, valid),
        simd::and(simd::gt(t, simd::splat(0.0)), hit.closer(t, id)),
    );
    if simd::any(closer) {
        hit.t = simd::select(closer, t, hit.t);
        hit.prim = simd::select_u(closer, simd::u_splat(id), hit.prim);
    }
}

/// Spheres `first..first + count` (at most 8) as the lanes of one `sphere_t8` call; lanes past
/// `count` repeat sphere `first` and are masked out by the returned lane mask.
#[inline(always)]
fn gather8(s: &Spheres, first: usize, count: usize) -> (Vec3x8, F8, u32) {
    let n = count.min(simd::LANES);
    // Where 8 spheres follow `first`, load them all (lanes past `count` are the next leaf's
    // spheres, masked out): one unaligned load instead of a variable-length copy, which compiled
    // to a `memcpy` call per bound and leaf.
    let load = |v: &[f32]| match v.get(first..first + simd::LANES) {
        Some(w) => F8::new(w.try_into().expect("8 lanes")),
        None => F8::new(std::array::from_fn(|k| v[first + k.min(n - 1)])),
    };
    (
        Vec3x8::new(load(&s.cx), load(&s.cy), load(&s.cz)),
        load(&s.r),
        (1u32 << n) - 1,
    )
}

/// One f32 ray splatted across 8 lanes, for the 1-ray × 8-sphere tests. `pre` is the scalar
/// ray's `SphereRay1`, splatted, so every lane computes exactly what `sphere_t1::<f32>` does.
#[derive(Clone, Copy, Debug)]
pub struct SphereRay1x8 {
    pub origin: Vec3x8,
    pub dir: Vec3x8,
    pub pre: SphereRay8,
}

impl SphereRay1x8 {
    #[inline]
    pub fn new(ray: &Ray1<f32>, pre: &SphereRay1<f32>) -> Self {
        let v = |v: glam::Vec3A| Vec3x8::splat([v.x, v.y, v.z]);
        SphereRay1x8 {
            origin: v(ray.origin),
            dir: v(ray.dir),
            pre: SphereRay8 {
                a: simd::splat(pre.a),
                inv_a: simd::splat(pre.inv_a),
            },
        }
    }
}

/// `intersect1_pre::<f32>` over spheres `first..first + count` in one 8-wide kernel call per 8
/// spheres: the wide BVH's leaf test. `sphere_t8` runs the scalar kernel's operations lane by
/// lane, and the candidates are applied in index order through `Hit1::closer`, so the result is
/// bit for bit `intersect1_pre` over the same spheres.
#[inline]
pub fn intersect1x8(
    ray: &SphereRay1x8,
    s: &Spheres,
    first: usize,
    count: usize,
    formula: SphereFormula,
    hit: &mut Hit1<f32>,
) {
    for start in (first..first + count).step_by(simd::LANES) {
        let (c, r, lanes) = gather8(s, start, first + count - start);
        let (t, valid) = sphere_t8(ray.origin, ray.dir, &ray.pre, c, r, formula);
        let cand = simd::and(
            valid,
            simd::and(
                simd::gt(t, simd::splat(0.0)),
                simd::le(t, simd::splat(hit.t)),
            ),
        );
        let bits = simd::mask_bits(cand) & lanes;
        if bits != 0 {
            let t = simd::to_array(t);
            simd::for_each_lane(bits, |k| {
                let id = prim_id::SPHERE | (start + k) as u32;
                if hit.closer(t[k], id) {
                    hit.t = t[k];
                    hit.prim = id;
                }
            });
        }
    }
}

/// `occluded1_pre::<f32>` over spheres `first..first + count`, 8 per kernel call.
#[inline]
pub fn occluded1x8(
    ray: &SphereRay1x8,
    s: &Spheres,
    first: usize,
    count: usize,
    tmax: f32,
    formula: SphereFormula,
) -> bool {
    (first..first + count).step_by(simd::LANES).any(|start| {
        let (c, r, lanes) = gather8(s, start, first + count - start);
        let (t, valid) = sphere_t8(ray.origin, ray.dir, &ray.pre, c, r, formula);
        let blocked = simd::and(
            valid,
            simd::and(
                simd::gt(t, simd::splat(0.0)),
                simd::lt(t, simd::splat(tmax)),
            ),
        );
        simd::mask_bits(blocked) & lanes != 0
    })
}

/// Any hit of one ray against sphere `i` in `(0, ray.tmax)`.
#[inline]
pub fn occluded1<R: Real>(ray: &Ray1<R>, s: &Spheres, i: usize, formula: SphereFormula) -> bool {
    occluded1_pre(ray, &SphereRay1::new(ray.dir), s, i, formula)
}

/// `occluded1` with the per-ray terms already computed.
#[inline]
pub fn occluded1_pre<R: Real>(
    ray: &Ray1<R>,
    pre: &SphereRay1<R>,
    s: &Spheres,
    i: usize,
    formula: SphereFormula,
) -> bool {
    let (c, r) = center1::<R>(s, i);
    matches!(sphere_t1(ray.origin, ray.dir, pre, c, r, formula), Some(t) if t > R::ZERO && t < ray.tmax)
}

/// The lanes of `p` that sphere `i` blocks in `(0, tmax)`, among the active ones.
#[inline]
pub fn occluded8(p: &RayPacket8, s: &Spheres, i: usize, formula: SphereFormula) -> Mask8 {
    occluded8_pre(p, &SphereRay8::new(p.dir), s, i, formula)
}

/// `occluded8` with the per-ray terms already computed.
#[inline]
pub fn occluded8_pre(
    p: &RayPacket8,
    pre: &SphereRay8,
    s: &Spheres,
    i: usize,
    formula: SphereFormula,
) -> Mask8 {
    let (c, r) = center8(s, i);
    let (t, valid) = sphere_t8(p.origin, p.dir, pre, c, r, formula);
    simd::and(
        simd::and(p.active, valid),
        simd::and(simd::gt(t, simd::splat(0.0)), simd::lt(t, p.tmax)),
    )
}

/// The outward unit normal at hit point `p` of sphere `i`: `(P − C) / r`.
#[inline]
pub fn normal1<R: Real>(s: &Spheres, i: usize, p: R::V) -> R::V {
    let (c, r) = center1::<R>(s, i);
    let v = p - c;
    R::v(v.x() / r, v.y() / r, v.z() / r)
}

/// `normal1` for eight lanes whose sphere centres and radii were gathered into `c` and `r`.
#[inline]
pub fn normal8(c: Vec3x8, r: F8, p: Vec3x8) -> Vec3x8 {
    (p - c).div_s(r)
}
