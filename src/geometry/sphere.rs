//! Ray/sphere kernels over the SoA sphere set: `intersect1`/`intersect8` (closest hit) and
//! `occluded1`/`occluded8` (any hit), robust by default.
//!
//! Robust form (Ray Tracing Gems, ch. 7, "Precision Improvements for Ray/Sphere Intersection"):
//! with `f = O − C`, `a = d·d`, `b = −f·d` and `c = f·f − r²` good to a few ε (re-evaluated in
//! f64 where it cancels, `NORM_CANCELLATION`, so a camera 1 above r = 1e4 gets c = 20001, not
//! 20000),
//! - the discriminant is Hearn & Baker's `a·(r² − |f + (b/a)·d|²)`, which equals `b² − a·c` but does
//!   not lose `r` to cancellation when the sphere is small and far away; where `b² − a·c` itself
//!   cancels at most one bit (`DISC_CANCELLATION`: every inside origin, and a huge sphere seen
//!   from close by) it is used instead, being then exact to a few roundings;
//! - the roots are `c/q` and `q/a` with `q = b + sign(b)·√disc` (Press et al.), so neither root is
//!   formed by cancelling `b` against `√disc` near a huge sphere.
//!
//! The naive form (`b² − a·c` always, `(b ± √disc)/a`) is kept as a speed-against-error knob.

use super::aabb::{Aabb, SlabRay1, SlabRay8, slab1, slab8_boxes, sphere_boxes8};
use super::{Hit1, Hit8, Ray1, RayPacket8};
use crate::real::{Real, Vec3R};
use crate::scene::{SphereFormula, Spheres, prim_id};
use crate::simd::{self, F8, Mask8, Vec3x8};

/// What the sphere kernels need of a ray beyond origin and direction: `a = d·d` and `1/a`,
/// computed once per ray instead of once per sphere, and the direction's safe reciprocal for
/// the box check of a candidate hit (`admits1`). Dividing by `a` twice per sphere cost as much
/// divider throughput as the rest of the test; multiplying by `1/a` rounds once more (one ulp
/// at most), the same in both widths.
#[derive(Clone, Copy, Debug)]
pub struct SphereRay1<R: Real> {
    pub a: R,
    pub inv_a: R,
    pub inv_dir: R::V,
}

impl<R: Real> SphereRay1<R> {
    #[inline]
    pub fn new(d: R::V) -> Self {
        let a = R::dot(d, d);
        SphereRay1 {
            a,
            inv_a: R::ONE / a,
            inv_dir: SlabRay1::<R>::inv_dir_of(d),
        }
    }
}

/// The 8-wide `SphereRay1`.
#[derive(Clone, Copy, Debug)]
pub struct SphereRay8 {
    pub a: F8,
    pub inv_a: F8,
    pub inv_dir: Vec3x8,
}

impl SphereRay8 {
    #[inline]
    pub fn new(d: Vec3x8) -> Self {
        let a = d.dot(d);
        SphereRay8 {
            a,
            inv_a: simd::splat(1.0) / a,
            inv_dir: Vec3x8::new(
                simd::safe_rcp(d.x),
                simd::safe_rcp(d.y),
                simd::safe_rcp(d.z),
            ),
        }
    }
}

/// Whether a kernel hit at `t` on sphere `i` counts: the ray must enter the sphere's box
/// (`Aabb::of_sphere`, the box the BVH was built from, padded by the kernels' error at the
/// sphere's scale) within `aabb::reach(t)`. Every sphere query, in every walk and width, applies this same
/// check to a candidate before it can become the hit or block the ray.
///
/// Why: the BVH walks skip a box entered beyond `reach(hit.t)`, and a kernel's `t` can lie
/// below its sphere's box entry by more than that slack (a hit that grazes the sphere near a
/// pole, where the box's face touches it: the kernel's error grows as ε/α at an angle α to
/// the surface, the box's does not). The grid, which tests no boxes, found such hits and the
/// BVH walks did not. With the check, a counted hit's box is entered by `reach(t)`, and so is
/// every box that holds it: the slab test's entry distance can only decrease, and its exit
/// distance only increase, as a box grows (each rounded operation is monotone), and `reach`
/// is monotone in `t ≤ hit.t`. So no BVH walk culls a node holding a hit that counts, and all
/// walks return the same hit. What it rejects is a hit the kernel places before its sphere's
/// box by more than 2⁻¹⁶ of `t`, which only a grazing ray gets (none in the shipped scenes'
/// renders: their images are unchanged by it).
///
/// All of this holds with exact reciprocals (`approx_math = Exact`, the default): the packet BVH
/// walk's boxes are tested with `KernelConfig::rcp8`, an estimate under approximate math, and
/// the check with the exact `safe_rcp`, so under approximate math (which makes no claim to
/// match the reference) a counted hit can be culled.
///
/// The check costs a box test per candidate (a hit closer than the current one), not per
/// sphere tested; the grid's closest-hit walk makes it once per lane (`SphereGrid::closest8`).
#[inline]
pub fn admits1<R: Real>(origin: R::V, pre: &SphereRay1<R>, s: &Spheres, i: usize, t: R) -> bool {
    let ray = SlabRay1 {
        origin,
        inv_dir: pre.inv_dir,
    };
    let b = Aabb::of_sphere(s.center(i), s.r[i]);
    slab1(&ray, &b, t).is_some()
}

/// The 8-wide `admits1`, for spheres `(c, r)` (one per lane, or a broadcast one) and
/// candidate distances `t`: the lanes whose hit counts.
#[inline(always)]
pub fn admits8(origin: Vec3x8, pre: &SphereRay8, c: Vec3x8, r: F8, t: F8) -> Mask8 {
    let ray = SlabRay8 {
        origin,
        inv_dir: pre.inv_dir,
    };
    let (min, max) = sphere_boxes8(c, r);
    slab8_boxes(&ray, min, max, t).1
}

/// `admits8` for one sphere whose box is already formed (`b`, its `Aabb::of_sphere`, which
/// `sphere_boxes8` equals bit for bit): the same check, without forming the box again. For a
/// sphere every packet tests, such as the grid's grounds (`grid::SphereGrid::rest_ground_boxes`).
#[inline(always)]
pub fn admits8_box(origin: Vec3x8, pre: &SphereRay8, b: &Aabb, t: F8) -> Mask8 {
    let ray = SlabRay8 {
        origin,
        inv_dir: pre.inv_dir,
    };
    slab8_boxes(&ray, Vec3x8::splat(b.min), Vec3x8::splat(b.max), t).1
}

/// The two roots (near, far) of the ray/sphere quadratic and the terms shading reuses
/// (`f = O − C`, `b`, `s = √disc`), or `None` when the ray's line misses. One function for the
/// hit test and the shading, so that shading takes the very root the hit test took.
#[inline(always)]
fn roots1<R: Real>(
    o: R::V,
    d: R::V,
    pre: &SphereRay1<R>,
    c: R::V,
    r: R,
    formula: SphereFormula,
) -> Option<(R::V, R, R, R, R)> {
    let f = o - c;
    let b = -R::dot(f, d);
    match formula {
        SphereFormula::Robust => {
            let ff = R::dot(f, f);
            let rr = r * r;
            let c0 = ff - rr;
            let cc = if c0.abs() < R::from_f32(NORM_CANCELLATION) * ff {
                R::norm2_minus_sq(f, r)
            } else {
                c0
            };
            let bb = b * b;
            let ac = pre.a * cc;
            let disc = if ac < R::from_f32(DISC_CANCELLATION) * bb {
                bb - ac
            } else {
                let l = f + d * (b * pre.inv_a);
                pre.a * (rr - R::dot(l, l))
            };
            if !(disc >= R::ZERO) {
                return None;
            }
            let s = disc.sqrt();
            let q = if b >= R::ZERO { b + s } else { b - s };
            let t0 = cc / q;
            let t1 = q * pre.inv_a;
            let (tn, tf) = if t0 < t1 { (t0, t1) } else { (t1, t0) };
            Some((f, b, s, tn, tf))
        }
        SphereFormula::Naive => {
            let cc = R::dot(f, f) - r * r;
            let disc = b * b - pre.a * cc;
            if !(disc >= R::ZERO) {
                return None;
            }
            let s = disc.sqrt();
            Some((f, b, s, (b - s) * pre.inv_a, (b + s) * pre.inv_a))
        }
    }
}

/// `c = f·f − r²` is re-evaluated correctly rounded (`norm2_minus_sq`, in f64) only where the
/// f32 form cancels more than one bit of `f·f` (`|c| < NORM_CANCELLATION · f·f`: the origin within
/// ~0.3 |f| of the surface); elsewhere the f32 form is already good to ~4 ε. Always taking the
/// f64 form cost 35% of the frame on million_spheres (CPU time per frame 140 → 190 ms, 2
/// threads, same run); gated, the packet path takes it only when some lane needs it.
///
/// Measured and not kept (2026-12-23, AMD EPYC, in-process pairs, 15 each): the gate narrowed,
/// once some lane cancels, to the lanes whose outcome the f64 form could change, leaving out a
/// lane that moves away (`b < 0`) from a sphere it is clearly outside of (`c0 > 2⁻²⁰ · f·f`,
/// 16 ε: the exact `c` is then positive, `q = b − √disc < 0`, and both roots are negative
/// whatever `c`'s last bits are). That is every shadow and reflection ray at its own sphere, in
/// its first cell, 10⁻² off the surface. Images byte-identical on the nine shipped scenes, but
/// no faster: dense field 1M 1.008 (2 threads) and 0.999 (1 thread), million_spheres 0.993.
const NORM_CANCELLATION: f32 = 0.5;

/// `b² − a·c` is used where `a·c < DISC_CANCELLATION · b²`, so that it cancels at most one bit
/// (this includes every origin inside the sphere, `c < 0`); Hearn & Baker's form elsewhere,
/// where `b² ≈ a·c` (a small sphere far away). With `c` correctly rounded (`norm2_minus_sq`),
/// `b² − a·c` is then good to a few ε, which Hearn & Baker's is not near a huge sphere: there `l`
/// rounds at the sphere's scale, and for a camera 1 above r = 1e4 that cost t up to 1e-4
/// relative near the horizon. Strict `<`, so that a degenerate ray (`a` and `b²` underflowing to
/// 0) takes Hearn & Baker's form and its NaN, a miss, as before.
const DISC_CANCELLATION: f32 = 0.5;

/// The nearest positive root of the ray/sphere quadratic, or `None` when the ray's line misses.
/// The caller still checks `0 < t < tmax`: `t` may be ≤ 0 when the sphere lies behind.
#[inline(always)]
pub fn sphere_t1<R: Real>(
    o: R::V,
    d: R::V,
    pre: &SphereRay1<R>,
    c: R::V,
    r: R,
    formula: SphereFormula,
) -> Option<R> {
    let (_, _, _, tn, tf) = roots1(o, d, pre, c, r, formula)?;
    Some(if tn > R::ZERO { tn } else { tf })
}

/// `c0 = f·f − r²`, as the kernels form it, exceeds this multiple of `f·f` only where the exact
/// `|f|² − r²` is positive: `c0`'s error is at most about 5 ε of `f·f` (three roundings in the
/// dot product, one in `r²`, one in the difference; ε = 2⁻²⁴), and 2⁻²⁰ is 16 ε.
const CLEARLY_OUTSIDE: f32 = 1.0 / (1u32 << 20) as f32;

/// The lanes whose ray starts clearly outside the sphere `(c, r)` and moves away from its
/// centre: `b = −f·d < 0` and `c0 = f·f − r² > 2⁻²⁰·f·f`, formed as `roots8` forms them. No such
/// lane has a root `t > 0` in either formula, so `sphere_t8` gives it no candidate, and a walk
/// may skip the sphere for it:
/// - robust: `q = b − √disc ≤ b < 0` (or NaN, with `disc` NaN and the lane invalid), so
///   `t1 = q/a < 0`, and `t0 = c/q < 0`, since `c` is positive both as `c0` and as its f64
///   re-evaluation (`NORM_CANCELLATION`; the exact value is positive by the margin above);
/// - naive: `a·c0 > 2⁻²⁰·a·f·f ≥ 2⁻²⁰·b²` (Cauchy–Schwarz), so `disc = b² − a·c0` falls below
///   `b²` by more than its roundings, `√disc < |b|`, and both `(b ± √disc)/a < 0`.
///
/// A shadow or reflection ray meets this at its first cell: its own sphere, whose surface it
/// leaves 10⁻² off (`offset`), on the side its direction points to.
#[inline(always)]
pub fn moves_away8(o: Vec3x8, d: Vec3x8, c: Vec3x8, r: F8) -> Mask8 {
    let f = o - c;
    let b = -f.dot(d);
    let ff = f.dot(f);
    let c0 = ff - r * r;
    simd::and(
        simd::lt(b, simd::splat(0.0)),
        simd::gt(c0, simd::splat(CLEARLY_OUTSIDE) * ff),
    )
}

/// The 8-wide `roots1`: the same operations in the same order. Lanes outside the returned mask
/// missed the sphere's line (or were NaN) and their roots are meaningless; when no lane is valid,
/// the other values are not computed (zero) when `EARLY_OUT` is set; a branch-free caller
/// passes `false` and gets the same values in the valid lanes.
// `inline(always)`: as a plain `#[inline]` function LLVM kept it out of line in `closest8`, and
// returning its eight vectors through memory cost 17% of the frame on million_spheres (profiled;
// CPU time per frame 127 → 150 ms, 2 threads).
#[inline(always)]
#[allow(clippy::type_complexity)]
fn roots8<const EARLY_OUT: bool>(
    o: Vec3x8,
    d: Vec3x8,
    pre: &SphereRay8,
    c: Vec3x8,
    r: F8,
    formula: SphereFormula,
) -> (Vec3x8, F8, F8, F8, F8, Mask8) {
    let zero = simd::splat(0.0);
    let f = o - c;
    let b = -f.dot(d);
    let (s, tn, tf, valid) = match formula {
        SphereFormula::Robust => {
            let ff = f.dot(f);
            let rr = r * r;
            let c0 = ff - rr;
            let cancels = simd::lt(c0.abs(), simd::splat(NORM_CANCELLATION) * ff);
            let cc = if simd::any(cancels) {
                simd::select(cancels, simd::norm2_minus_sq(f, r), c0)
            } else {
                c0
            };
            let bb = b * b;
            let ac = pre.a * cc;
            // Hearn & Baker's discriminant as `a·r² − |f × d|²` (the same quantity, the same
            // order of error, and not waiting on `b`: a shorter dependency chain) measured no
            // faster: dense field 1M, 2 threads, three alternating rounds, frame medians
            // 80.3/87.5/87.9 → 83.8/86.9/86.7 ms, primary class 33.4/34.2/33.7 → 30.3/33.8/33.7
            // ms. Not kept.
            //
            // Nor (2026-12-24, AMD EPYC, 2 threads, in-process pairs of 21, the two forms as
            // separate copies of `SphereGrid::closest8`, medians of the pair ratios, new / old):
            // Hearn & Baker's form left out of the grid walk's step when every busy lane takes
            // `b² − a·c` or clearly misses with it (`b² − a·c < −2⁻¹⁶·a·f·f`, far beyond both
            // forms' errors, so both are negative and the lane invalid either way), about 14
            // operations of a step: frame 1.042 on the dense field 1M (faster in 7 of 21),
            // 0.991 on million_spheres. A hit in the outer half of a sphere's disk takes Hearn &
            // Baker's form, so the step's branch goes either way and its mispredictions cost
            // more than the operations.
            let l = f + d * (b * pre.inv_a);
            let hearn_baker = pre.a * (rr - l.dot(l));
            let plain = simd::lt(ac, simd::splat(DISC_CANCELLATION) * bb);
            let disc = simd::select(plain, bb - ac, hearn_baker);
            let valid = simd::ge(disc, zero);
            // Embree-style: mask, then leave early when no lane's line meets the sphere.
            // (Dropping the early-out measured no different: million_spheres, 1 thread,
            // 109–121 ms per frame either way.)
            if EARLY_OUT && simd::none(valid) {
                return (f, b, zero, zero, zero, valid);
            }
            let s = simd::sqrt(disc);
            let q = simd::select(simd::ge(b, zero), b + s, b - s);
            let t0 = cc / q;
            let t1 = q * pre.inv_a;
            // (Measured and not kept, 2026-12-24, AMD EPYC, in-process pairs of 21, 2 threads,
            // the grid walks' copy only: the root taken without ordering the two, `t1` where
            // the origin is inside or on the sphere (`cc ≤ 0`) and `b ≥ 0`, else `t0`, the same
            // root but where rounding orders a tangent's two roots the other way: frame 0.998 on
            // the dense field 1M, 0.993 on million_spheres. Too little for a change of the
            // reference's kernel and of `surface1`'s entering rule with it.)
            let near0 = simd::lt(t0, t1);
            (
                s,
                simd::select(near0, t0, t1),
                simd::select(near0, t1, t0),
                valid,
            )
        }
        SphereFormula::Naive => {
            let cc = f.dot(f) - r * r;
            let disc = b * b - pre.a * cc;
            let valid = simd::ge(disc, zero);
            if EARLY_OUT && simd::none(valid) {
                return (f, b, zero, zero, zero, valid);
            }
            let s = simd::sqrt(disc);
            (s, (b - s) * pre.inv_a, (b + s) * pre.inv_a, valid)
        }
    };
    (f, b, s, tn, tf, valid)
}

/// The 8-wide `sphere_t1`. Lanes outside the returned mask missed the sphere's line (or were
/// NaN) and their `t` is meaningless. `EARLY_OUT`: `roots8`'s early exit (every caller but the
/// grid walk's branch-free step, see `SphereGrid::closest8`); the same values either way.
#[inline(always)] // out of line it cost as much as `roots8` did (see there)
pub fn sphere_t8<const EARLY_OUT: bool>(
    o: Vec3x8,
    d: Vec3x8,
    pre: &SphereRay8,
    c: Vec3x8,
    r: F8,
    formula: SphereFormula,
) -> (F8, Mask8) {
    let (_, _, _, tn, tf, valid) = roots8::<EARLY_OUT>(o, d, pre, c, r, formula);
    (simd::select(simd::gt(tn, simd::splat(0.0)), tn, tf), valid)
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
#[inline(always)]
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
        && admits1(ray.origin, pre, s, i, t)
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
#[inline(always)]
pub fn intersect8_pre(
    p: &RayPacket8,
    pre: &SphereRay8,
    s: &Spheres,
    i: usize,
    formula: SphereFormula,
    hit: &mut Hit8,
) {
    intersect8_pre_checked::<true>(p, pre, s, i, formula, hit)
}

/// `intersect8_pre`, with the box check (`admits8`) made only when `CHECKED`: a caller that
/// checks its final hit itself (`SphereGrid::closest8`) passes `false`.
#[inline(always)]
pub fn intersect8_pre_checked<const CHECKED: bool>(
    p: &RayPacket8,
    pre: &SphereRay8,
    s: &Spheres,
    i: usize,
    formula: SphereFormula,
    hit: &mut Hit8,
) {
    let (c, r) = center8(s, i);
    let (t, valid) = sphere_t8::<true>(p.origin, p.dir, pre, c, r, formula);
    let id = prim_id::SPHERE | i as u32;
    let mut closer = simd::and(
        simd::and(p.active, valid),
        simd::and(simd::gt(t, simd::splat(0.0)), hit.closer(t, id)),
    );
    if simd::any(closer) {
        if CHECKED {
            closer = simd::and(closer, admits8(p.origin, pre, c, r, t));
        }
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
                inv_dir: v(pre.inv_dir),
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
        let (t, valid) = sphere_t8::<true>(ray.origin, ray.dir, &ray.pre, c, r, formula);
        let cand = simd::and(
            valid,
            simd::and(
                simd::gt(t, simd::splat(0.0)),
                simd::le(t, simd::splat(hit.t)),
            ),
        );
        let mut bits = simd::mask_bits(cand) & lanes;
        if bits != 0 {
            bits &= simd::mask_bits(admits8(ray.origin, &ray.pre, c, r, t));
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
        let (t, valid) = sphere_t8::<true>(ray.origin, ray.dir, &ray.pre, c, r, formula);
        let blocked = simd::and(
            valid,
            simd::and(
                simd::gt(t, simd::splat(0.0)),
                simd::lt(t, simd::splat(tmax)),
            ),
        );
        simd::mask_bits(blocked) & lanes != 0
            && simd::mask_bits(simd::and(blocked, admits8(ray.origin, &ray.pre, c, r, t))) & lanes
                != 0
    })
}

/// Any hit of one ray against sphere `i` in `(0, ray.tmax)`.
#[inline]
pub fn occluded1<R: Real>(ray: &Ray1<R>, s: &Spheres, i: usize, formula: SphereFormula) -> bool {
    occluded1_pre(ray, &SphereRay1::new(ray.dir), s, i, formula)
}

/// `occluded1` with the per-ray terms already computed.
#[inline(always)]
pub fn occluded1_pre<R: Real>(
    ray: &Ray1<R>,
    pre: &SphereRay1<R>,
    s: &Spheres,
    i: usize,
    formula: SphereFormula,
) -> bool {
    let (c, r) = center1::<R>(s, i);
    matches!(sphere_t1(ray.origin, ray.dir, pre, c, r, formula),
        Some(t) if t > R::ZERO && t < ray.tmax && admits1(ray.origin, pre, s, i, t))
}

/// The lanes of `p` that sphere `i` blocks in `(0, tmax)`, among the active ones.
#[inline]
pub fn occluded8(p: &RayPacket8, s: &Spheres, i: usize, formula: SphereFormula) -> Mask8 {
    occluded8_pre(p, &SphereRay8::new(p.dir), s, i, formula)
}

/// `occluded8` with the per-ray terms already computed.
#[inline(always)]
pub fn occluded8_pre(
    p: &RayPacket8,
    pre: &SphereRay8,
    s: &Spheres,
    i: usize,
    formula: SphereFormula,
) -> Mask8 {
    let (c, r) = center8(s, i);
    let (t, valid) = sphere_t8::<true>(p.origin, p.dir, pre, c, r, formula);
    let blocked = simd::and(
        simd::and(p.active, valid),
        simd::and(simd::gt(t, simd::splat(0.0)), simd::lt(t, p.tmax)),
    );
    if simd::any(blocked) {
        simd::and(blocked, admits8(p.origin, pre, c, r, t))
    } else {
        blocked
    }
}

/// Where the hit of `ray` on sphere `i` lies and the sphere's unit normal there, facing the
/// incoming ray (as a plane's does): `(point, normal)`.
///
/// The normal is the hit's offset from the centre in the sphere's own frame over `r`, never
/// `(P − C)/r` from a world-space `P`: for r = 1e-3 at 1e4 the f32 spacing of `P` (9.8e-4) is
/// the radius. Nor is it `(O − C) + t·d` evaluated as written, since `t ≈ 1e4` has that same
/// spacing; it is the same vector as `l ∓ (√disc/a)·d`, with `l = f + (b/a)·d` Hearn & Baker's
/// closest point of the line to the centre and `√disc/a` the root's distance from it, both
/// of which the kernel computes to the sphere's own scale. `−` is the near root (the ray
/// enters: the outward normal faces it), `+` the far one (it leaves: the inward normal does),
/// decided by the kernel's own root choice, so a grazing hit never flips.
///
/// The point is `C + offset` where the centre is nearer the world origin than the ray's reach
/// (`|C|∞ + r < |O|∞ + t·|d|∞`: a small sphere far from a camera), else `O + t·d` (a huge
/// sphere seen from close by, where the offset is ~r and `C + offset` would round at that
/// scale): each is then formed at the smaller of the two magnitudes.
#[inline]
pub fn surface1<R: Real>(
    ray: &Ray1<R>,
    s: &Spheres,
    i: usize,
    t: R,
    formula: SphereFormula,
) -> (R::V, R::V) {
    let (c, r) = center1::<R>(s, i);
    let pre = SphereRay1::new(ray.dir);
    let (o, d) = (ray.origin, ray.dir);
    let Some((f, b, sq, tn, _)) = roots1(o, d, &pre, c, r, formula) else {
        // Unreachable for a hit of this sphere; kept total for any caller.
        let p = o + d * t;
        let v = p - c;
        return (p, R::v(v.x() / r, v.y() / r, v.z() / r));
    };
    let entering = tn > R::ZERO;
    let l = f + d * (b * pre.inv_a);
    let k = if entering { -sq } else { sq };
    let v = l + d * (k * pre.inv_a);
    let n = R::v(v.x() / r, v.y() / r, v.z() / r);
    let normal = if entering { n } else { -n };
    let reach = max_abs1::<R>(o) + t * max_abs1::<R>(d);
    let point = if max_abs1::<R>(c) + r < reach {
        c + v
    } else {
        o + d * t
    };
    (point, normal)
}

#[inline]
fn max_abs1<R: Real>(v: R::V) -> R {
    v.x().abs().max(v.y().abs()).max(v.z().abs())
}

#[inline]
fn max_abs8(v: Vec3x8) -> F8 {
    simd::max(simd::max(v.x.abs(), v.y.abs()), v.z.abs())
}

/// The 8-wide `surface1::<f32>` for lanes whose sphere centres and radii were gathered into `c`
/// and `r`, with the same operations in the same order. Lanes that hit no sphere get garbage.
///
/// Forced inline: LLVM kept it out of line (4.8% of a 1-thread profile of the dense field 1M),
/// since it has two callers, and its point and normal came back through memory. Measured
/// 2026-12-24 (AMD EPYC, 2 threads, in-process pairs of 21, the two forms as separate copies of
/// the shading, medians of the pair ratios, inlined / out of line), frame and primary class:
/// dense field 1M 0.982 / 0.981 and again 0.979 / 0.981, million_spheres 0.974 / 0.971,
/// sphere_cube 0.970 / 0.963, the 100k field 1.008 / 0.991. (Before, in separate binaries'
/// rounds, 1 thread, frame medians 171/159/158 → 158/160/153 ms on the dense field 1M: no
/// clear difference, the rounds' noise larger than this.)
///
/// Measured and not kept (2026-12-23, AMD EPYC, 2 threads, in-process pairs, 21 each): the
/// fallback's normal (three divisions) formed only when a lane the caller uses (a mask passed
/// in) is not `valid`: frame 0.987 on the dense field 1M (12 of 21 faster), 1.000 on
/// million_spheres (10 of 21), within the pairs' noise.
#[inline(always)]
pub fn surface8(
    p: &RayPacket8,
    c: Vec3x8,
    r: F8,
    t: F8,
    formula: SphereFormula,
) -> (Vec3x8, Vec3x8) {
    let zero = simd::splat(0.0);
    let pre = SphereRay8::new(p.dir);
    let (o, d) = (p.origin, p.dir);
    let (f, b, sq, tn, _, valid) = roots8::<true>(o, d, &pre, c, r, formula);
    let entering = simd::gt(tn, zero);
    let l = f + d * (b * pre.inv_a);
    let k = simd::select(entering, -sq, sq);
    let v = l + d * (k * pre.inv_a);
    let n = v.div_s(r);
    let normal = Vec3x8::select(entering, n, -n);
    let reach = max_abs8(o) + t * max_abs8(d);
    let local = simd::and(valid, simd::lt(max_abs8(c) + r, reach));
    let point = Vec3x8::select(local, c + v, o + d * t);
    // The `None` fallback of `surface1`.
    let pv = o + d * t;
    let fallback = (pv - c).div_s(r);
    let normal = Vec3x8::select(valid, normal, fallback);
    (point, normal)
}
