//! Ray/triangle kernels: the watertight test of Woop, Benthin & Wald, "Watertight Ray/Triangle
//! Intersection" (JCGT 2(1), 2013), as `intersect1`/`intersect8` and `occluded1`/`occluded8`,
//! plus the shading terms (barycentrics, geometric and interpolated normals) rebuilt from a hit.
//!
//! Per ray: `kz` is the dominant axis of `d`, `kx`, `ky` the next two (swapped when `d[kz] < 0`
//! to keep the winding), and the shear `Sx = dx/dz`, `Sy = dy/dz`, `Sz = 1/dz` maps the ray onto
//! +z. Per triangle, the vertices relative to the origin are sheared into ray space and the 2D
//! edge functions `U, V, W` are evaluated there. A point on a shared edge gives the same edge
//! value (up to sign) from both triangles, because both evaluate the same expression on the same
//! sheared vertices, so no ray slips between them.
//!
//! The paper re-evaluates `U, V, W` in double precision when one rounds to exactly 0. That is
//! not done here: the packet path has no f64 lanes, and the two widths must agree bit for bit.
//! Without it a zero edge value still counts as inside (the sign test admits zeros), so a ray
//! through an edge or vertex hits at least one of the triangles sharing it: watertightness holds,
//! only the choice among them is left to the closest-t rule.
//!
//! In a packet the dominant axis may differ per lane: the permutation is three lane masks per
//! axis, and vertex components are picked with selects. Picking a component of `P − O` or
//! subtracting picked components is the same rounding, so both widths see the same numbers.
//! No backface culling.

use super::{Hit1, Hit8, Ray1, RayPacket8};
use crate::real::{Real, Vec3R};
use crate::scene::{Shading, Triangles, prim_id};
use crate::simd::{self, F8, Mask8, Vec3x8};

#[inline]
fn comp<R: Real>(v: R::V, k: usize) -> R {
    match k {
        0 => v.x(),
        1 => v.y(),
        _ => v.z(),
    }
}

/// Lane-wise component `k` of `v`, where `m0`/`m1` mark the lanes with `k = 0`/`k = 1`.
#[inline]
fn pick(m0: Mask8, m1: Mask8, v: Vec3x8) -> F8 {
    simd::select(m0, v.x, simd::select(m1, v.y, v.z))
}

#[inline]
pub(crate) fn corners1<R: Real>(tris: &Triangles, i: usize) -> [R::V; 3] {
    let c = tris.corners(i);
    [R::v_f32(c[0]), R::v_f32(c[1]), R::v_f32(c[2])]
}

/// The per-ray terms of the watertight test: axis permutation and shear.
#[derive(Clone, Copy, Debug)]
pub struct TriRay1<R: Real> {
    pub kx: usize,
    pub ky: usize,
    pub kz: usize,
    pub sx: R,
    pub sy: R,
    pub sz: R,
}

impl<R: Real> TriRay1<R> {
    #[inline]
    pub fn new(d: R::V) -> Self {
        let (ax, ay, az) = (d.x().abs(), d.y().abs(), d.z().abs());
        // Ties go to the lower axis; NaN compares false and lands on z, in both widths.
        let kz = if ax >= ay && ax >= az {
            0
        } else if ay >= az {
            1
        } else {
            2
        };
        let (mut kx, mut ky) = ((kz + 1) % 3, (kz + 2) % 3);
        let dz = comp::<R>(d, kz);
        if dz < R::ZERO {
            std::mem::swap(&mut kx, &mut ky);
        }
        TriRay1 {
            kx,
            ky,
            kz,
            sx: comp::<R>(d, kx) / dz,
            sy: comp::<R>(d, ky) / dz,
            sz: R::ONE / dz,
        }
    }
}

/// The 8-wide `TriRay1`: per lane, the permutation as masks (`kx0` = "kx is axis 0", ...), the
/// shear, and the origin already permuted into ray space.
#[derive(Clone, Copy, Debug)]
pub struct TriRay8 {
    kx0: Mask8,
    kx1: Mask8,
    ky0: Mask8,
    ky1: Mask8,
    kz0: Mask8,
    kz1: Mask8,
    sx: F8,
    sy: F8,
    sz: F8,
    ox: F8,
    oy: F8,
    oz: F8,
}

impl TriRay8 {
    #[inline]
    pub fn new(o: Vec3x8, d: Vec3x8) -> Self {
        let (ax, ay, az) = (d.x.abs(), d.y.abs(), d.z.abs());
        let z0 = simd::and(simd::ge(ax, ay), simd::ge(ax, az));
        let z1 = simd::and_not(simd::ge(ay, az), z0);
        let z2 = simd::and_not(simd::and_not(simd::mask_all(), z0), z1);
        let dz = pick(z0, z1, d);
        let neg = simd::lt(dz, simd::splat(0.0));
        let pos = simd::and_not(simd::mask_all(), neg);
        // Unswapped: kz = 0 → (kx, ky) = (1, 2); kz = 1 → (2, 0); kz = 2 → (0, 1).
        let kx0 = simd::or(simd::and(z2, pos), simd::and(z1, neg));
        let kx1 = simd::or(simd::and(z0, pos), simd::and(z2, neg));
        let ky0 = simd::or(simd::and(z1, pos), simd::and(z2, neg));
        let ky1 = simd::or(simd::and(z2, pos), simd::and(z0, neg));
        let one = simd::splat(1.0);
        TriRay8 {
            kx0,
            kx1,
            ky0,
            ky1,
            kz0: z0,
            kz1: z1,
            sx: pick(kx0, kx1, d) / dz,
            sy: pick(ky0, ky1, d) / dz,
            sz: one / dz,
            ox: pick(kx0, kx1, o),
            oy: pick(ky0, ky1, o),
            oz: pick(z0, z1, o),
        }
    }
}

/// The edge functions `(U, V, W)`, `det = U + V + W` and the scaled distance `T` of the ray
/// against the triangle `p0 p1 p2`; `t = T / det`, barycentrics `(U, V, W) / det`.
#[inline]
fn edges1<R: Real>(o: R::V, pre: &TriRay1<R>, p: [R::V; 3]) -> (R, R, R, R, R, [R; 3]) {
    let (kx, ky, kz) = (pre.kx, pre.ky, pre.kz);
    let a = p[0] - o;
    let b = p[1] - o;
    let c = p[2] - o;
    let (az, bz, cz) = (comp::<R>(a, kz), comp::<R>(b, kz), comp::<R>(c, kz));
    let ax = comp::<R>(a, kx) - pre.sx * az;
    let ay = comp::<R>(a, ky) - pre.sy * az;
    let bx = comp::<R>(b, kx) - pre.sx * bz;
    let by = comp::<R>(b, ky) - pre.sy * bz;
    let cx = comp::<R>(c, kx) - pre.sx * cz;
    let cy = comp::<R>(c, ky) - pre.sy * cz;
    let u = cx * by - cy * bx;
    let v = ax * cy - ay * cx;
    let w = bx * ay - by * ax;
    let det = u + v + w;
    let z = [pre.sz * az, pre.sz * bz, pre.sz * cz];
    let t = u * z[0] + v * z[1] + w * z[2];
    (u, v, w, det, t, z)
}

/// The 8-wide `edges1` for the broadcast triangle `p`.
#[inline]
fn edges8(pre: &TriRay8, p: [[f32; 3]; 3]) -> (F8, F8, F8, F8, F8, [F8; 3]) {
    // (P − O)[k] is P[k] − O[k]: the same rounding as the scalar form.
    let rel = |v: [f32; 3]| {
        let v = Vec3x8::splat(v);
        (
            pick(pre.kx0, pre.kx1, v) - pre.ox,
            pick(pre.ky0, pre.ky1, v) - pre.oy,
            pick(pre.kz0, pre.kz1, v) - pre.oz,
        )
    };
    let (ax, ay, az) = rel(p[0]);
    let (bx, by, bz) = rel(p[1]);
    let (cx, cy, cz) = rel(p[2]);
    let ax = ax - pre.sx * az;
    let ay = ay - pre.sy * az;
    let bx = bx - pre.sx * bz;
    let by = by - pre.sy * bz;
    let cx = cx - pre.sx * cz;
    let cy = cy - pre.sy * cz;
    let u = cx * by - cy * bx;
    let v = ax * cy - ay * cx;
    let w = bx * ay - by * ax;
    let det = u + v + w;
    let z = [pre.sz * az, pre.sz * bz, pre.sz * cz];
    let t = u * z[0] + v * z[1] + w * z[2];
    (u, v, w, det, t, z)
}

/// `T` (`edges1`'s scaled distance) is trusted where its magnitude lies in `[2⁻¹⁰⁰, 2¹⁰⁰]`;
/// outside, `t = T / det` is formed again from the edge values scaled by a power of two
/// (`rescaled_t1`).
const T_SAFE_MIN: f32 = 7.888_609e-31; // 2⁻¹⁰⁰
const T_SAFE_MAX: f32 = 1.267_650_6e30; // 2¹⁰⁰

/// The power of two `k = 2⁻ᵉ` for `det`'s exponent `e` (clamped to `[−126, 126]`), so that
/// `k·det` lies in `[1, 2)` for any normal `det` in f32's range (`[2, 4)` at its largest
/// exponent, 127, where `k` stops at 2⁻¹²⁶, the smallest normal power of two): the scale
/// `rescaled_t1` and `rescaled_t8` give the edge values. Formed from the f64 value's exponent,
/// which is the f32 one's for a normal f32 (and below −126 for a subnormal one, clamped as
/// `det_scale8` clamps f32's biased exponent 0).
#[inline]
fn det_scale1<R: Real>(det: R) -> R {
    let e = ((det.to_f64().to_bits() >> 52) & 0x7ff) as i64 - 1023;
    let e = e.clamp(-126, 126);
    R::from_f64(f64::from_bits(((1023 - e) as u64) << 52))
}

/// `t = T / det` for a ray whose `T` left `[T_SAFE_MIN, T_SAFE_MAX]`: a triangle far below or
/// above unit size as seen from the ray (`scenes/stability/tiny_triangle.toml`, edges of 6·10⁻¹⁴
/// seen from 10⁻¹³). `T` is of the order of the vertices' distances cubed, and below about
/// 2·10⁻¹³ (or above 7·10¹²) it leaves f32's normal range: it lost its bits as a subnormal (or
/// overflowed), and the f32 paths shaded the wrong point while `reference64` did not. Here the
/// edge values (of the order of the distances squared, still in range) are first multiplied by
/// `k = det_scale1(det)`, a power of two, so that `k·T` is of the order of the distances. Where
/// neither form leaves the normal range the two give the same `t` bit for bit (a power of two
/// scales exactly), so the trigger's bounds only decide where the slower form is taken; every
/// shipped scene but the stability scene renders byte-identically. The trigger's test, in every
/// triangle test that has a hit lane, measured within the noise (2026-12-25, AMD EPYC Zen 5, 2
/// threads, cross-binary, three alternating rounds, medians of 7 frames): meshes.toml
/// 17.5/15.7/19.2 → 13.7/15.6/14.3 ms, minima 14.1/14.1/13.9 → 13.4/14.7/14.1 ms.
#[inline]
fn rescaled_t1<R: Real>(u: R, v: R, w: R, det: R, z: [R; 3]) -> R {
    let k = det_scale1(det);
    ((u * k) * z[0] + (v * k) * z[1] + (w * k) * z[2]) / (det * k)
}

/// The 8-wide `rescaled_t1`, the same operations in the same order.
#[inline]
fn rescaled_t8(u: F8, v: F8, w: F8, det: F8, z: [F8; 3]) -> F8 {
    let k = det_scale8(det);
    ((u * k) * z[0] + (v * k) * z[1] + (w * k) * z[2]) / (det * k)
}

/// The 8-wide `det_scale1`, from f32's biased exponent.
#[inline]
fn det_scale8(det: F8) -> F8 {
    let bits: simd::U8 = wide::bytemuck::cast(det);
    let biased = (bits >> 23u32) & simd::u_splat(0xff);
    // Biased exponent b (e = b − 127) clamped to [1, 253]: k = 2^(127 − b), biased 254 − b.
    let b = biased.max(simd::u_splat(1)).min(simd::u_splat(253));
    wide::bytemuck::cast((simd::u_splat(254) - b) << 23u32)
}

/// The hit distance of the ray on triangle `i`, or `None` when the ray's line passes outside it
/// or the triangle is degenerate as seen from the ray. The caller checks `0 < t < tmax`.
#[inline]
pub fn triangle_t1<R: Real>(o: R::V, pre: &TriRay1<R>, tris: &Triangles, i: usize) -> Option<R> {
    let (u, v, w, det, t, zs) = edges1(o, pre, corners1::<R>(tris, i));
    let z = R::ZERO;
    if (u < z || v < z || w < z) && (u > z || v > z || w > z) {
        return None;
    }
    // (A NaN `det` passes here and gives a NaN `t`, which the caller's `t > 0` rejects.)
    if det == z {
        return None;
    }
    let magnitude = t.abs();
    if !(magnitude >= R::from_f32(T_SAFE_MIN) && magnitude <= R::from_f32(T_SAFE_MAX)) {
        return Some(rescaled_t1(u, v, w, det, zs));
    }
    Some(t / det)
}

/// The 8-wide `triangle_t1`: `t` and the lanes whose line meets the triangle.
#[inline]
pub fn triangle_t8(pre: &TriRay8, tris: &Triangles, i: usize) -> (F8, Mask8) {
    let (u, v, w, det, t, zs) = edges8(pre, tris.corners(i));
    let z = simd::splat(0.0);
    let any_neg = simd::or(simd::or(simd::lt(u, z), simd::lt(v, z)), simd::lt(w, z));
    let any_pos = simd::or(simd::or(simd::gt(u, z), simd::gt(v, z)), simd::gt(w, z));
    let inside = simd::and_not(simd::mask_all(), simd::and(any_neg, any_pos));
    let valid = simd::and(inside, simd::or(simd::lt(det, z), simd::gt(det, z)));
    if simd::none(valid) {
        return (z, valid);
    }
    // `rescaled_t1`'s lanes (none in any shipped scene but the stability scene's).
    let magnitude = t.abs();
    let safe = simd::and(
        simd::ge(magnitude, simd::splat(T_SAFE_MIN)),
        simd::le(magnitude, simd::splat(T_SAFE_MAX)),
    );
    let plain = t / det;
    if simd::none(simd::and_not(valid, safe)) {
        return (plain, valid);
    }
    (
        simd::select(safe, plain, rescaled_t8(u, v, w, det, zs)),
        valid,
    )
}

/// Closest hit of one ray against triangle `i`: updates `hit` when `0 < t < hit.t`.
#[inline]
pub fn intersect1<R: Real>(
    ray: &Ray1<R>,
    pre: &TriRay1<R>,
    tris: &Triangles,
    i: usize,
    hit: &mut Hit1<R>,
) {
    if let Some(t) = triangle_t1(ray.origin, pre, tris, i)
        && t > R::ZERO
        && t < hit.t
    {
        hit.t = t;
        hit.prim = prim_id::TRIANGLE | i as u32;
    }
}

/// Closest hit of eight rays against triangle `i` (broadcast). Inactive lanes are never changed.
#[inline]
pub fn intersect8(p: &RayPacket8, pre: &TriRay8, tris: &Triangles, i: usize, hit: &mut Hit8) {
    let (t, valid) = triangle_t8(pre, tris, i);
    let closer = simd::and(
        simd::and(p.active, valid),
        simd::and(simd::gt(t, simd::splat(0.0)), simd::lt(t, hit.t)),
    );
    if simd::any(closer) {
        hit.t = simd::select(closer, t, hit.t);
        hit.prim = simd::select_u(
            closer,
            simd::u_splat(prim_id::TRIANGLE | i as u32),
            hit.prim,
        );
    }
}

/// Any hit of one ray against triangle `i` in `(0, ray.tmax)`.
#[inline]
pub fn occluded1<R: Real>(ray: &Ray1<R>, pre: &TriRay1<R>, tris: &Triangles, i: usize) -> bool {
    matches!(triangle_t1(ray.origin, pre, tris, i), Some(t) if t > R::ZERO && t < ray.tmax)
}

/// The lanes of `p` that triangle `i` blocks in `(0, tmax)`, among the active ones.
#[inline]
pub fn occluded8(p: &RayPacket8, pre: &TriRay8, tris: &Triangles, i: usize) -> Mask8 {
    let (t, valid) = triangle_t8(pre, tris, i);
    simd::and(
        simd::and(p.active, valid),
        simd::and(simd::gt(t, simd::splat(0.0)), simd::lt(t, p.tmax)),
    )
}

// ----- shading terms ---------------------------------------------------------------------------
// Shading rebuilds everything from (ray, t, prim id), as sphere shading rebuilds (P − C)/r. The
// packet path calls these scalar f32 forms lane by lane for its triangle lanes, so both paths
// shade triangles with the same operations.

/// The barycentric weights of vertices `v0, v1, v2` of triangle `i` where `ray` meets it.
#[inline]
pub fn barycentrics1<R: Real>(ray: &Ray1<R>, tris: &Triangles, i: usize) -> [R; 3] {
    let pre = TriRay1::<R>::new(ray.dir);
    let (u, v, w, det, _, _) = edges1(ray.origin, &pre, corners1::<R>(tris, i));
    [u / det, v / det, w / det]
}

/// The unit geometric normal `normalize((p1 − p0) × (p2 − p0))` of triangle `i` (unoriented).
///
/// The cross product's squared length is of the order of the edges' fourth power, which leaves
/// f32's range for edges longer than about 4·10⁹ (or shorter than about 10⁻¹¹): then the normal
/// was 0 (or NaN), and the triangle rendered black in the f32 paths while `reference64` lit it
/// (stability scene `scenes/stability/huge_triangle.toml`). There the cross product is first
/// divided by its largest component, which is exact up to rounding and keeps the square in
/// range. Elsewhere the plain form is kept, so that every other normal is as before, bit for
/// bit. (The bound is f32's in both widths: in f64, where the square would not leave the
/// range, only triangles with edges below about 10⁻¹¹ take the scaled form, which can move
/// their normal by an ulp.)
#[inline]
pub fn geometric_normal1<R: Real>(tris: &Triangles, i: usize) -> R::V {
    let p = corners1::<R>(tris, i);
    let n = R::cross(p[1] - p[0], p[2] - p[0]);
    let len2 = R::dot(n, n);
    if len2.is_finite() && len2 >= R::from_f32(f32::MIN_POSITIVE) {
        return R::normalize(n);
    }
    let big = n.x().abs().max(n.y().abs()).max(n.z().abs());
    if !(big > R::ZERO) || !big.is_finite() {
        // A degenerate triangle (no area, or not finite): as before.
        return R::normalize(n);
    }
    R::normalize(R::v(n.x() / big, n.y() / big, n.z() / big))
}

/// `normalize(b0·n0 + b1·n1 + b2·n2)` for triangle `i`, or `None` when the interpolated normal
/// has no length (opposing vertex normals) and cannot be normalized.
#[inline]
pub fn interpolated_normal1<R: Real>(tris: &Triangles, i: usize, b: [R; 3]) -> Option<R::V> {
    let n0 = R::v_f32(tris.normal(tris.v0[i]));
    let n1 = R::v_f32(tris.normal(tris.v1[i]));
    let n2 = R::v_f32(tris.normal(tris.v2[i]));
    let n = n0 * b[0] + n1 * b[1] + n2 * b[2];
    let len2 = R::dot(n, n);
    if len2 > R::ZERO && len2.is_finite() {
        Some(R::normalize(n))
    } else {
        None
    }
}

/// The shading normal and the geometric normal of a hit on triangle `i`, both flipped to face
/// the ray (to the side it came from). The shading normal is the interpolated one for a smooth
/// mesh and the geometric one for a flat mesh (or where interpolation has no length).
#[inline]
pub fn normals1<R: Real>(ray: &Ray1<R>, tris: &Triangles, i: usize) -> (R::V, R::V) {
    let face = |n: R::V| {
        if R::dot(n, ray.dir) > R::ZERO { -n } else { n }
    };
    let geo = face(geometric_normal1::<R>(tris, i));
    let shading = match tris.shading(i) {
        Shading::Flat => geo,
        Shading::Smooth => {
            let b = barycentrics1(ray, tris, i);
            interpolated_normal1(tris, i, b).map_or(geo, face)
        }
    };
    (shading, geo)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::real::Real;

    /// One triangle with the given corners (no mesh information: the kernels read none).
    fn one_triangle(p: [[f32; 3]; 3]) -> Triangles {
        Triangles {
            px: p.iter().map(|v| v[0]).collect(),
            py: p.iter().map(|v| v[1]).collect(),
            pz: p.iter().map(|v| v[2]).collect(),
            v0: vec![0],
            v1: vec![1],
            v2: vec![2],
            mesh: vec![0],
            ..Triangles::default()
        }
    }

    /// Eight rays from `eye` at the triangle's inside (barycentric points spread over it).
    fn rays_at(eye: [f32; 3], p: [[f32; 3]; 3]) -> [[f32; 3]; 8] {
        let weights = [
            [0.2, 0.3, 0.5],
            [0.6, 0.2, 0.2],
            [0.1, 0.1, 0.8],
            [0.34, 0.33, 0.33],
            [0.45, 0.45, 0.1],
            [0.05, 0.9, 0.05],
            [0.7, 0.05, 0.25],
            [0.25, 0.5, 0.25],
        ];
        weights.map(|w| {
            let q: [f32; 3] =
                std::array::from_fn(|k| w[0] * p[0][k] + w[1] * p[1][k] + w[2] * p[2][k]);
            let d: [f32; 3] = std::array::from_fn(|k| q[k] - eye[k]);
            let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            d.map(|x| x / n)
        })
    }

    /// `det_scale8` must give `det_scale1`'s power of two in every lane, the subnormal, huge,
    /// negative and non-finite determinants included: the two widths' rescaled `t` agree only
    /// if their scales do.
    #[test]
    fn det_scales_agree_in_both_widths() {
        let dets = [
            [
                1.0,
                1.5,
                -3.0e-27,
                1.0e-40,
                f32::MIN_POSITIVE,
                3.0e38,
                -2.5e10,
                f32::MAX,
            ],
            [
                0.75,
                f32::INFINITY,
                f32::NAN,
                1.0e-45,
                -1.0e30,
                6.1e-5,
                2.0,
                0.0,
            ],
        ];
        for lanes in dets {
            let k8 = simd::to_array(det_scale8(simd::from_array(lanes)));
            for (det, k) in lanes.into_iter().zip(k8) {
                let k1 = det_scale1::<f32>(det);
                assert_eq!(
                    k.to_bits(),
                    k1.to_bits(),
                    "det {det:e}: {k:e} against {k1:e}"
                );
                assert!(k.is_finite() && k > 0.0, "det {det:e}: scale {k:e}");
                if det.is_finite() && det != 0.0 && det.abs() >= f32::MIN_POSITIVE {
                    let m = (det * k).abs();
                    // [1, 2), or [2, 4) for f32's largest exponent (k = 2⁻¹²⁶ at most).
                    assert!((1.0..4.0).contains(&m), "det {det:e}: k·det = {m:e}");
                }
            }
        }
    }

    /// Where `T` is in range the rescaled form must give the plain `t` bit for bit (a power of
    /// two scales exactly), in f32 and in f64: the trigger then only decides where the slower
    /// form runs. Triangles of unit size seen from a few units away, every lane a hit.
    #[test]
    fn rescaled_t_is_the_plain_t_where_t_is_in_range() {
        let p = [[-1.0, -0.5, 4.0], [1.5, -0.25, 5.0], [0.2, 1.25, 4.5]];
        let tris = one_triangle(p);
        for eye in [[0.0, 0.0, 0.0], [0.3, -2.0, -1.0], [-4.0, 3.0, 9.0]] {
            for d in rays_at(eye, p) {
                fn check<R: Real>(eye: [f32; 3], d: [f32; 3], tris: &Triangles) {
                    let pre = TriRay1::<R>::new(R::v_f32(d));
                    let (u, v, w, det, t, z) = edges1(R::v_f32(eye), &pre, corners1::<R>(tris, 0));
                    let plain = t / det;
                    let rescaled = rescaled_t1(u, v, w, det, z);
                    assert!(plain.to_f64() > 0.0, "a hit: {}", plain.to_f64());
                    assert_eq!(
                        rescaled.to_f64().to_bits(),
                        plain.to_f64().to_bits(),
                        "eye {eye:?}, dir {d:?}"
                    );
                }
                check::<f32>(eye, d, &tris);
                check::<f64>(eye, d, &tris);
            }
        }
    }

    /// Hard case: triangles far below and above unit size, seen from a distance of their own
    /// size (`scenes/stability/tiny_triangle.toml`). `T` is of the order of that distance cubed
    /// and left f32's normal range below a scale of about 2·10⁻¹³ (it came out subnormal or 0,
    /// and `t` with it) and above about 7·10¹² (∞). Each lane's `t` must now equal the scalar
    /// f32 kernel's bit for bit, and be within 2⁻¹⁸ of the f64 kernel's, relative.
    #[test]
    fn tiny_and_huge_triangles_hit_at_the_f64_distance() {
        let base = [[-1.0f32, -0.5, 4.0], [1.5, -0.25, 5.0], [0.2, 1.25, 4.5]];
        let eye0 = [0.3f32, -2.0, -1.0];
        for scale in [1.0e-20f32, 1.0e-17, 3.0e-14, 1.0e13, 1.0e18] {
            let p = base.map(|v| v.map(|x| x * scale));
            let eye = eye0.map(|x| x * scale);
            let tris = one_triangle(p);
            let dirs = rays_at(eye, p);
            let o = Vec3x8::splat(eye);
            let d = Vec3x8::from_lanes(dirs);
            let (t8, valid) = triangle_t8(&TriRay8::new(o, d), &tris, 0);
            assert_eq!(
                simd::mask_bits(valid),
                0xff,
                "scale {scale:e}: every lane hits"
            );
            for (lane, dir) in dirs.into_iter().enumerate() {
                let t = simd::to_array(t8)[lane];
                let t32 =
                    triangle_t1::<f32>(f32::v_f32(eye), &TriRay1::new(f32::v_f32(dir)), &tris, 0)
                        .expect("the scalar f32 kernel hits");
                let t64 =
                    triangle_t1::<f64>(f64::v_f32(eye), &TriRay1::new(f64::v_f32(dir)), &tris, 0)
                        .expect("the f64 kernel hits");
                assert_eq!(t.to_bits(), t32.to_bits(), "scale {scale:e}, lane {lane}");
                let rel = (t as f64 - t64).abs() / t64;
                assert!(
                    rel < 2f64.powi(-18),
                    "scale {scale:e}, lane {lane}: t {t:e}, f64 {t64:e}"
                );
            }
        }
    }
}
