//! The scene's query engine: answers closest-hit and any-hit for one ray or a packet, over the
//! spheres and the triangles (each through its own BVH, or brute force) and the planes (always
//! tested apart).
//!
//! Both renderers take an `Accel`, so the scalar reference and the packet path always run on the
//! same geometry in the same (leaf) order through the same tree.

use std::time::{Duration, Instant};

use crate::bvh::traverse::WalkStats;
use crate::bvh::wide::WideBvh;
use crate::bvh::{self, BuildParams, Bvh};
use crate::geometry::aabb::{Aabb, SlabRay8};
use crate::geometry::sphere::{SphereRay1, SphereRay1x8, SphereRay8};
use crate::geometry::triangle::{self, TriRay1, TriRay8};
use crate::geometry::{Hit1, Hit8, KernelConfig, Ray1, RayPacket8, SphereRecord8, plane, sphere};
use crate::grid::{GridRule, SphereGrid};
use crate::real::Real;
use crate::scene::Scene;
use crate::simd::{self, Mask8};

/// How spheres (and triangles, which have a BVH of their own) are searched.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum SphereSearch {
    /// Through a binned-SAH BVH per primitive kind, and for packets through a sphere grid where
    /// `GridRule` accepts the scene (the default).
    #[default]
    Bvh,
    /// The BVHs only, never a grid (`--no-grid`).
    BvhOnly,
    /// Every sphere and triangle for every ray: the baseline the BVHs are tested against.
    BruteForce,
}

/// Counters of the queries themselves.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct QueryStats {
    pub closest: WalkStats,
    pub occluded: WalkStats,
    /// Plane kernel calls (one per plane per query; a packet query counts once): zero in a
    /// scene without planes.
    pub plane_tests: u64,
    /// Ray/triangle kernel calls (a packet call counts once): zero in a scene without triangles.
    pub triangle_tests: u64,
}

impl QueryStats {
    pub fn merge(&mut self, o: &QueryStats) {
        self.closest.nodes += o.closest.nodes;
        self.closest.leaves += o.closest.leaves;
        self.closest.cells += o.closest.cells;
        self.occluded.nodes += o.occluded.nodes;
        self.occluded.leaves += o.occluded.leaves;
        self.occluded.cells += o.occluded.cells;
        self.plane_tests += o.plane_tests;
        self.triangle_tests += o.triangle_tests;
    }
}

/// A scene prepared for queries: spheres permuted into BVH leaf order, plus the BVH.
pub struct Accel {
    pub scene: Scene,
    pub sphere_bvh: Option<Bvh>,
    /// The sphere BVH collapsed to 8-wide nodes (same leaves, so the same sphere order), walked
    /// by single rays: the sparse packets of `closest8_adaptive`/`occluded8_adaptive`. Built on
    /// request (`build_wide`) only: the default renderer does not use it (see
    /// `SINGLE_RAY_MAX_LANES`), and it costs 12 bytes per sphere and a collapse pass.
    pub sphere_wide: Option<WideBvh>,
    /// A uniform grid over the spheres (`grid`), walked by the packet queries in place of the
    /// sphere BVH when the scene suits one (`GridRule`); `None` otherwise. The BVH stays: the
    /// reference and the single-ray queries use it, and packets the grid declines.
    pub sphere_grid: Option<SphereGrid>,
    /// Why there is no sphere grid, where the scene has a sphere BVH but no grid (the
    /// `GridRule` test it failed, or `--no-grid`), for `info` and `bench`.
    pub grid_declined: Option<String>,
    /// One BVH per primitive kind: triangles have their own, over the faces in leaf order. One
    /// shared BVH over spheres and triangles was not tried or measured.
    pub triangle_bvh: Option<Bvh>,
    pub kernels: KernelConfig,
    /// Time of the BVH builds (and of `build_wide`).
    pub build_time: Duration,
    /// Time of the sphere grid's build (zero without one).
    pub grid_build_time: Duration,
    /// Packets with at most this many active lanes are traced one ray at a time (see
    /// `closest8_adaptive`); 0 traces every packet as a packet.
    pub single_ray_max_lanes: u32,
    /// Regroup each reflection wave by direction octant before tracing it (an experiment; see
    /// `SORT_WAVES`).
    pub sort_waves: bool,
}

/// `Accel::overlap_warnings`' bound on the sphere BVH's SAH cost. The shipped scenes are at 1
/// to 463 (SCENE.md's field 9.0, million_spheres' flat layer 159, sphere_cube 463). The cost of
/// a lattice grows with its side, so a cube of 10⁹ spheres would be near 5,000; one sphere
/// repeated 1,000,000 times is at 2.0·10⁶.
pub const OVERLAP_SAH_COST: f64 = 1e5;

/// The triangle BVHs' SAH costs of the shipped scenes with meshes, for the warning's message
/// (`meshes.toml`: 64.3, its mirror quad's large box beside small meshes). For scale: a height
/// field of 977,874 triangles is at 134; 400,000 copies of one triangle alone at 9.2·10⁵, and
/// 1,000,000 copies beside meshes.toml's meshes (whose larger box lowers the ratio) at 2.5·10⁵
/// (5.8 s a frame at 128×72). The bound is `OVERLAP_SAH_COST`, as for spheres.
const SHIPPED_TRIANGLE_SAH: &str = "64";

/// The default `sort_waves`: off. Regrouping each tile's wave by direction octant (a stable
/// counting sort, pixel order kept within an octant) measured slower on million_spheres, 2 threads,
/// same run: frame 56.4 → 60.3 ms, bounce1 25.4 → 21.9 Mrays/s. Within one 16×16 tile the
/// reflections of neighbouring pixels are already coherent; sorting breaks up the pixel-order
/// neighbourhoods for little octant gain. With the sphere grid it did not pay either: dense
/// field 1M, 2 threads, four alternating rounds, frame medians 125.8/95.6/121.5/102.5 →
/// 122.4/118.3/105.0/105.7 ms, bounce 1 26.4–34.9 → 28.6–38.6 ms.
///
/// Nor would a better key (2026-12-23, a simulation, not built): with every reflection ray's
/// walk length logged (dense field 1M, one frame: 3.67 cells per bounce-1 ray, 4.68 deeper,
/// geometrically distributed, one ray in five longer than 5 cells), each wave re-ordered and
/// cut into packets of 8 as the renderer cuts it, the packet steps summed (the step count of a
/// packet is its longest lane's): octant 0.962 of the steps as traced (bounce 1) and 0.982
/// (deeper); the direction's y 0.892 / 0.953; the origin's height 0.915 / 0.948; both (y
/// quantized to quarters, then height) 0.853 / 0.898; and sorted by the true walk lengths, which
/// no key knows beforehand, 0.543 / 0.489. The best correlation of a ray's walk length with any
/// of these terms was −0.49 (direction y). A counting sort of a tile's ~126 bounce-1 rays (ten
/// words each) costs about what 15% of its ~134 packet steps do, and it breaks up the pixel
/// order's neighbourhoods as the octant sort did.
///
/// Then built, with a better key, and still not kept (2026-12-24, AMD EPYC). The key: the cells
/// a ray crosses before it leaves the grid, `t_out · Σ |d_k| / cell_k` with `t_out` the far
/// side of the grid's box (a reciprocal estimate: the key need not be exact), in 16 classes
/// `⌊log₂ (1 + n)²⌋`. Simulated first on logged walk lengths (one frame, 1 thread), the packet
/// steps as traced → sorted: dense field 1M bounce 1 1.066 → 0.880 per ray, bounce 2 1.244 →
/// 1.094; the 100k field 0.991 → 0.862, 1.167 → 1.001; million_spheres 0.432 → 0.377;
/// sphere_cube's bounce 2 0.655 → 0.531; its shadow rays (sorted with `tmax` as the far end)
/// 0.288 → 0.232 on the dense field 1M. Built, the renderer's own counts agreed (dense field 1M
/// bounce 1 1.07 → 0.88 cells per ray, bounce 2 1.24 → 1.09), the images unchanged (each
/// ray's result does not depend on its packet's other lanes). Timed in in-process pairs of 21
/// (2 threads, the sort switched per frame, medians of the ratios, sorted / as queued), frame /
/// bounce 1 / bounces 2–5 on the dense field 1M: the queue permuted in place (ten words a ray
/// moved) 1.039 / 1.054 / 1.122, the permutation alone with its result thrown away 1.081 /
/// 1.209 / 1.180 (so the move cost more than the steps saved); the entries' order sorted
/// instead and each packet loaded from it (ten gathers a packet) 1.003 / 0.968 / 1.057; that
/// within windows of 128 entries, which keeps the band queues' deeper rays near their
/// neighbours, 0.992 / 0.980 / 1.039 and again 1.014 / 1.040 / 1.098, 64: 1.014; bounce 1
/// only, 1.010 / 1.014 / 1.012 (the deeper waves then slower unsorted: shading in the sorted
/// order fills their queues, and the shadow queue, out of pixel order). Windows of 128 on the
/// 100k field 1.030 (bounce 1 1.115) and on million_spheres 1.058 (1.241). A packet whose lanes
/// come from across the wave loses what neighbouring pixels share (records in cache, the
/// prefetches' lines), and that costs as much as the idle lanes it saves.
pub const SORT_WAVES: bool = false;

/// The default `single_ray_max_lanes`: 0, packets are always traced as packets.
///
/// Measured on million_spheres, 1280×720, 2 threads, same run (`wavetrace bench
/// --single-ray-max-lanes N`): frame 56.4 ms with 0; 58.0 ms with 2 (bounce3 8.4 → 7.5 Mrays/s,
/// shadow 35.5 → 25.1 Mrays/s); 60.3 ms with 3. A packet's walk of a sparse wave visits about as
/// many nodes as one ray's (2.65 per lane against 17.7 per ray when full, ~21 per packet
/// either way), and an 8-wide box test costs about what a scalar one does, so splitting the
/// packet only multiplies the walks. Embree's switch pays off with wider nodes, not here.
///
/// With wider nodes (the 8-wide `bvh::wide` walk, one ray against 8 child boxes and 8 spheres
/// per leaf test) it still does not pay on this machine. dense_field 1M, 1280×720, 2 threads,
/// CPU time per frame, three alternating rounds (the machine was heavily shared, so wall times
/// were 2–5× the quiet ones): 0 → 400, 464, 384 ms (median 400); 4 → 402, 494, 428 ms (428); 8
/// → 540, 532, 460 ms (532). Instruction counts (callgrind, dense_field_100k at 320×180, 1
/// thread, render part): 0 → 159.5 M, 1 → 156.0 M, 2 → 152.5 M, 4 → 149.8 M, 8 → 162.6 M. So a
/// sparse packet's lanes walked one by one execute up to 6% fewer instructions but take more
/// time: each lane fetches the nodes the packet fetched once (a wide node is 4 cache lines), and
/// the 1M-sphere tree (11 MB binary + 11 MB wide) does not fit the caches.
pub const SINGLE_RAY_MAX_LANES: u32 = 0;

/// Whether `Accel::new` builds a sphere grid where `GridRule` accepts the scene.
pub const USE_GRID: bool = true;

/// The box of every sphere, in the scene's current order.
pub fn sphere_bounds(scene: &Scene) -> Vec<Aabb> {
    use rayon::prelude::*;
    let s = &scene.spheres;
    (0..s.len())
        .into_par_iter()
        .map(|i| Aabb::of_sphere(s.center(i), s.r[i]))
        .collect()
}

/// Triangle boxes are widened by this many ε of the triangle's largest coordinate magnitude. The
/// slab test rounds its distances, so a box that exactly touches a vertex or an axis-aligned face
/// (a box of zero thickness) can be missed by a ray the watertight triangle test would hit; the
/// pad keeps the BVH from reopening the leaks that test closes (Ize, "Robust BVH Ray Traversal",
/// JCGT 2013, widens the distances instead). Measured: with no pad, 11 of 7354 axis-aligned rays
/// at the vertices of an untransformed icosphere fell through the BVH
/// (tests/integration/mesh.rs `axis_aligned_rays_at_vertices_*`); 4 ε leaves none.
pub const TRIANGLE_BOX_PAD_ULPS: f32 = 4.0;

/// The (padded) box of every triangle, in the scene's current face order.
pub fn triangle_bounds(scene: &Scene) -> Vec<Aabb> {
    let t = &scene.triangles;
    (0..t.len())
        .map(|i| {
            let mut b = Aabb::EMPTY;
            for p in t.corners(i) {
                b.grow_point(p);
            }
            let pad = TRIANGLE_BOX_PAD_ULPS
                * f32::EPSILON
                * crate::geometry::offset::triangle_scale::<f32>(t, i);
            for k in 0..3 {
                b.min[k] -= pad;
                b.max[k] += pad;
            }
            b
        })
        .collect()
}

/// The any-hit leaf loop shared by every 8-wide occlusion query: tests primitives `range` with
/// `test(i, packet)` against the lanes in `open` only, and stops as soon as every open lane is
/// blocked. Returns the lanes blocked.
#[inline]
fn any_hit8(
    p: &RayPacket8,
    open: Mask8,
    range: std::ops::Range<usize>,
    mut test: impl FnMut(usize, &RayPacket8) -> Mask8,
) -> Mask8 {
    let q = RayPacket8 { active: open, ..*p };
    let mut blocked = simd::mask_none();
    for i in range {
        blocked = simd::or(blocked, test(i, &q));
        if simd::none(simd::and_not(open, blocked)) {
            break;
        }
    }
    blocked
}

impl Accel {
    /// Builds the sphere BVH (unless `search` is brute force) and reorders the spheres to match.
    pub fn new(mut scene: Scene, search: SphereSearch, params: BuildParams) -> Accel {
        let start = Instant::now();
        let sphere_bvh = match search {
            SphereSearch::Bvh | SphereSearch::BvhOnly if !scene.spheres.is_empty() => {
                let s = &scene.spheres;
                let (bvh, permuted) = bvh::build::build_with(
                    s.len(),
                    |i| Aabb::of_sphere(s.center(i), s.r[i]),
                    params,
                    |order| s.permuted(order),
                );
                scene.spheres = permuted;
                Some(bvh)
            }
            _ => None,
        };
        let triangle_bvh = match search {
            SphereSearch::Bvh | SphereSearch::BvhOnly if !scene.triangles.is_empty() => {
                let bounds = triangle_bounds(&scene);
                let (bvh, order) = bvh::build(&bounds, params);
                scene.triangles.permute(&order);
                Some(bvh)
            }
            _ => None,
        };
        let kernels = scene.settings.kernels();
        let build_time = start.elapsed();
        let start = Instant::now();
        let (sphere_grid, grid_declined) = match (&sphere_bvh, search) {
            (Some(_), SphereSearch::Bvh) if USE_GRID => {
                match SphereGrid::build(&scene.spheres, &GridRule::default()) {
                    Ok(grid) => (Some(grid), None),
                    Err(why) => (None, Some(why)),
                }
            }
            (Some(_), SphereSearch::BvhOnly) => (None, Some("--no-grid".into())),
            _ => (None, None),
        };
        let grid_build_time = start.elapsed();
        Accel {
            scene,
            sphere_bvh,
            sphere_wide: None,
            sphere_grid,
            grid_declined,
            triangle_bvh,
            kernels,
            build_time,
            grid_build_time,
            single_ray_max_lanes: SINGLE_RAY_MAX_LANES,
            sort_waves: SORT_WAVES,
        }
    }

    /// Collapses the sphere BVH into `sphere_wide` (once); its time is added to `build_time`.
    pub fn build_wide(&mut self) {
        if self.sphere_wide.is_none() {
            let start = Instant::now();
            self.sphere_wide = self.sphere_bvh.as_ref().map(WideBvh::collapse);
            self.build_time += start.elapsed();
        }
    }

    /// Bytes of the scene plus its acceleration structure.
    pub fn bytes(&self) -> usize {
        self.scene.bytes()
            + self.sphere_bvh.as_ref().map_or(0, Bvh::bytes)
            + self.sphere_wide.as_ref().map_or(0, WideBvh::bytes)
            + self.sphere_grid.as_ref().map_or(0, SphereGrid::bytes)
            + self.triangle_bvh.as_ref().map_or(0, Bvh::bytes)
    }

    /// Warnings when a BVH cannot separate its primitives: its SAH cost (box and primitive
    /// tests per ray that enters the root, `Bvh::sah_cost`) above `OVERLAP_SAH_COST`, for the
    /// spheres' BVH and for the triangles'. Then the primitives overlap heavily (coincident
    /// copies, a lattice of spheres whose spacing is far below its radius, which the grid
    /// declines too, or many triangles over one place), and every ray into their box makes
    /// about that many tests: a frame can take minutes where the count suggests milliseconds.
    pub fn overlap_warnings(&self, params: BuildParams) -> Vec<String> {
        let sphere = self.sphere_bvh.as_ref().map(|b| b.sah_cost(params));
        let triangle = self.triangle_bvh.as_ref().map(|b| b.sah_cost(params));
        let mut warnings = Vec::new();
        if let Some(cost) = sphere.filter(|&c| c > OVERLAP_SAH_COST) {
            warnings.push(format!(
                "the sphere BVH's SAH cost is {cost:.3e} (box and sphere tests per ray that \
                 enters the spheres' box; the shipped scenes are at 1 to 463): the spheres \
                 overlap heavily (copies of one sphere, or a spacing far below the radius), so \
                 every ray into them makes about that many tests and frames will be slow"
            ));
        }
        if let Some(cost) = triangle.filter(|&c| c > OVERLAP_SAH_COST) {
            warnings.push(format!(
                "the triangle BVH's SAH cost is {cost:.3e} (box and triangle tests per ray that \
                 enters the triangles' box; the shipped meshes are at {SHIPPED_TRIANGLE_SAH}): \
                 the triangles overlap heavily (copies of one mesh, or many triangles over one \
                 place), so every ray into them makes about that many tests and frames will be \
                 slow"
            ));
        }
        warnings
    }

    /// The closest hit of `ray` in `(0, ray.tmax)`.
    #[inline]
    pub fn closest1<R: Real>(&self, ray: &Ray1<R>, stats: &mut QueryStats) -> Hit1<R> {
        let mut hit = Hit1::miss(ray.tmax);
        let spheres = &self.scene.spheres;
        let formula = self.kernels.sphere_formula;
        let pre = SphereRay1::new(ray.dir);
        match &self.sphere_bvh {
            Some(bvh) => bvh.closest1(
                ray.origin,
                ray.dir,
                &mut hit,
                &mut stats.closest,
                |first, count, hit| {
                    for i in first..first + count {
                        sphere::intersect1_pre(ray, &pre, spheres, i, formula, hit);
                    }
                },
            ),
            None => {
                for i in 0..spheres.len() {
                    sphere::intersect1_pre(ray, &pre, spheres, i, formula, &mut hit);
                }
            }
        }
        self.closest1_others(ray, stats, &mut hit);
        hit
    }

    /// The triangle and plane part of `closest1`, after the spheres: shared with `closest1_wide`
    /// so that both test the kinds in the same order.
    #[inline]
    fn closest1_others<R: Real>(&self, ray: &Ray1<R>, stats: &mut QueryStats, hit: &mut Hit1<R>) {
        let tris = &self.scene.triangles;
        if !tris.is_empty() {
            let pre = TriRay1::new(ray.dir);
            let mut tests = 0u64;
            match &self.triangle_bvh {
                Some(bvh) => bvh.closest1(
                    ray.origin,
                    ray.dir,
                    hit,
                    &mut stats.closest,
                    |first, count, hit| {
                        tests += count as u64;
                        for i in first..first + count {
                            triangle::intersect1(ray, &pre, tris, i, hit);
                        }
                    },
                ),
                None => {
                    tests += tris.len() as u64;
                    for i in 0..tris.len() {
                        triangle::intersect1(ray, &pre, tris, i, hit);
                    }
                }
            }
            stats.triangle_tests += tests;
        }
        let planes = &self.scene.planes;
        stats.plane_tests += planes.len() as u64;
        for i in 0..planes.len() {
            plane::intersect1(ray, planes, i, hit);
        }
    }

    /// One ray splatted for the wide walk: its 1 × 8-sphere terms and its slab terms. The
    /// single-ray walk is exact like the scalar reference; the box test only culls.
    #[inline]
    fn wide_ray(&self, ray: &Ray1<f32>) -> (SphereRay1x8, SlabRay8) {
        let ray8 = SphereRay1x8::new(ray, &SphereRay1::new(ray.dir));
        let exact = crate::geometry::KernelConfig {
            approx_math: crate::scene::ApproxMath::Exact,
            ..self.kernels
        };
        let slab = SlabRay8::new(ray8.origin, ray8.dir, &exact);
        (ray8, slab)
    }

    /// `closest1::<f32>` with the spheres searched through the wide BVH (one ray against 8
    /// child boxes, 8 spheres per leaf test). The same hit bit for bit: the same kernels lane by
    /// lane, and the tie rule of `Hit1::closer` makes the visiting order irrelevant.
    #[inline]
    pub fn closest1_wide(&self, ray: &Ray1<f32>, stats: &mut QueryStats) -> Hit1<f32> {
        let Some(wide) = &self.sphere_wide else {
            return self.closest1(ray, stats);
        };
        let mut hit = Hit1::miss(ray.tmax);
        let spheres = &self.scene.spheres;
        let formula = self.kernels.sphere_formula;
        let (ray8, slab) = self.wide_ray(ray);
        wide.closest1(&slab, &mut hit, &mut stats.closest, |first, count, hit| {
            sphere::intersect1x8(&ray8, spheres, first, count, formula, hit)
        });
        self.closest1_others(ray, stats, &mut hit);
        hit
    }

    /// `occluded1::<f32>` with the spheres searched through the wide BVH.
    #[inline]
    pub fn occluded1_wide(&self, ray: &Ray1<f32>, stats: &mut QueryStats) -> bool {
        let Some(wide) = &self.sphere_wide else {
            return self.occluded1(ray, stats);
        };
        let planes = &self.scene.planes;
        stats.plane_tests += planes.len() as u64;
        if (0..planes.len()).any(|i| plane::occluded1(ray, planes, i)) {
            return true;
        }
        let spheres = &self.scene.spheres;
        let formula = self.kernels.sphere_formula;
        let (ray8, slab) = self.wide_ray(ray);
        let tmax = ray.tmax;
        wide.occluded1(&slab, tmax, &mut stats.occluded, |first, count| {
            sphere::occluded1x8(&ray8, spheres, first, count, tmax, formula)
        }) || self.triangles_occluded1(ray, stats)
    }

    /// Whether a triangle blocks `ray` in `(0, ray.tmax)`.
    #[inline]
    fn triangles_occluded1<R: Real>(&self, ray: &Ray1<R>, stats: &mut QueryStats) -> bool {
        let tris = &self.scene.triangles;
        if tris.is_empty() {
            return false;
        }
        let pre = TriRay1::new(ray.dir);
        let mut tests = 0u64;
        let blocked = match &self.triangle_bvh {
            Some(bvh) => bvh.occluded1(
                ray.origin,
                ray.dir,
                ray.tmax,
                &mut stats.occluded,
                |first, count| {
                    tests += count as u64;
                    (first..first + count).any(|i| triangle::occluded1(ray, &pre, tris, i))
                },
            ),
            None => {
                tests += tris.len() as u64;
                (0..tris.len()).any(|i| triangle::occluded1(ray, &pre, tris, i))
            }
        };
        stats.triangle_tests += tests;
        blocked
    }

    /// The active lanes that a plane blocks.
    #[inline]
    fn planes_occluded8(&self, p: &RayPacket8, stats: &mut QueryStats) -> Mask8 {
        let mut blocked = simd::mask_none();
        let planes = &self.scene.planes;
        stats.plane_tests += planes.len() as u64;
        for i in 0..planes.len() {
            blocked = simd::or(blocked, plane::occluded8(p, planes, i));
        }
        blocked
    }

    /// The active lanes of `p` among `open` that a triangle blocks.
    #[inline]
    fn triangles_occluded8(&self, p: &RayPacket8, open: Mask8, stats: &mut QueryStats) -> Mask8 {
        let tris = &self.scene.triangles;
        if tris.is_empty() || simd::none(open) {
            return simd::mask_none();
        }
        let pre = TriRay8::new(p.origin, p.dir);
        let mut tests = 0u64;
        let mut leaf = |first: usize, count: usize, open: Mask8| {
            any_hit8(p, open, first..first + count, |i, q| {
                tests += 1;
                triangle::occluded8(q, &pre, tris, i)
            })
        };
        let blocked = match &self.triangle_bvh {
            Some(bvh) => {
                let slab = SlabRay8::new(p.origin, p.dir, &self.kernels);
                bvh.occluded8(&slab, open, p.tmax, &mut stats.occluded, leaf)
            }
            None => leaf(0, tris.len(), open),
        };
        stats.triangle_tests += tests;
        blocked
    }

    /// Whether anything blocks `ray` in `(0, ray.tmax)`.
    #[inline]
    pub fn occluded1<R: Real>(&self, ray: &Ray1<R>, stats: &mut QueryStats) -> bool {
        let planes = &self.scene.planes;
        stats.plane_tests += planes.len() as u64;
        if (0..planes.len()).any(|i| plane::occluded1(ray, planes, i)) {
            return true;
        }
        let spheres = &self.scene.spheres;
        let formula = self.kernels.sphere_formula;
        let pre = SphereRay1::new(ray.dir);
        let by_spheres = match &self.sphere_bvh {
            Some(bvh) => bvh.occluded1(
                ray.origin,
                ray.dir,
                ray.tmax,
                &mut stats.occluded,
                |first, count| {
                    (first..first + count)
                        .any(|i| sphere::occluded1_pre(ray, &pre, spheres, i, formula))
                },
            ),
            None => {
                (0..spheres.len()).any(|i| sphere::occluded1_pre(ray, &pre, spheres, i, formula))
            }
        };
        by_spheres || self.triangles_occluded1(ray, stats)
    }

    /// The closest hits of the packet's active lanes; inactive lanes keep `tmax` and `MISS`.
    #[inline]
    pub fn closest8(&self, p: &RayPacket8, stats: &mut QueryStats) -> Hit8 {
        self.closest8_with_record(p, false, stats).0
    }

    /// `closest8`, and the hit spheres' records where the sphere grid answered (see
    /// `SphereRecord8`; measured in `render::packet::Ctx::surface`). `from_surfaces`: the rays
    /// start on surfaces, as reflection rays do (a hint for the grid walk's first step, see
    /// `grid::SphereGrid::closest8`; the hits are the same either way).
    ///
    /// Forced inline, with `closest8_adaptive_with_record` and the shading (`render::packet::
    /// Ctx::shade8`), so that the render loops hold the hits and records in registers between
    /// the query and the shading instead of passing them through memory (each caller gets its
    /// own copy of the walk). Measured 2026-12-24 (AMD EPYC, 2 threads, in-process pairs of 21,
    /// the loops as separate copies, medians of the pair ratios, inlined / out of line), frame
    /// and bounce 1: dense field 1M 0.986 / 0.969 and again 0.987 / 0.971, million_spheres
    /// 0.986 / 0.971. The query inlined alone: dense field 1M 0.991 / 1.009; the shading alone:
    /// 1.006 / 1.011. Not kept: the grid's walk (`SphereGrid::closest8`, which LLVM then keeps
    /// out of line) and `Ctx::surface` forced inline too, frame / primary / bounce 1: dense
    /// field 1M 0.999 / 0.972 / 1.017, million_spheres 0.973 / 0.956 / 1.008 (LLVM then
    /// outlined other parts of the walk); in the primary loop only, 1.001 / 0.989 / 1.014 and
    /// 0.978 / 0.960 / 1.010: faster primary packets on million_spheres, no gain on the dense
    /// field.
    #[inline(always)]
    pub fn closest8_with_record(
        &self,
        p: &RayPacket8,
        from_surfaces: bool,
        stats: &mut QueryStats,
    ) -> (Hit8, SphereRecord8) {
        let mut hit = Hit8::miss(p.tmax);
        let mut rec = SphereRecord8::none();
        let spheres = &self.scene.spheres;
        let formula = self.kernels.sphere_formula;
        let pre = SphereRay8::new(p.dir);
        let grid = self.sphere_grid.as_ref().filter(|g| g.accepts(p));
        match (&self.sphere_bvh, grid) {
            (_, Some(grid)) => {
                stats.closest.cells +=
                    grid.closest8(p, &pre, spheres, formula, from_surfaces, &mut hit, &mut rec);
            }
            (Some(bvh), None) => {
                let slab = SlabRay8::new(p.origin, p.dir, &self.kernels);
                bvh.closest8(
                    &slab,
                    p.active,
                    &mut hit,
                    &mut stats.closest,
                    |first, count, hit| {
                        for i in first..first + count {
                            sphere::intersect8_pre(p, &pre, spheres, i, formula, hit);
                        }
                    },
                )
            }
            (None, None) => {
                for i in 0..spheres.len() {
                    sphere::intersect8_pre(p, &pre, spheres, i, formula, &mut hit);
                }
            }
        }
        let gridded = grid.is_some();
        self.closest8_beside_spheres(p, &mut hit, stats);
        if gridded {
            // Every sphere hit of the grid walk came with its record; a triangle or a plane that
            // won after it left a non-sphere id, which this excludes.
            let sphere = simd::u_lt(
                hit.prim,
                simd::u_splat(1 << crate::scene::prim_id::KIND_SHIFT),
            );
            rec.lanes = simd::and(p.active, sphere);
        }
        (hit, rec)
    }

    /// The triangles' and planes' part of `closest8` (updates `hit`).
    #[inline]
    fn closest8_beside_spheres(&self, p: &RayPacket8, hit: &mut Hit8, stats: &mut QueryStats) {
        let tris = &self.scene.triangles;
        if !tris.is_empty() {
            let pre = TriRay8::new(p.origin, p.dir);
            let mut tests = 0u64;
            let mut leaf = |first: usize, count: usize, hit: &mut Hit8| {
                tests += count as u64;
                for i in first..first + count {
                    triangle::intersect8(p, &pre, tris, i, hit);
                }
            };
            match &self.triangle_bvh {
                Some(bvh) => {
                    let slab = SlabRay8::new(p.origin, p.dir, &self.kernels);
                    bvh.closest8(&slab, p.active, hit, &mut stats.closest, leaf)
                }
                None => leaf(0, tris.len(), hit),
            }
            stats.triangle_tests += tests;
        }
        let planes = &self.scene.planes;
        stats.plane_tests += planes.len() as u64;
        for i in 0..planes.len() {
            plane::intersect8(p, planes, i, hit);
        }
    }

    /// The active lanes of the packet that something blocks in `(0, tmax)`.
    ///
    /// Measured and not kept: any-hit queries that test the last occluder first (the sphere
    /// that blocked a lane of the previous shadow packet, tested against the whole packet
    /// before the walk; the same kernel, so the same answer, checked lane mask for lane mask
    /// against this function on dense_field_100k, whitted and hundred_spheres). On the dense
    /// field the next packet's occluder is rarely the same sphere (dense_field_100k at 128×72:
    /// 3 of 448 shadow packets partly settled by the hint, none wholly), and the extra test cost
    /// more than it saved: dense field 1M, 2 threads, four alternating rounds, shadow class
    /// 12.0/12.4/13.0/14.7 → 12.9/13.6/16.5/15.9 ms; seven rounds (each the fastest of 3
    /// frames), frame median 104.0 → 114.8 ms.
    #[inline]
    pub fn occluded8(&self, p: &RayPacket8, stats: &mut QueryStats) -> Mask8 {
        let blocked = self.planes_occluded8(p, stats);
        let open = simd::and_not(p.active, blocked);
        if simd::none(open) {
            return blocked;
        }
        let spheres = &self.scene.spheres;
        let formula = self.kernels.sphere_formula;
        let pre = SphereRay8::new(p.dir);
        let test = |i: usize, q: &RayPacket8| sphere::occluded8_pre(q, &pre, spheres, i, formula);
        let q = RayPacket8 { active: open, ..*p };
        let grid = self.sphere_grid.as_ref().filter(|g| g.accepts(&q));
        let by_spheres = match (&self.sphere_bvh, grid) {
            (_, Some(grid)) => {
                let (blocked, cells) = grid.occluded8(&q, &pre, spheres, formula);
                stats.occluded.cells += cells;
                blocked
            }
            (Some(bvh), None) => {
                let slab = SlabRay8::new(p.origin, p.dir, &self.kernels);
                bvh.occluded8(
                    &slab,
                    open,
                    p.tmax,
                    &mut stats.occluded,
                    |first, count, open| any_hit8(p, open, first..first + count, test),
                )
            }
            (None, None) => any_hit8(p, open, 0..spheres.len(), test),
        };
        let blocked = simd::or(blocked, by_spheres);
        let open = simd::and_not(p.active, blocked);
        simd::or(blocked, self.triangles_occluded8(p, open, stats))
    }

    /// `closest8`, except that a sparse packet (at most `single_ray_max_lanes` active lanes) is
    /// traced lane by lane with the single-ray walk, as Embree does when most lanes are idle.
    /// Results are identical either way (same kernels, same closest hit).
    #[inline]
    pub fn closest8_adaptive(&self, p: &RayPacket8, stats: &mut QueryStats) -> Hit8 {
        self.closest8_adaptive_with_record(p, false, stats).0
    }

    /// `closest8_adaptive` with the records of `closest8_with_record` (none for a packet traced
    /// lane by lane). Forced inline: see `closest8_with_record`.
    #[inline(always)]
    pub fn closest8_adaptive_with_record(
        &self,
        p: &RayPacket8,
        from_surfaces: bool,
        stats: &mut QueryStats,
    ) -> (Hit8, SphereRecord8) {
        let bits = simd::mask_bits(p.active);
        if bits.count_ones() > self.single_ray_max_lanes {
            return self.closest8_with_record(p, from_surfaces, stats);
        }
        let mut t = simd::to_array(p.tmax);
        let mut prim = simd::u_to_array(simd::u_splat(crate::scene::prim_id::MISS));
        simd::for_each_lane(bits, |lane| {
            let h = self.closest1_wide(&p.lane(lane), stats);
            t[lane] = h.t;
            prim[lane] = h.prim;
        });
        let hit = Hit8 {
            t: simd::from_array(t),
            prim: simd::u_from_array(prim),
        };
        (hit, SphereRecord8::none())
    }

    /// `occluded8`, tracing a sparse packet lane by lane (see `closest8_adaptive`).
    #[inline]
    pub fn occluded8_adaptive(&self, p: &RayPacket8, stats: &mut QueryStats) -> Mask8 {
        let bits = simd::mask_bits(p.active);
        if bits.count_ones() > self.single_ray_max_lanes {
            return self.occluded8(p, stats);
        }
        let mut blocked = 0u32;
        simd::for_each_lane(bits, |lane| {
            if self.occluded1_wide(&p.lane(lane), stats) {
                blocked |= 1 << lane;
            }
        });
        simd::mask_from_bits(blocked)
    }
}
