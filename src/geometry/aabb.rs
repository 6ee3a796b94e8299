//! Axis-aligned boxes and the ray/box slab test, scalar and 8-wide side by side.
//!
//! The slab test multiplies by a *safe* reciprocal of the direction (`simd::safe_rcp`): a zero
//! component gives a huge finite value instead of inf, so `(min − o) · inv` is never `0 · inf =
//! NaN`. Any remaining inf is ordered correctly by min/max.
//!
//! **Culling by distance, and the kernels' error.** A box is skipped only when the ray enters
//! it beyond `reach(tmax)`, a little past `tmax` (`CULL_SLACK`), and a walk's pending node is
//! reopened on the same rule. The box's entry distance is good to a few ε, but a kernel's `t`
//! for a primitive touching the box's face can come out below it (a sphere's pole touches its
//! box, whose padding is relative to the face's own coordinate: nothing near 0). Culled at
//! `tmax` exactly, such a hit with `tmax` a float step above it was skipped by the BVH walks
//! and found by the grid, which tests no boxes. The slack counts the hits a few ε early; the
//! sphere kernels' box check (`sphere::admits1`) makes the walks agree on the rest, which
//! graze (the test `pole_hits_with_tmax_a_float_step_away_match_the_scalar_walk`).

use crate::real::{Real, Vec3R};
use crate::simd::{self, F8, Mask8, Vec3x8};

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    pub min: [f32; 3],
    pub max: [f32; 3],
}

impl Aabb {
    pub const EMPTY: Aabb = Aabb {
        min: [f32::INFINITY; 3],
        max: [f32::NEG_INFINITY; 3],
    };

    #[inline]
    pub fn grow(&mut self, o: &Aabb) {
        for k in 0..3 {
            self.min[k] = self.min[k].min(o.min[k]);
            self.max[k] = self.max[k].max(o.max[k]);
        }
    }

    #[inline]
    pub fn union(mut self, o: &Aabb) -> Aabb {
        self.grow(o);
        self
    }

    #[inline]
    pub fn grow_point(&mut self, p: [f32; 3]) {
        for k in 0..3 {
            self.min[k] = self.min[k].min(p[k]);
            self.max[k] = self.max[k].max(p[k]);
        }
    }

    /// Half the surface area (all SAH needs); 0 for an empty box.
    #[inline]
    pub fn half_area(&self) -> f32 {
        let e = [
            self.max[0] - self.min[0],
            self.max[1] - self.min[1],
            self.max[2] - self.min[2],
        ];
        if e[0] < 0.0 {
            return 0.0;
        }
        e[0] * e[1] + e[1] * e[2] + e[2] * e[0]
    }

    #[inline]
    pub fn contains(&self, o: &Aabb) -> bool {
        (0..3).all(|k| self.min[k] <= o.min[k] && self.max[k] >= o.max[k])
    }

    #[inline]
    pub fn centroid(&self) -> [f32; 3] {
        [
            0.5 * (self.min[0] + self.max[0]),
            0.5 * (self.min[1] + self.max[1]),
            0.5 * (self.min[2] + self.max[2]),
        ]
    }

    /// The box of a sphere, widened so that it holds every hit the kernels can place on the
    /// sphere, not only the exact f32 sphere: by 4 ε of `|x| + r` at each face `x`. The `|x|`
    /// part covers the rounding of `c ± r` itself (the f64 reference, which tests the same f32
    /// sphere exactly, is then never culled by a box half an ULP too small); the `r` part the
    /// kernels' error at the sphere's own scale, where `O − C` rounds to ε/2 of `|O − C| ≤ r +
    /// t·|d|`: a camera 1e-2 above a floor sphere of radius 1e4 (its top face at y = 0) is placed
    /// up to 5e-4 nearer the surface than it is, and its hits, which the kernel then puts above
    /// the exact top, used to be rejected by the box check (`sphere::admits1`). The `t·|d|`
    /// part is relative to `t` and left to `CULL_SLACK`.
    #[inline]
    pub fn of_sphere(c: [f32; 3], r: f32) -> Aabb {
        let pad = |x: f32| (x.abs() + r) * (4.0 * f32::EPSILON) + f32::MIN_POSITIVE;
        let mut b = Aabb::EMPTY;
        for k in 0..3 {
            let lo = c[k] - r;
            let hi = c[k] + r;
            b.min[k] = lo - pad(lo);
            b.max[k] = hi + pad(hi);
        }
        b
    }
}

/// The 8-wide `Aabb::of_sphere`, lane for lane the same bits: the boxes of eight spheres as
/// `(min, max)`.
#[inline(always)]
pub fn sphere_boxes8(c: Vec3x8, r: F8) -> (Vec3x8, Vec3x8) {
    let pad =
        |x: F8| (x.abs() + r) * simd::splat(4.0 * f32::EPSILON) + simd::splat(f32::MIN_POSITIVE);
    let lo = |c: F8| {
        let v = c - r;
        v - pad(v)
    };
    let hi = |c: F8| {
        let v = c + r;
        v + pad(v)
    };
    (
        Vec3x8::new(lo(c.x), lo(c.y), lo(c.z)),
        Vec3x8::new(hi(c.x), hi(c.y), hi(c.z)),
    )
}

/// The relative slack of every cull by distance: a box entered at `t` is opened for a ray whose
/// closest hit (or segment end) is `tmax` while `t ≤ tmax · (1 + CULL_SLACK)`. 2⁻¹⁶ is 512 ε,
/// well above a kernel's error in `t` for a ray that meets a sphere at a fair angle (a few ε),
/// so those hits are never lost to a box a float step too far; the error of a grazing hit
/// grows as ε/α at an angle α to the surface, past any fixed slack, and `sphere::admits1`
/// handles those. The grid's stop rule takes the same slack the other way (`grid::walk`). The
/// extra boxes opened are those entered within 2⁻¹⁶ of `t` past it: images and node counts per
/// ray of the shipped scenes are unchanged.
pub const CULL_SLACK: f32 = 1.0 / 65536.0;

/// How far a ray with closest hit (or segment end) `tmax` must still look: `tmax · (1 +
/// CULL_SLACK)`, rounded up by at most an ulp, and ∞ for ∞.
#[inline]
pub fn reach<R: Real>(tmax: R) -> R {
    tmax * R::from_f32(1.0 + CULL_SLACK)
}

/// The 8-wide `reach`, lane for lane the same value.
#[inline]
pub fn reach8(tmax: F8) -> F8 {
    tmax * simd::splat(1.0 + CULL_SLACK)
}

/// A ray prepared for slab tests: origin and safe reciprocal direction.
#[derive(Clone, Copy, Debug)]
pub struct SlabRay1<R: Real> {
    pub origin: R::V,
    pub inv_dir: R::V,
}

impl<R: Real> SlabRay1<R> {
    #[inline]
    pub fn new(origin: R::V, dir: R::V) -> Self {
        SlabRay1 {
            origin,
            inv_dir: Self::inv_dir_of(dir),
        }
    }

    /// The safe reciprocal of each direction component (the scalar `simd::safe_rcp`).
    #[inline]
    pub fn inv_dir_of(dir: R::V) -> R::V {
        let rcp = |x: R| {
            let min = R::from_f32(simd::SAFE_RCP_MIN);
            let d = if x.abs() < min {
                if x.to_f64().is_sign_negative() {
                    -min
                } else {
                    min
                }
            } else {
                x
            };
            R::ONE / d
        };
        R::v(rcp(dir.x()), rcp(dir.y()), rcp(dir.z()))
    }
}

/// Entry distance of the ray into `b` within `[0, reach(tmax)]`, or `None` when it misses.
/// `tnear <= tfar` is inclusive, so a ray grazing a face still enters.
#[inline]
pub fn slab1<R: Real>(ray: &SlabRay1<R>, b: &Aabb, tmax: R) -> Option<R> {
    let axis = |o: R, inv: R, lo: f32, hi: f32| {
        let t1 = (R::from_f32(lo) - o) * inv;
        let t2 = (R::from_f32(hi) - o) * inv;
        (t1.min(t2), t1.max(t2))
    };
    let (nx, fx) = axis(ray.origin.x(), ray.inv_dir.x(), b.min[0], b.max[0]);
    let (ny, fy) = axis(ray.origin.y(), ray.inv_dir.y(), b.min[1], b.max[1]);
    let (nz, fz) = axis(ray.origin.z(), ray.inv_dir.z(), b.min[2], b.max[2]);
    let tnear = nx.max(ny).max(nz).max(R::ZERO);
    let tfar = fx.min(fy).min(fz).min(reach(tmax));
    if tnear <= tfar { Some(tnear) } else { None }
}

/// Eight rays prepared for slab tests.
#[derive(Clone, Copy, Debug)]
pub struct SlabRay8 {
    pub origin: Vec3x8,
    pub inv_dir: Vec3x8,
}

impl SlabRay8 {
    #[inline]
    pub fn new(origin: Vec3x8, dir: Vec3x8, kernels: &crate::geometry::KernelConfig) -> Self {
        SlabRay8 {
            origin,
            inv_dir: Vec3x8::new(
                kernels.rcp8(dir.x),
                kernels.rcp8(dir.y),
                kernels.rcp8(dir.z),
            ),
        }
    }
}

/// The 8-wide `slab1`: per-lane entry distance, and the mask of lanes that enter `b` before
/// their `reach(tmax)`. Same operations as `slab1`, so with the exact reciprocal the lanes agree bit for
/// bit. `min`/`max` here drop a NaN operand the way `f32::min`/`max` do.
#[inline]
pub fn slab8(ray: &SlabRay8, b: &Aabb, tmax: F8) -> (F8, Mask8) {
    slab8_boxes(ray, Vec3x8::splat(b.min), Vec3x8::splat(b.max), tmax)
}

/// `slab8` with a box per lane: eight rays against eight boxes, or (with the ray splatted) one
/// ray against the eight child boxes of a wide BVH node (`bvh::wide`).
#[inline]
pub fn slab8_boxes(ray: &SlabRay8, min: Vec3x8, max: Vec3x8, tmax: F8) -> (F8, Mask8) {
    let t1x = (min.x - ray.origin.x) * ray.inv_dir.x;
    let t2x = (max.x - ray.origin.x) * ray.inv_dir.x;
    let t1y = (min.y - ray.origin.y) * ray.inv_dir.y;
    let t2y = (max.y - ray.origin.y) * ray.inv_dir.y;
    let t1z = (min.z - ray.origin.z) * ray.inv_dir.z;
    let t2z = (max.z - ray.origin.z) * ray.inv_dir.z;
    // `fast_min`/`fast_max` are single instructions that return the second operand on NaN. No
    // slab distance is NaN here: `safe_rcp` keeps `inv_dir` finite, so `(b − o) · inv_dir` is
    // finite or ±inf for any finite origin; and for those inputs they equal `f32::min`/`max`,
    // which `slab1` uses. (The NaN-aware `simd::min`/`max` cost about 20% of traversal time.)
    let tnear = simd::fast_max(
        simd::fast_max(
            simd::fast_max(simd::fast_min(t1x, t2x), simd::fast_min(t1y, t2y)),
            simd::fast_min(t1z, t2z),
        ),
        simd::splat(0.0),
    );
    let tfar = simd::fast_min(
        simd::fast_min(
            simd::fast_min(simd::fast_max(t1x, t2x), simd::fast_max(t1y, t2y)),
            simd::fast_max(t1z, t2z),
        ),
        reach8(tmax),
    );
    (tnear, simd::le(tnear, tfar))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `sphere_boxes8` must give `Aabb::of_sphere`'s bits in every lane: the packet box checks
    /// (`sphere::admits8`) and the grid's precomputed ground boxes (`grid::SphereGrid::
    /// rest_ground_boxes`) stand in for each other and for the reference's `admits1`. Hard
    /// cases: a huge ground sphere far below the origin, a tiny sphere at large coordinates
    /// (the pad dominated by `|x|`), a zero centre and radius (the pad's `MIN_POSITIVE`),
    /// negative centres, and a radius in the subnormal range.
    #[test]
    fn sphere_boxes8_match_the_scalar_box_bit_for_bit() {
        let spheres: [([f32; 3], f32); simd::LANES] = [
            ([0.0, -1.0e4, 0.0], 1.0e4),
            ([12345.678, -9876.5, 3.0e7], 1.0e-3),
            ([0.0, 0.0, 0.0], 0.0),
            ([-1.5, -2.25, -3.125], 0.5),
            ([1.0e-30, -1.0e-30, 7.0], 1.0e-40),
            ([100.0, 8.0, -100.0], 0.3),
            ([-4.0e5, 2.5e5, 1.0], 2.0e5),
            ([f32::MIN_POSITIVE, 1.0, -1.0], 3.0),
        ];
        let c = Vec3x8::new(
            simd::from_array(spheres.map(|s| s.0[0])),
            simd::from_array(spheres.map(|s| s.0[1])),
            simd::from_array(spheres.map(|s| s.0[2])),
        );
        let r = simd::from_array(spheres.map(|s| s.1));
        let (min, max) = sphere_boxes8(c, r);
        let lanes = |v: Vec3x8| [v.x, v.y, v.z].map(simd::to_array);
        let (min, max) = (lanes(min), lanes(max));
        for (lane, &(centre, radius)) in spheres.iter().enumerate() {
            let b = Aabb::of_sphere(centre, radius);
            for k in 0..3 {
                assert_eq!(
                    min[k][lane].to_bits(),
                    b.min[k].to_bits(),
                    "lane {lane} min {k}"
                );
                assert_eq!(
                    max[k][lane].to_bits(),
                    b.max[k].to_bits(),
                    "lane {lane} max {k}"
                );
            }
        }
    }
}
