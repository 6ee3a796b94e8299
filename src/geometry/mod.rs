//! Rays, hits and the ray/primitive kernels, each in a scalar (`*1`) and an 8-wide (`*8`) form
//! side by side, with the same formulas in the same order of operations.
//!
//! Neither form uses fused multiply-add: `wide` fuses only when the FMA target feature is on, so
//! FMA in one form would make the default-target build disagree with the native one. (DESIGN.md
//! measured explicit FMA at 3–12% in a ray–sphere kernel; we keep bit-identical t instead.)
//! Measured here (2026-12-21) before any such change: fused multiply-adds in the grid walk's
//! step alone (`sphere_t8`'s dot products and its `l = f + d·(b/a)`, and the DDA's boundary
//! distances; 12 FMAs a step, the scalar reference left as it was, so for timing only), the two
//! forms alternating frame by frame in one process, medians of the pair ratios, new / old:
//! dense field 1M 0.998 (1 thread, 15 pairs), 0.982 and 0.999 (2 threads, 15 and 20 pairs),
//! million_spheres 0.997 (1 thread). At most 2%, not worth an exact software FMA for the
//! default-target build's scalar and 8-wide forms.

pub mod aabb;
pub mod offset;
pub mod plane;
pub mod sphere;
pub mod triangle;

use crate::real::Real;
use crate::scene::prim_id;
use crate::simd::{F8, LANES, Mask8, U8, Vec3x8};

/// One ray. Hits are accepted for `0 < t < tmax`: secondary origins are already offset off the
/// surface, so no `tmin` epsilon is needed.
#[derive(Clone, Copy, Debug)]
pub struct Ray1<R: Real> {
    pub origin: R::V,
    pub dir: R::V,
    pub tmax: R,
}

/// The closest hit so far: its distance and primitive id (`prim_id::MISS` if none).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit1<R: Real> {
    pub t: R,
    pub prim: u32,
}

impl<R: Real> Hit1<R> {
    #[inline]
    pub fn miss(tmax: R) -> Self {
        Hit1 {
            t: tmax,
            prim: prim_id::MISS,
        }
    }

    #[inline]
    pub fn is_hit(&self) -> bool {
        self.prim != prim_id::MISS
    }

    /// The hit update's rule, shared by every traversal: a candidate at `t` on `prim` replaces
    /// this hit when it is nearer, or at exactly the same `t` when its id is lower (the tie rule
    /// that makes the closest hit independent of the order primitives are tested in, so that the
    /// binary and wide BVH walks agree). A miss never ties: ids are compared plus one, wrapping,
    /// so `MISS` compares as 0 and a candidate at exactly `tmax` is still rejected.
    #[inline]
    pub fn closer(&self, t: R, prim: u32) -> bool {
        t < self.t || (t == self.t && prim.wrapping_add(1) < self.prim.wrapping_add(1))
    }
}

/// Eight rays in SoA form with an active mask. Kernels never change an inactive lane's result.
#[derive(Clone, Copy, Debug)]
pub struct RayPacket8 {
    pub origin: Vec3x8,
    pub dir: Vec3x8,
    pub tmax: F8,
    pub active: Mask8,
}

/// The hit sphere of each lane as the grid walk read it (centre, radius, material), so that
/// shading need not load it again from the scene's arrays: the same `f32` values, so the same
/// shading bit for bit. `lanes` are the lanes that hold one (the others load as before).
#[derive(Clone, Copy, Debug)]
pub struct SphereRecord8 {
    pub center: Vec3x8,
    pub radius: F8,
    pub material: U8,
    pub lanes: Mask8,
}

impl SphereRecord8 {
    /// No lane holds a record.
    pub fn none() -> Self {
        let zero = crate::simd::splat(0.0);
        SphereRecord8 {
            center: Vec3x8::new(zero, zero, zero),
            radius: zero,
            material: crate::simd::u_splat(0),
            lanes: crate::simd::mask_none(),
        }
    }

    /// Takes lanes `m` from the given sphere data.
    #[inline(always)]
    pub fn set(&mut self, m: Mask8, center: Vec3x8, radius: F8, material: U8) {
        self.center = Vec3x8::select(m, center, self.center);
        self.radius = crate::simd::select(m, radius, self.radius);
        self.material = crate::simd::select_u(m, material, self.material);
    }
}

/// Eight closest hits: `t` starts at the ray's `tmax`, `prim` at `prim_id::MISS`.
#[derive(Clone, Copy, Debug)]
pub struct Hit8 {
    pub t: F8,
    pub prim: U8,
}

impl Hit8 {
    #[inline]
    pub fn miss(tmax: F8) -> Self {
        Hit8 {
            t: tmax,
            prim: crate::simd::u_splat(prim_id::MISS),
        }
    }

    /// `Hit1::closer` for eight lanes against one primitive: the lanes whose candidate `t`
    /// replaces the current hit (before any validity or activity mask).
    #[inline]
    pub fn closer(&self, t: F8, prim: u32) -> Mask8 {
        self.closer_lanes(t, crate::simd::u_splat(prim), crate::simd::mask_all())
    }

    /// `closer` with a primitive id per lane (`ids`), for walks that test a different primitive
    /// in each lane (the grid). `candidate`: the lanes whose `t` is a valid, active root.
    #[inline(always)]
    pub fn closer_lanes(&self, t: F8, ids: crate::simd::U8, candidate: Mask8) -> Mask8 {
        use crate::simd;
        let nearer = simd::and(candidate, simd::lt(t, self.t));
        let tie = simd::and(candidate, simd::eq(t, self.t));
        // An exact tie is rare: the id comparison only runs when one occurs.
        if simd::none(tie) {
            return nearer;
        }
        let one = simd::u_splat(1);
        simd::or(
            nearer,
            simd::and(tie, simd::u_lt(ids + one, self.prim + one)),
        )
    }

    /// Lane `i` as a scalar hit.
    #[inline]
    pub fn lane(&self, i: usize) -> Hit1<f32> {
        Hit1 {
            t: self.t.as_array()[i],
            prim: crate::simd::u_to_array(self.prim)[i],
        }
    }
}

impl RayPacket8 {
    /// Lane `i` as a scalar ray.
    #[inline]
    pub fn lane(&self, i: usize) -> Ray1<f32> {
        Ray1 {
            origin: f32::v_f32(self.origin.lane(i)),
            dir: f32::v_f32(self.dir.lane(i)),
            tmax: self.tmax.as_array()[i],
        }
    }

    /// Packs eight scalar rays; lanes whose bit is clear in `active_bits` are inactive.
    pub fn from_rays(rays: &[Ray1<f32>; LANES], active_bits: u32) -> Self {
        let to3 = |v: glam::Vec3A| [v.x, v.y, v.z];
        let mut tmax = [0.0; LANES];
        for (i, r) in rays.iter().enumerate() {
            tmax[i] = r.tmax;
        }
        RayPacket8 {
            origin: Vec3x8::from_lanes(std::array::from_fn(|i| to3(rays[i].origin))),
            dir: Vec3x8::from_lanes(std::array::from_fn(|i| to3(rays[i].dir))),
            tmax: F8::new(tmax),
            active: crate::simd::mask_from_bits(active_bits),
        }
    }
}

// The kernel knobs are resolved once, in `render::policy`; every kernel reads them from there.
pub use crate::render::policy::KernelConfig;
