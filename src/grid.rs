//! A uniform grid over a field of similar-sized spheres, walked by 8-wide packets in lockstep: a
//! 3D-DDA per lane (Amanatides & Woo 1987), each lane in its own cell, the cell's record loaded
//! per lane (one 32-byte row each, or its first half where that is all a step needs,
//! transposed: `simd::load_rows8`, `simd::load_half_rows8`) and its spheres tested by the same
//! 8-wide kernel as the BVH leaves (`sphere::sphere_t8`).
//!
//! Why: on SCENE.md's dense field a BVH packet walk costs ~22 node visits (two box tests each)
//! and ~19 sphere tests per primary packet, and reflection rays that start deep inside the field
//! pay the descent from the root. Its spheres sit one per cell of a regular lattice, so a grid
//! cell holds about one sphere and a ray starts in its own cell.
//!
//! The grid is only an index over the spheres the `Accel` already holds (in BVH leaf order); the
//! spheres it does not suit (`rest`: a huge ground sphere, say) are tested by brute force beside
//! it (before the closest-hit walk, or a ground after it: `closest8`), and `SphereGrid::build`
//! declines scenes it does not suit at all (see `GridRule`). The BVH stays: the scalar
//! reference and the single-ray queries walk it.
//!
//! **Exactness.** The packet path must return the reference's closest hit bit for bit. Both test
//! spheres with lane-for-lane identical kernels and break ties at equal `t` by the lower id, so
//! they agree as long as the grid walk tests every sphere that can beat its current hit. Spheres
//! are registered in every cell their box *widened by a margin `m`* overlaps, and a lane stops
//! only when its hit lies before `(1 − 2⁻¹⁶)` times the exit distance of its current cell. A
//! sphere not yet tested then has its box at least `m` (in space) beyond the cells walked. A
//! hit counts only if the ray enters its sphere's box by `(1 + 2⁻¹⁶)·t` (`sphere::admits1`, in
//! every walk), so a counted hit on that sphere has `t ≥ t_box / (1 + 2⁻¹⁶)`, and `t_box`
//! exceeds the cell's exit distance once `m` exceeds the error of the DDA's boundary distances
//! and of the box's entry distance; then `t > (1 − 2⁻¹⁶)·t_exit ≥` the lane's hit, which it
//! cannot beat. The kernel's own error in `t` does not enter (it grows without bound as a ray
//! grazes: the box check is there for it), but the two slacks must be the same
//! (`STOP_SLACK = aabb::CULL_SLACK`), and the lane's clip to the grid's bounds (`dda_start`,
//! through `slab8`) reaches as far as the check does. (`closest8` makes the check once, on
//! each lane's final hit; see there.) `m` is 1/1024
//! of the smallest cell side and at least `MARGIN_OF_REACH` (64) ε of the grid's largest
//! coordinate magnitude `R`; the walk is only used for rays whose origin lies within
//! `safe_radius = m / (SAFE_RADIUS_EPS · ε)` = `m / 16ε` (at least 4 R), and only for grids
//! whose bounds do too; other packets take the BVH.
//!
//! The DDA's error, bounded (`R` the grid's reach, `|o|` the largest coordinate of the origin,
//! at most `safe_radius`): a boundary distance is `((i + a)·cell + min − o) · (1/d)`, five
//! roundings of at most ε/2 each (the reciprocal among them), of terms no larger than `2R`,
//! `R`, `R + |o|` and the product, so the crossing point it places is off across that face by
//! at most `ε · (3R + 1.5|o|)`; the entry point `o + d·t0` and its cell index add about
//! `2ε|o| + 5.5εR`, and the binning's own formula `3.5εR`. At the safe radius (`|o| = m/16ε`,
//! `R ≤ m/64ε`) these are about 0.14 m, 0.21 m and 0.055 m, and the box's entry distance is
//! good to 3 ε of `t`, which places the entry within 3 ε of `|o| + R` (≤ 0.23 m per coordinate,
//! 0.41 m taken Euclidean): in the worst case about 0.6–0.8 m in all, under `m` but by less
//! than 2×. A
//! review that attacked these constants (spheres moved to within a float step of their cell's
//! faces, 80,000 rays from the safe cube's faces and corners: grazing, face-crossing,
//! near-parallel, `tmax` one step past the hit) found no miss down to a margin 16× smaller
//! than this one; its first misses came from the lane drop at `t_exit ≥ tmax`, which therefore
//! takes the same relative slack as the stop rule (made by `walk`'s visitors).
//!
//! (These were 256 ε and `m / 64ε` until 2026-12-17. At 256 ε of the reach the margin, 0.003 on
//! the dense field, was 4.4× its 1/1024 of a cell, and the spheres within it of a cell face,
//! one in eleven, were entered in two cells or more: 1.09 entries per sphere, so that half of
//! the 8-lane steps had some lane with a second sphere to test. At 64 ε: 1.02 entries per
//! sphere, and dense field 1M, 2 threads, six alternating rounds, frame medians of five:
//! 90.0/88.5/95.3/93.7/75.5/86.5 → 82.8/84.4/86.6/84.4/80.5/79.1 ms, shadow class
//! 13.5/11.7/12.4/11.1/10.2/11.1 → 9.4/12.8/11.0/9.2/9.6/10.9 ms; measured with 32 ε and
//! `m / 8ε`, which gives the dense field the same margin within 12%.)

use crate::geometry::aabb::Aabb;
use crate::geometry::sphere::{self, SphereRay8};
use crate::geometry::{Hit8, RayPacket8, SphereRecord8};
use crate::scene::{SphereFormula, Spheres, prim_id};
use crate::simd::{self, F8, Mask8, Vec3x8};
use rayon::prelude::*;

/// When a grid is built instead of relying on the BVH alone: each bound's measurements are at its
/// field (and in the README, "The rule").
#[derive(Clone, Copy, Debug)]
pub struct GridRule {
    /// Fewer spheres than this: the BVH alone.
    ///
    /// 4096 until 2026-12-23, on the guess that a small scene's BVH is cheap to walk. Measured
    /// then (AMD EPYC, 2 threads, frame medians of 7, alternating rounds, BVH → grid): SCENE.md's
    /// field at small N, where the ground sphere's huge box overlaps every node of the BVH but
    /// sits in the grid's `rest`: 64 spheres 46.9/31.4/31.8 → 24.3/24.9/24.7 ms, 100
    /// 32.9/31.3/31.4 → 28.5/24.4/29.3, 250 47.0/38.7/36.7 → 33.2/26.5/26.8, 1000 53.2/59.7 →
    /// 37.2/37.5, 4000 70.9/71.1 → 39.1/38.7; `hundred_spheres` 6.01/5.86/6.01 → 5.58/5.64/5.64;
    /// million_spheres' field (on a plane) with only its count changed, so that the smaller
    /// field sits far from the camera, at 64 to 4000 spheres within ±5% either way (13.7–15.6
    /// ms); resized as `bench --scaling` resizes it (its near edge kept before the camera), at
    /// 1000 spheres, three pairs: 52.2/44.9/38.1 → 38.6/30.9/26.3 ms. Below 64 the two scenes
    /// measured split: `whitted` (7 spheres) 7.9–8.0 → 7.3–7.6 ms, `examples/particles` (10
    /// spheres, 3.6 cell entries each) 5.2–5.3 → 5.5–5.7 ms; so the BVH keeps them.
    pub min_spheres: usize,
    /// A sphere with a radius above this multiple of the median radius goes to `rest`.
    pub large_radius: f32,
    /// More `rest` spheres than this: no grid (they would be tested by every packet).
    ///
    /// 8 until 2026-12-23. Measured then (AMD EPYC, 2 threads, frame medians of 5, two
    /// alternating rounds, grid with every large sphere in `rest` against `--no-grid`): 50,000
    /// spheres of r 0.1 in an 80 × 12 × 80 slab with 8 spheres of r 5 among them 197.2/207.8
    /// against 245.2/250.7 ms; with 20, 192.9/208.3 against 223.6/219.0; with 32, 210.3/208.7
    /// against 205.0/206.5; with 64, 249.2/231.6 against 182.3/178.2. So 24, below the tie.
    pub max_rest: usize,
    /// More cell entries per gridded sphere than this: no grid (the spheres span several cells:
    /// too clustered or too varied in size for a uniform grid).
    pub max_entries_per_sphere: f32,
    /// A grid's efficiency below this: no grid. The efficiency is the fraction of its cells
    /// that hold a sphere over the entries such a cell holds on average (`SphereGrid::
    /// efficiency`): 1 for one sphere in every cell (SCENE.md's field), low where a walk would
    /// step through empty cells (clusters, shells, lines of spheres in a large box) or test
    /// many spheres per cell (overlapping spheres, dense clumps).
    ///
    /// Measured 2026-12-23 (AMD EPYC, 2 threads, frame medians of 7, three alternating rounds,
    /// grid against `--no-grid`), on scenes written for the test by someone else than the
    /// rule's author: six Gaussian clumps of 20,000 spheres far apart, efficiency 0.0001 (1.1%
    /// of the cells occupied, 80 entries each): 22.7 against 6.1 ms; a helix of 50,000
    /// overlapping spheres, 0.004: 101.0 against 33.9 ms; a coil of 50,000 spheres that do not
    /// overlap, 0.11: 37.7 against 35.4 ms (36.9 against 25.6 over six rounds); a hollow
    /// shell of 300 spheres, 0.18: 33.5 against 26.1 ms; a random cloud of 200,000 overlapping
    /// spheres in a cube, 0.31: 39.2 against 39.3 ms; a camera inside a box of 250,000
    /// spheres, 0.34: 87.3 against 121.7 ms. SCENE.md's field is at 0.97–0.98 (1M, 100k, 1000
    /// spheres) and 0.53 at 64 spheres (where the grid measured 1.3× faster: its ground sphere
    /// is tested beside the grid), million_spheres 0.96, sphere_cube 1.00, hundred_spheres
    /// 0.79. So the bound lies between the slowest grid (0.18) and the tie (0.31).
    pub min_efficiency: f32,
    /// Grid cells per gridded sphere: the starting point of `axis_dims`' search, which finds the
    /// dense field's lattice (one sphere per cell) from 0.5.
    ///
    /// Coarser grids (fewer steps, more spheres per step) measured slower: dense field 1M, 2
    /// threads, one run, 3 frames each: 0.5 → 289×12×289 cells, 1.09 entries per sphere, 0.85
    /// cells per closest-hit ray, frame median 93.9 ms; 0.25 → 258×12×256, 2.54, 0.76, 143.9
    /// ms; 0.125 → 201×6×205, 2.13, 0.56, 164.5 ms; 0.0625 → 164×6×161, 1.87, 0.48, 189.9 ms.
    /// Off the lattice a sphere straddles cells and is tested from each, and a step's extra
    /// sphere tests (`more_spheres`) cost more than the steps saved.
    pub cells_per_sphere: f32,
    /// Cell records of at least this many bytes: the reflection and shadow walks prefetch
    /// (`SphereGrid::prefetch`).
    ///
    /// Measured 2026-12-24 (AMD EPYC, 32 MB L3; 2 threads, in-process pairs of 21, the two
    /// forms as separate copies of the queries, medians of the pair ratios, with / without;
    /// frame, bounce 1, bounces 2–5): SCENE.md's field of 1M spheres (32.6 MB of records)
    /// 0.964/0.923/0.922 and again 0.954/0.928/0.905; of 500,000 (16.3 MB) 0.984/0.961/0.955;
    /// of 300,000 (9.8 MB) 1.001/0.989/0.983; of 100,000 (3.5 MB) 1.013/1.028/1.020;
    /// sphere_cube (3.5 MB) 1.009/1.008/0.975; million_spheres (33 MB, one layer, whose
    /// reflections mostly leave it at once) 1.003/1.009/1.000; and a scene shaped unlike
    /// these, sphere_cube's lattice grown to 100 × 100 × 100 spheres (32 MB, no ground, seen
    /// from outside over its mirror floor), 0.974/0.956/0.957. So 12 MiB, between the tie and
    /// the first gain.
    pub prefetch_min_bytes: usize,
}

impl Default for GridRule {
    fn default() -> Self {
        GridRule {
            min_spheres: 64,
            large_radius: 8.0,
            max_rest: 24,
            max_entries_per_sphere: 8.0,
            min_efficiency: 0.25,
            cells_per_sphere: 0.5,
            prefetch_min_bytes: 12 << 20,
        }
    }
}

/// Most cells a grid may have: cell ids are formed exactly in f32 (< 2²⁴).
const MAX_CELLS: f64 = (1u32 << 23) as f64;

/// The margin by which sphere boxes are widened before they are binned, as a fraction of the
/// smallest cell side (see the module doc).
const MARGIN_OF_CELL: f32 = 1.0 / 1024.0;

/// The margin is at least this many ε of the grid's largest coordinate magnitude (see the
/// module doc).
const MARGIN_OF_REACH: f32 = 64.0;

/// `safe_radius = margin / (SAFE_RADIUS_EPS · ε)`: with `MARGIN_OF_REACH` = 64, at least 4× the
/// grid's largest coordinate magnitude (see the module doc).
const SAFE_RADIUS_EPS: f32 = 16.0;

/// The smallest cell side the grid accepts, relative to the largest coordinate magnitude of its
/// box.
const MIN_CELL_OF_REACH: f32 = 1.0 / 4096.0;

/// A lane stops when its hit `t ≤ (1 − STOP_SLACK) · t_exit` of its current cell. It must be
/// the box check's slack (`aabb::CULL_SLACK`): a smaller one would stop a lane before a sphere
/// whose hit the check counts (see the module doc).
const STOP_SLACK: f32 = crate::geometry::aabb::CULL_SLACK;

/// One grid cell: its first sphere inline, and where the rest of its spheres are.
///
/// Words 0–3 are the first sphere's centre and radius (`f32` bits; NaN for an empty cell, which
/// no ray meets; the radius's sign bit set, `RADIUS_MORE`, when the cell has further spheres, so
/// that `closest8`'s step needs only the first 16 bytes), word 4 its primitive id
/// (`prim_id::MISS` for an empty cell), words 5 and 6 the first index and the count of the
/// cell's further spheres in `SphereGrid::more_spheres`, word 7 its material (handed to shading
/// with the hit, see `SphereRecord8`).
/// Aligned to 32 bytes so that a record never straddles a cache line: one step of a lane is
/// then one cache line.
///
/// Why inline: with a start index per cell and the spheres in a second array, every step was
/// two dependent cache misses (the cell's start, then its sphere); the profile put 46% of the
/// grid walk's samples on those two gathers' stalls (dense field 1M, AMD EPYC, 2 threads).
/// Inline, 34% sit on the one record gather. Measured, dense field 1M, 2 threads, two runs of
/// three alternating rounds: frame medians 158.7/167.0/170.8 → 159.9/174.8/151.8 ms and
/// 133.7/155.1/126.6 → 131.1/136.5/127.1 ms, primary class 50.5–60.8 → 48.8–51.0 ms: faster
/// in the median, by less than the machine's noise. 32 bytes per cell instead of ~24 per sphere
/// (the dense field's grid: 27 → 35 MB).
///
/// Halving the hot part (16 bytes per cell: the sphere, its radius's sign bit flagging further
/// spheres; id, material and the overflow range in a second 16-byte array read only on a
/// candidate) measured no faster: dense field 1M, three alternating rounds, frame medians
/// 153.8/148.5/150.4 → 159.3/152.8/155.0 ms; million_spheres 87.3/91.5/78.8 →
/// 93.8/89.3/91.5 ms. Not kept.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(32))]
pub struct CellRecord([u32; 8]);

/// In `closest8`'s winner vector (one word per lane: the winning sphere's cell, or its overflow
/// slot): no sphere of the walk won the lane.
const WIN_NONE: u32 = u32::MAX;
/// In `closest8`'s winner vector: set on a winner from the overflow arrays, beside its slot (a
/// cell id is below 2²³, a slot below 2³¹: `SphereGrid::build` declines more).
const WIN_MORE: u32 = 1 << 31;

/// The sign bit of a cell record's radius word: set when the cell has further spheres. A grid
/// has no negative radius (`SphereGrid::build` declines one), and every reader of the word
/// clears the bit (`record_radius`).
const RADIUS_MORE: u32 = 1 << 31;

/// The radii of a record's word 3 (`RADIUS_MORE` cleared).
#[inline(always)]
fn record_radius(word: simd::U8) -> F8 {
    wide::bytemuck::cast::<simd::U8, F8>(word & simd::u_splat(!RADIUS_MORE))
}

/// Whether every busy lane starts outside the sphere `(c, r)` and moves away from it
/// (`sphere::moves_away8`): then no lane can hit it, and its test is skipped. It is asked of a
/// cell's inline sphere on a walk's first step, and for shadow rays of a ground
/// (`SphereGrid::ground_radius`, see `occluded8_rest`). The first step of a shadow or
/// reflection packet is the common case: each lane starts in the cell of its own sphere, 10⁻²
/// off its surface (on the dense field 1M, 42,391 of the 44,718 shadow walks that enter the
/// grid, and 59,555 closest-hit walks, about every reflection packet's; on million_spheres,
/// whose diffuse plane casts most shadow rays, 25,906 of 60,866). Only the first step asks (later a lane's cell holds a sphere ahead of it), and the closest-hit
/// walk only for rays that start on surfaces (`from_surfaces`): asked of primary packets too, it
/// cost their class 1–2% on the 100k field and million_spheres (pairs as below: 1.020, 1.011).
///
/// Measured (2026-12-23, AMD EPYC, 2 threads, in-process pairs, the skip on against off frame by
/// frame, medians of the pair ratios, 21 pairs; class times from instrumented frames): dense
/// field 1M frame 0.990 (shadow class 0.970, bounce 1 0.988, primary 1.004), dense_field_100k
/// 0.991 (shadow 0.979, bounce 1 0.970, deeper 0.973), million_spheres 0.985 (shadow 0.976,
/// bounce 1 0.954); 15 pairs: sphere_cube 0.989 (shadow 0.972), a camera inside a box of
/// 250,000 spheres 0.989, mirror_hall 1.008 and a coil of 50,000 spheres 1.006 (both within
/// their noise). The skipped test overlaps other work, so it saves less than its instructions.
/// Images byte-identical on the nine shipped scenes.
#[inline(always)]
fn leave_their_spheres(p: &RayPacket8, lanes: Mask8, c: Vec3x8, r: F8) -> bool {
    simd::none(simd::and_not(
        lanes,
        sphere::moves_away8(p.origin, p.dir, c, r),
    ))
}

/// The first halves of eight lanes' cell records, transposed (`simd::load_half_rows8::<0>`): the
/// inline spheres' centres' x, y, z and their radius words (`RADIUS_MORE` set on a cell with
/// further spheres).
type Half8 = [simd::U8; 4];

/// Word offsets in a `CellRecord`.
const REC_ID: usize = 4;
const REC_MORE: usize = 5;
const REC_MORE_COUNT: usize = 6;
const REC_MATERIAL: usize = 7;

#[derive(Clone, Debug)]
pub struct SphereGrid {
    /// The grid's box (the gridded spheres' boxes widened by the margin).
    pub bounds: Aabb,
    pub dims: [u32; 3],
    pub cell: [f32; 3],
    pub inv_cell: [f32; 3],
    /// One record per cell (`x + dims[0]·(y + dims[1]·z)`).
    ///
    /// Measured and not kept (2026-12-24, AMD EPYC, 2 threads, in-process pairs of 21, two
    /// grids in one process, one per order, the same code with the cell id's three strides
    /// read from the grid, medians of the pair ratios, new / this): the records stored y
    /// first (`y + dims[1]·(x + dims[0]·z)`, so that a column of the dense field's 12 layers
    /// is contiguous and a ray climbing through them shares lines): frame 1.006 on the dense
    /// field 1M (primary class 1.018, its x-neighbouring lanes then sharing fewer lines;
    /// bounce 1 0.995), 0.991 on the 100k field, 0.983 on sphere_cube; million_spheres, one
    /// layer, 0.996.
    pub cells: Vec<CellRecord>,
    /// The second and later spheres of each cell (centre, radius), cell after cell, in
    /// increasing sphere index within a cell, and their primitive ids.
    pub more_spheres: Vec<[f32; 4]>,
    pub more_ids: Vec<u32>,
    pub more_materials: Vec<u32>,
    /// Cell entries in all (a sphere that overlaps several cells is entered in each).
    pub entries: usize,
    /// Cells that hold at least one entry.
    pub occupied: usize,
    /// Spheres tested by brute force beside the grid (too large for it).
    pub rest: Vec<u32>,
    /// `rest` split by `is_ground`, each in `rest`'s order: the grounds, and the others. The
    /// per-packet loops over `rest` take these lists instead of reading each sphere's radius
    /// to ask. (Measured 2026-12-24, AMD EPYC, 2 threads, in-process pairs of 21, against the
    /// radius read in each loop: frame 1.005 and 0.969 on the dense field 1M, primary class
    /// 0.988 and 0.959; within the noise, which on million_spheres, where `rest` is empty and
    /// nothing changed, read 0.984. Kept as the simpler loops.)
    pub rest_grounds: Vec<u32>,
    /// The grounds' boxes (`Aabb::of_sphere`, the box `sphere::admits8` forms, bit for bit), for
    /// `closest8_grounds_reached`'s check of every packet, which formed them from the centre and
    /// radius each time (~36 vector operations). Measured 2026-12-24 (AMD EPYC, 2 threads,
    /// in-process pairs of 21, separate copies of `closest8`, medians of the pair ratios, new /
    /// old), frame: dense field 1M 0.984 and 0.981 (primary class 0.981, 0.986), the 100k field
    /// 0.984; million_spheres, which has no ground and runs the same code, 0.990: the noise.
    pub rest_ground_boxes: Vec<Aabb>,
    pub rest_others: Vec<u32>,
    /// Rays whose origin has a coordinate beyond this magnitude take the BVH.
    pub safe_radius: f32,
    /// A `rest` sphere of a larger radius is a ground under the grid (larger than the grid's
    /// box: the sum of its sides), which `occluded8_rest` lets a packet skip when every lane
    /// leaves it.
    pub ground_radius: f32,
    /// Whether the reflection and shadow walks prefetch the cell records two cells ahead
    /// (`walk`); set where the records outgrow the caches (`GridRule::prefetch_min_bytes`).
    pub prefetch: bool,
}

impl SphereGrid {
    /// The grid over `s`, or why not: `rule` says the scene does not suit one, or the grid's
    /// numbers would not hold (see the module doc).
    pub fn build(s: &Spheres, rule: &GridRule) -> Result<SphereGrid, String> {
        let n = s.len();
        if n < rule.min_spheres {
            return Err(format!("{n} spheres, fewer than {}", rule.min_spheres));
        }
        // The median radius of an evenly strided sample (the rule needs only its scale).
        let mut radii: Vec<f32> = s.r.iter().step_by((n / 4096).max(1)).copied().collect();
        let mid = radii.len() / 2;
        let median = *radii.select_nth_unstable_by(mid, f32::total_cmp).1;
        let large = median * rule.large_radius;
        let (mut small, mut rest) = (Vec::with_capacity(n), Vec::new());
        for i in 0..n {
            // A record's radius carries `RADIUS_MORE` in its sign bit: no negative radius (the
            // scene checks refuse them; a sphere built in code might not be).
            if s.r[i].is_sign_negative() {
                return Err(format!("sphere {i} has a negative radius"));
            }
            if s.r[i] > large {
                rest.push(i as u32);
            } else {
                small.push(i as u32);
            }
        }
        // Not with `large_radius` ≥ 1 (the median is one of the radii, not above `large`); a
        // rule with a smaller one can send every sphere to `rest`.
        if small.is_empty() {
            return Err(format!(
                "no sphere within {}x the median radius {median:e}",
                rule.large_radius
            ));
        }
        if rest.len() > rule.max_rest {
            return Err(format!(
                "{} spheres larger than {}x the median radius, more than {}",
                rest.len(),
                rule.large_radius,
                rule.max_rest
            ));
        }
        let mut bounds = small
            .par_iter()
            .fold(
                || Aabb::EMPTY,
                |b, &i| b.union(&Aabb::of_sphere(s.center(i as usize), s.r[i as usize])),
            )
            .reduce(|| Aabb::EMPTY, |a, b| a.union(&b));
        let ext: [f64; 3] = std::array::from_fn(|k| (bounds.max[k] - bounds.min[k]) as f64);
        // Cubic cells, about `cells_per_sphere` of them per sphere, as the starting point; then
        // each axis's cell count is searched near it for the fewest cells per sphere along that
        // axis (`axis_dims`), which finds the lattice of a field like SCENE.md's.
        let volume = ext.iter().map(|e| e.max(1e-30)).product::<f64>();
        let target = (small.len() as f64 * rule.cells_per_sphere as f64).min(MAX_CELLS);
        let side = (volume / target).cbrt();
        let sample: Vec<u32> = small
            .iter()
            .step_by((small.len() / 4096).max(1))
            .copied()
            .collect();
        let mut dims = [1u32; 3];
        for k in 0..3 {
            let d0 = ((ext[k] / side).ceil() as u32).clamp(1, 2048);
            dims[k] = axis_dims(s, &sample, k, bounds.min[k], ext[k], d0);
        }
        if dims.iter().map(|&d| d as f64).product::<f64>() > MAX_CELLS {
            return Err(format!("more than {MAX_CELLS} cells"));
        }
        let cell_min = (0..3)
            .map(|k| ext[k] as f32 / dims[k] as f32)
            .fold(f32::INFINITY, f32::min);
        let reach0 = (0..3)
            .map(|k| bounds.min[k].abs().max(bounds.max[k].abs()))
            .fold(0.0f32, f32::max);
        // Cells below 2⁻¹² of the coordinates' magnitude (a tiny cluster far from the origin, or
        // spheres of radius 0) would be dominated by the DDA's rounding: no grid.
        if !(cell_min >= reach0 * MIN_CELL_OF_REACH && cell_min >= f32::MIN_POSITIVE * 1024.0) {
            return Err(format!(
                "cells of {cell_min:e} at coordinates of {reach0:e}: below the DDA's rounding"
            ));
        }
        // Large enough that rays from within 4× the grid's reach pass `accepts` (see
        // `safe_radius` below).
        let reach = reach0;
        let margin = (cell_min * MARGIN_OF_CELL)
            .max(MARGIN_OF_REACH * f32::EPSILON * reach)
            .max(f32::MIN_POSITIVE);
        for k in 0..3 {
            bounds.min[k] -= margin;
            bounds.max[k] += margin;
        }
        let cell: [f32; 3] =
            std::array::from_fn(|k| (bounds.max[k] - bounds.min[k]) / dims[k] as f32);
        let inv_cell: [f32; 3] = std::array::from_fn(|k| 1.0 / cell[k]);
        if !inv_cell.iter().all(|v| v.is_finite()) {
            return Err("a cell side without a finite reciprocal".into());
        }
        let safe_radius = margin / (SAFE_RADIUS_EPS * f32::EPSILON);
        let reach = reach + margin;
        if !(reach < safe_radius) {
            return Err(format!(
                "its box reaches {reach:e}, beyond its safe radius {safe_radius:e}"
            ));
        }
        // The cells sphere `i`'s widened box overlaps, per axis (inclusive).
        let span = |i: usize| {
            let b = Aabb::of_sphere(s.center(i), s.r[i]);
            let lo: [u32; 3] = std::array::from_fn(|k| {
                let x = (b.min[k] - margin - bounds.min[k]) * inv_cell[k];
                (x.floor().max(0.0) as u32).min(dims[k] - 1)
            });
            let hi: [u32; 3] = std::array::from_fn(|k| {
                let x = (b.max[k] + margin - bounds.min[k]) * inv_cell[k];
                (x.floor().max(0.0) as u32).min(dims[k] - 1)
            });
            (lo, hi)
        };
        // Each sphere's cell range, computed once (in parallel) for the count and the fill.
        let spans: Vec<([u32; 3], [u32; 3])> =
            small.par_iter().map(|&i| span(i as usize)).collect();
        // The entries the spans make, summed before anything is counted per cell: the count
        // visits every entry, so spheres that each span many cells (coincident ones, or a
        // lattice of spacing far below its radius) took it tens of seconds to reach the bound
        // (1,000,000 copies of one sphere: 55 s before the grid was declined).
        let entries: f64 = spans
            .par_iter()
            .map(|(lo, hi)| (0..3).map(|k| (hi[k] - lo[k] + 1) as f64).product::<f64>())
            .sum();
        if entries > rule.max_entries_per_sphere as f64 * small.len() as f64 {
            return Err(format!(
                "more than {} cell entries per sphere",
                rule.max_entries_per_sphere
            ));
        }
        let cells = (dims[0] * dims[1] * dims[2]) as usize;
        let (start, items, more_start, entries) = sort_by_cell(&small, &spans, dims);
        let occupied = (0..cells.div_ceil(SORT_BLOCK))
            .into_par_iter()
            .map(|b| {
                (b * SORT_BLOCK..((b + 1) * SORT_BLOCK).min(cells))
                    .filter(|&c| start[c + 1] > start[c])
                    .count()
            })
            .sum::<usize>();
        let efficiency = grid_efficiency(cells, occupied, entries);
        if efficiency < rule.min_efficiency as f64 {
            // Three decimals (so that a value just below the bound does not print as it), or two
            // digits where that would round to zero.
            let shown = if efficiency >= 0.001 {
                format!("{efficiency:.3}")
            } else {
                format!("{efficiency:.1e}")
            };
            return Err(format!(
                "efficiency {shown}, below {}: {:.1}% of its {cells} cells hold a sphere, {:.2} \
                 entries each",
                rule.min_efficiency,
                100.0 * occupied as f64 / cells as f64,
                entries as f64 / occupied.max(1) as f64
            ));
        }
        let record = |c: usize| {
            let (a, b) = (start[c] as usize, start[c + 1] as usize);
            let mut w = [0u32; 8];
            if a == b {
                w[..4].fill(f32::NAN.to_bits());
                w[REC_ID] = prim_id::MISS;
            } else {
                let i = items[a] as usize;
                let [x, y, z] = s.center(i);
                w[..4].copy_from_slice(&[x, y, z, s.r[i]].map(f32::to_bits));
                if b - a > 1 {
                    w[3] |= RADIUS_MORE;
                }
                w[REC_ID] = prim_id::SPHERE | i as u32;
                w[REC_MORE] = more_start[c];
                w[REC_MORE_COUNT] = (b - a - 1) as u32;
                w[REC_MATERIAL] = s.material[i];
            }
            CellRecord(w)
        };
        // Huge pages: see `huge` (measured there).
        let records = crate::huge::collect(cells, record);
        // Every cell's entries after its first, in cell order; blocks of cells in parallel.
        let further: Vec<u32> = (0..cells.div_ceil(SORT_BLOCK))
            .into_par_iter()
            .flat_map_iter(|b| {
                (b * SORT_BLOCK..((b + 1) * SORT_BLOCK).min(cells)).flat_map(|c| {
                    items[start[c] as usize..start[c + 1] as usize]
                        .iter()
                        .skip(1)
                        .copied()
                })
            })
            .collect();
        // Overflow slots must stay clear of `WIN_MORE`.
        if further.len() >= WIN_MORE as usize {
            return Err(format!(
                "{} overflow entries, too many to index",
                further.len()
            ));
        }
        let more_spheres = further
            .par_iter()
            .map(|&i| {
                let [x, y, z] = s.center(i as usize);
                [x, y, z, s.r[i as usize]]
            })
            .collect();
        let more_ids = further.par_iter().map(|&i| prim_id::SPHERE | i).collect();
        let more_materials = further
            .par_iter()
            .map(|&i| s.material[i as usize])
            .collect();
        let ground_radius = (0..3).map(|k| bounds.max[k] - bounds.min[k]).sum();
        let (rest_grounds, rest_others): (Vec<u32>, Vec<u32>) = rest
            .iter()
            .partition(|&&i| is_ground(s, i as usize, ground_radius));
        let rest_ground_boxes = rest_grounds
            .iter()
            .map(|&i| Aabb::of_sphere(s.center(i as usize), s.r[i as usize]))
            .collect();
        Ok(SphereGrid {
            bounds,
            dims,
            cell,
            inv_cell,
            cells: records,
            more_spheres,
            more_ids,
            more_materials,
            entries,
            occupied,
            rest,
            rest_grounds,
            rest_ground_boxes,
            rest_others,
            safe_radius,
            ground_radius,
            prefetch: size_of::<CellRecord>() * cells >= rule.prefetch_min_bytes,
        })
    }

    /// The fraction of cells that hold a sphere over the entries an occupied cell holds on
    /// average (what `GridRule::min_efficiency` bounds).
    pub fn efficiency(&self) -> f64 {
        grid_efficiency(self.cells.len(), self.occupied, self.entries)
    }

    pub fn bytes(&self) -> usize {
        size_of::<CellRecord>() * self.cells.len()
            + 16 * self.more_spheres.len()
            + 4 * (self.more_ids.len() + self.more_materials.len())
            + 8 * self.rest.len()
            + size_of::<Aabb>() * self.rest_ground_boxes.len()
    }

    /// The cell records as rows of words (what the walk loads from).
    ///
    /// (Measured and not kept, 2026-12-24, AMD EPYC, 2 threads, in-process pairs of 21: the
    /// grid's bound asserted here, `0 < n ≤ 2²³`, so that LLVM drops the row loads' per-step
    /// `ROWS8_MAX` test and their fallback path from the walks, 275 instructions fewer in
    /// `closest8`: frame 1.012 and 1.007 on the dense field 1M, 1.010 on million_spheres, the
    /// shadow class 1.025 (slower in 21 of 21).)
    #[inline]
    fn rows(&self) -> &[[u32; 8]] {
        // SAFETY: `CellRecord` is `repr(C)` around `[u32; 8]`, 32 bytes with no padding (its
        // alignment equals its size), so `n` records are `n` consecutive initialized `[u32; 8]`.
        unsafe {
            std::slice::from_raw_parts(self.cells.as_ptr().cast::<[u32; 8]>(), self.cells.len())
        }
    }

    /// Whether the grid walk may answer for this packet (every active origin within
    /// `safe_radius`).
    #[inline]
    pub fn accepts(&self, p: &RayPacket8) -> bool {
        simd::none(simd::and_not(p.active, self.near_lanes(p)))
    }

    /// Closest hit of the packet's active lanes over the gridded and the `rest` spheres: updates
    /// `hit` (which comes as `Hit8::miss(tmax)`: a lane whose id is unchanged at the end found no
    /// sphere here) exactly as the BVH walk over all spheres would, and `rec` with the hit sphere
    /// of every lane whose hit changes. Returns the cells
    /// visited (packet steps), for the statistics. `from_surfaces`: the rays start on surfaces
    /// (reflection rays), so that the walk's first step asks whether every lane leaves its
    /// cell's sphere (`leave_their_spheres`); a hint only, the hits are the same either way.
    ///
    /// The box check every sphere query applies to a candidate (`sphere::admits1`) is made here
    /// once per lane, on the final hit of the walk and the `rest` spheres, not on every closer
    /// candidate. That is exact: if
    /// the walk's nearest candidate is admitted it is also the nearest admitted one, and the
    /// checked walk would have taken it at the same step with the same `t` from there on. A
    /// lane whose final hit is not admitted (a grazing hit, see there; none in the shipped
    /// scenes' renders) is walked again, checking every candidate. Dense field 1M, 2 threads,
    /// four alternating rounds, frame medians: 68.9/69.2/68.7/69.1 ms before the check existed,
    /// 72.5/73.1/72.2/71.8 checking every candidate in the one walk, 71.1/70.6/72.1/71.0 as
    /// here (primary class 28.0 → 29.4 ms: the one check is ~45 vector operations, 3% of a
    /// primary packet's 5.4 steps). With the re-walk inlined beside the first walk, the first
    /// ran slower (73.9 ms in the same run as 70.3 before).
    ///
    /// A ground (`is_ground`: the dense field's r = 10⁴ sphere under the grid) is tested after
    /// the walk, and only on the lanes that can still reach it (`closest8_grounds_reached`); the
    /// other `rest` spheres before it, as their hits may end a walk early. Exact too: a lane's
    /// ground candidate at `t ≤ hit.t` counts only if the ray enters the ground's box by
    /// `reach(t) ≤ reach(hit.t)`, the very check `admits8` makes, so a lane that does not enter it
    /// by `reach(hit.t)` has no candidate there that could count, and the final hit, when it is
    /// admitted, is still the nearest admitted one. (Tested before the walk, the ground bounds
    /// it, but under the dense field the walk leaves the grid's box before it meets the ground.)
    ///
    /// The hit and the record are worked on as local copies and written back once, before the
    /// recheck: through the `&mut` references (this function is out of line, LLVM's choice),
    /// the walk stored the hit's `t` to the caller's memory at every step, and the record's
    /// lane-masked updates became four `vmaskmovps` stores, which the caller's shading then
    /// read back. Measured 2026-12-24 (AMD EPYC, 2 threads, in-process pairs of 21, the two
    /// forms as separate copies of this function, medians of the pair ratios, copies /
    /// references), frame and primary class: dense field 1M 0.993 / 0.971 and again 0.966 /
    /// 0.958, million_spheres 0.994 / 0.995, the 100k field 0.983 / 0.974, sphere_cube
    /// 0.976 / 0.969 (primary faster in 21 of 21 pairs).
    #[allow(clippy::too_many_arguments)]
    #[inline]
    pub fn closest8(
        &self,
        p: &RayPacket8,
        pre: &SphereRay8,
        s: &Spheres,
        formula: SphereFormula,
        from_surfaces: bool,
        hit: &mut Hit8,
        rec: &mut SphereRecord8,
    ) -> u64 {
        let start = *hit;
        let (mut h, mut r) = (*hit, *rec);
        self.closest8_rest::<false>(p, pre, s, formula, &mut h, &mut r);
        let mut cells =
            self.closest8_walk_unchecked(p, pre, formula, from_surfaces, &mut h, &mut r);
        self.closest8_grounds_reached(p, pre, s, formula, &mut h, &mut r);
        let changed = simd::and_not(p.active, simd::u_eq(h.prim, start.prim));
        // The box check only where some lane has a new hit: a packet that found nothing (the
        // sky) skips its ~45 operations. Measured 2026-12-24 (AMD EPYC, 2 threads, in-process
        // pairs of 21, the two forms as separate copies of this function, medians of the pair
        // ratios, new / old), frame and primary class: dense field 1M 0.968 / 0.958 and 0.994 /
        // 0.990 (1 thread, 15 pairs: 0.975 / 0.972), million_spheres 0.976 / 0.983 and 0.993 /
        // 0.987, the 100k field 1.006 / 1.000 and 0.988 / 0.970, sphere_cube 0.978 / 0.981.
        let recheck = if simd::none(changed) {
            changed
        } else {
            let counted = sphere::admits8(p.origin, pre, r.center, r.radius, h.t);
            simd::and_not(changed, counted)
        };
        (*hit, *rec) = (h, r);
        if simd::any(recheck) {
            cells += self.closest8_recheck(p, recheck, start, pre, s, formula, hit, rec);
        }
        cells
    }

    /// `closest8` again for the lanes in `recheck`, from their hit at the start, checking every
    /// closer candidate. Out of line: inlined, the second copy of the walk slowed the first.
    #[cold]
    #[inline(never)]
    #[allow(clippy::too_many_arguments)]
    fn closest8_recheck(
        &self,
        p: &RayPacket8,
        recheck: Mask8,
        start: Hit8,
        pre: &SphereRay8,
        s: &Spheres,
        formula: SphereFormula,
        hit: &mut Hit8,
        rec: &mut SphereRecord8,
    ) -> u64 {
        hit.t = simd::select(recheck, start.t, hit.t);
        hit.prim = simd::select_u(recheck, start.prim, hit.prim);
        let q = RayPacket8 {
            active: recheck,
            ..*p
        };
        self.closest8_rest::<true>(&q, pre, s, formula, hit, rec);
        self.closest8_walk_checked(&q, pre, formula, hit, rec)
    }

    /// The walk of `closest8` without the box check. A step reads only the first half of each
    /// lane's record (the sphere; the sign of its radius word flags further spheres,
    /// `RADIUS_MORE`) and has no data-dependent branch on its inline sphere: `roots8`'s early
    /// exit is off, and the hit's `t` and each lane's winner (its cell, or its overflow slot
    /// with `WIN_MORE` set) are selected every step. The winner's id and record are read once
    /// after the walk, and at an exact tie in `t` (rare) then and there. The cell's further
    /// spheres (in at most one cell in forty on the dense field: 1.02 entries per sphere, one
    /// sphere per lattice cell) stay behind a branch.
    ///
    /// Measured against the previous walk (a branch on each step's candidates, the hit's id and
    /// record updated there, full rows transposed), 2026-12-21, the two walks alternating frame
    /// by frame in one process (a switch used only for the measurement), medians of the
    /// frame-pair ratios: dense field 1M, 1 thread, 15 pairs, 0.962 (faster in 10); 2 threads, 20
    /// pairs, 0.962 (16); dense_field_100k, 1 thread, 20 pairs, 0.970 (16); sphere_cube, 15
    /// pairs, 0.983 (12); million_spheres, 1 thread, 15 pairs, 1.021 (6), 2 threads, 20 pairs,
    /// 1.000 (10). Images byte-identical. Of that, the branch-free step alone (full rows): dense
    /// field 1M 0.959 (13 of 15), million_spheres 0.998 (8 of 15); the half rows and lazy ids
    /// against it, 0.982 (11 of 15) and 0.989 (10 of 15).
    ///
    /// Then the winners' ids read from the same rows as their records after the walk (one row
    /// load, not a half row for the id and a row for the record): cross-binary, 2 threads,
    /// frame medians of 7 in alternating rounds, against the build before this walk: dense field
    /// 1M 125.2/119.8/121.0 → 123.0/116.6/120.3 ms; million_spheres 75.6/80.2/75.6/78.9 →
    /// 77.3/78.9/80.1/80.8 ms, where the per-packet work after the walk weighs more (0.5 steps
    /// per ray against 0.85). And `roots8`'s early exit kept in the step, in-process pairs:
    /// million_spheres 1.001 (2 threads, 7 of 15 faster) and 0.988 (1 thread, 9 of 10), dense
    /// field 1M 1.014 (2 threads, 5 of 15): not kept, the dense field being the harder case.
    ///
    /// What limits a step, measured the same way (2026-12-21): six dependent multiplies by a
    /// `black_box`ed 1.0 put on each step's `t` before the candidate test (each through memory:
    /// about 60 cycles more on the step's longest chain, about 18 macro-ops more, ~8% of the
    /// step's) cost 8.7% of the frame on the dense field 1M and 8.0% on million_spheres (1
    /// thread, 7 pairs each, slower in every pair), about 17% of the walk's time. Were the step
    /// bound by its chain's latency the cost would have been near 50%, were it bound by its
    /// macro-ops near 8%: consecutive steps overlap (a step's kernel does not wait on the
    /// previous one's, only its last few masks do), so mostly the work per step counts, as
    /// Zen 3's 256-entry reorder buffer holds about one step of ~230 instructions.
    ///
    /// Measured before and not kept: the hit's record (five vectors) selected unconditionally
    /// every step, with the candidate branches left in: dense field 1M, 1 thread, three rounds,
    /// primary class 68–71 → 87–90 ms, shadow 22–24 → 29–30 ms (the record's vectors stay live
    /// across the walk, and AVX2 has 16 registers); and one winner vector as here but with the
    /// candidate branches and full rows (2026-12-18, 2 threads, three alternating rounds, frame
    /// medians of five): dense field 1M 70.9/71.6/69.6 → 72.8/73.6/73.8 ms, 100k 57.8/57.4/57.6
    /// → 60.2/59.8/60.2, million_spheres 40.3/40.1/40.1 → 41.3/41.7/41.5.
    ///
    /// And (2026-12-23, AMD EPYC, in-process pairs): this walk monomorphized over the sphere
    /// formula, with the records' length asserted once before it, so that the step's test of
    /// the formula and the row loads' length checks (three fused compare-and-branch pairs a
    /// step) could go: dense field 1M 0.992 and 1.021 (1 thread, 15 pairs each), 0.993 (2
    /// threads, 21); million_spheres 1.009 (2 threads, 21), 1.005 (1 thread, 15). No gain.
    ///
    /// And (2026-12-24, AMD EPYC, in-process pairs of 21, 2 threads): the further spheres'
    /// branch moved into a `#[cold]` function kept out of line, for a smaller loop: frame 1.021
    /// on the dense field 1M and 1.034 on million_spheres. Nor did `std::hint::cold_path` in
    /// the rare branches (the further spheres, the tie at equal `t`, a winner from the overflow
    /// arrays), which keeps the code in line but lays it out of the loop's path: 0.997 on the
    /// dense field 1M, 1.000 on million_spheres (2026-12-24, 21 pairs each, 2 threads).
    /// (Profile-guided optimisation measured about 5% faster, see `Cargo.toml`, but not here:
    /// in one pair profiled beside the plain build, 1 thread, 20 frames of the dense field 1M
    /// each, this function had the same samples, 3,583 and 3,587; the fewer were in the
    /// shading and the queues.)
    #[inline(always)]
    fn closest8_walk_unchecked(
        &self,
        p: &RayPacket8,
        pre: &SphereRay8,
        formula: SphereFormula,
        from_surfaces: bool,
        hit: &mut Hit8,
        rec: &mut SphereRecord8,
    ) -> u64 {
        let mut cells = 0u64;
        let mut win = simd::u_splat(WIN_NONE);
        let rows = self.rows();
        let as_f = |u: simd::U8| wide::bytemuck::cast::<simd::U8, F8>(u);
        let prefetch = from_surfaces && self.prefetch;
        self.walk(p, pre, hit.t, prefetch, |lanes, t_exit, cell_ids, half| {
            let [x, y, z, r_more] = half;
            cells += 1;
            let c = Vec3x8::new(as_f(x), as_f(y), as_f(z));
            let r = record_radius(r_more);
            if !(from_surfaces && cells == 1 && leave_their_spheres(p, lanes, c, r)) {
                let (t, valid) = sphere::sphere_t8::<false>(p.origin, p.dir, pre, c, r, formula);
                let cand = simd::and(simd::and(lanes, valid), simd::gt(t, simd::splat(0.0)));
                let mut closer = simd::and(cand, simd::lt(t, hit.t));
                if simd::any(simd::and(cand, simd::eq(t, hit.t))) {
                    let now = Hit8 {
                        t: hit.t,
                        prim: self.winner_ids(win, hit.prim),
                    };
                    let ids = simd::load_half_rows8::<1>(rows, cell_ids)[REC_ID - 4];
                    closer = now.closer_lanes(t, ids, cand);
                }
                hit.t = simd::select(closer, t, hit.t);
                win = simd::select_u(closer, cell_ids, win);
            }
            let more = simd::and(lanes, simd::u_lt(simd::u_splat(!RADIUS_MORE), r_more));
            if simd::any(more) {
                let w = simd::load_half_rows8::<1>(rows, cell_ids);
                let (first, count) = (w[REC_MORE - 4], w[REC_MORE_COUNT - 4]);
                self.test_more(
                    p,
                    pre,
                    formula,
                    more,
                    first,
                    count,
                    |t, ids, cand, slot, _, _| {
                        let now = Hit8 {
                            t: hit.t,
                            prim: self.winner_ids(win, hit.prim),
                        };
                        let closer = now.closer_lanes(t, ids, cand);
                        hit.t = simd::select(closer, t, hit.t);
                        win = simd::select_u(closer, slot | simd::u_splat(WIN_MORE), win);
                    },
                );
            }
            // Lanes whose hit lies before the cell's exit are done (see the module doc).
            let done = simd::le(hit.t, t_exit * simd::splat(1.0 - STOP_SLACK));
            simd::and_not(lanes, done)
        });
        // The winners' ids and records, read once: a cell winner's whole row holds both.
        let won = simd::and(p.active, simd::u_lt(win, simd::u_splat(WIN_NONE)));
        if simd::any(won) {
            let in_cell = simd::and(won, simd::u_lt(win, simd::u_splat(WIN_MORE)));
            if simd::any(in_cell) {
                let w = simd::load_rows8(rows, win);
                let c = Vec3x8::new(as_f(w[0]), as_f(w[1]), as_f(w[2]));
                hit.prim = simd::select_u(in_cell, w[REC_ID], hit.prim);
                rec.set(in_cell, c, record_radius(w[3]), w[REC_MATERIAL]);
            }
            let in_more = simd::and_not(won, in_cell);
            if simd::any(in_more) {
                let slot = simd::select_u(in_more, win ^ simd::u_splat(WIN_MORE), simd::u_splat(0));
                let [x, y, z, r] = simd::load_rows4(&self.more_spheres, slot);
                let material = simd::gather8_u(&self.more_materials, slot);
                hit.prim = simd::select_u(in_more, simd::gather8_u(&self.more_ids, slot), hit.prim);
                rec.set(in_more, Vec3x8::new(x, y, z), r, material);
            }
        }
        cells
    }

    /// The primitive ids of `closest8_walk_unchecked`'s winners (`win`), and `prim` in the
    /// lanes the walk has not won.
    #[inline]
    fn winner_ids(&self, win: simd::U8, prim: simd::U8) -> simd::U8 {
        let in_cell = simd::u_lt(win, simd::u_splat(WIN_MORE));
        let in_more = simd::and_not(simd::u_lt(win, simd::u_splat(WIN_NONE)), in_cell);
        let mut ids = prim;
        if simd::any(in_cell) {
            let cell = simd::select_u(in_cell, win, simd::u_splat(0));
            let id = simd::load_half_rows8::<1>(self.rows(), cell)[REC_ID - 4];
            ids = simd::select_u(in_cell, id, ids);
        }
        if simd::any(in_more) {
            let slot = simd::select_u(in_more, win ^ simd::u_splat(WIN_MORE), simd::u_splat(0));
            ids = simd::select_u(in_more, simd::gather8_u(&self.more_ids, slot), ids);
        }
        ids
    }

    /// Tests the further spheres of each lane's cell (lanes in `more`, `count` of them from
    /// slot `first` of the overflow arrays), one slot per lane at a time, and hands every valid
    /// candidate to `found(t, ids, candidates, slots, centres, radii)`.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn test_more(
        &self,
        p: &RayPacket8,
        pre: &SphereRay8,
        formula: SphereFormula,
        more: Mask8,
        first: simd::U8,
        count: simd::U8,
        mut found: impl FnMut(F8, simd::U8, Mask8, simd::U8, Vec3x8, F8),
    ) {
        let end = first + count;
        let mut slot = first;
        loop {
            let here = simd::and(more, simd::u_lt(slot, end));
            if simd::none(here) {
                return;
            }
            let slot_here = simd::select_u(here, slot, simd::u_splat(0));
            let [x, y, z, r] = simd::load_rows4(&self.more_spheres, slot_here);
            let c = Vec3x8::new(x, y, z);
            let (t, valid) = sphere::sphere_t8::<true>(p.origin, p.dir, pre, c, r, formula);
            let cand = simd::and(simd::and(here, valid), simd::gt(t, simd::splat(0.0)));
            if simd::any(cand) {
                found(
                    t,
                    simd::gather8_u(&self.more_ids, slot_here),
                    cand,
                    slot_here,
                    c,
                    r,
                );
            }
            slot += simd::u_splat(1);
        }
    }

    /// The walk of `closest8_recheck`: each closer candidate put to the box check. Cold (see
    /// there), so it keeps the plain form: a branch on each candidate, the record updated with
    /// the hit.
    #[inline(always)]
    fn closest8_walk_checked(
        &self,
        p: &RayPacket8,
        pre: &SphereRay8,
        formula: SphereFormula,
        hit: &mut Hit8,
        rec: &mut SphereRecord8,
    ) -> u64 {
        let mut cells = 0u64;
        self.walk(p, pre, hit.t, false, |lanes, t_exit, cell_ids, half| {
            cells += 1;
            self.test_cells(
                p,
                pre,
                formula,
                lanes,
                false,
                cell_ids,
                half,
                |t, ids, cand, sphere| {
                    let mut closer = hit.closer_lanes(t, ids, cand);
                    if simd::any(closer) {
                        let (c, r, _) = sphere();
                        closer = simd::and(closer, sphere::admits8(p.origin, pre, c, r, t));
                    }
                    hit.t = simd::select(closer, t, hit.t);
                    hit.prim = simd::select_u(closer, ids, hit.prim);
                    if simd::any(closer) {
                        let (c, r, material) = sphere();
                        rec.set(closer, c, r, material);
                    }
                },
            );
            // Lanes whose hit lies before the cell's exit are done (see the module doc).
            let done = simd::le(hit.t, t_exit * simd::splat(1.0 - STOP_SLACK));
            simd::and_not(lanes, done)
        });
        cells
    }

    /// The active lanes that a sphere blocks in `(0, tmax)`, and the cells visited.
    ///
    /// Measured and not kept (2026-12-21): this walk in `closest8`'s branch-free form (half
    /// rows, no branch on a step's candidates; a lane stopped at its first candidate in
    /// `(0, tmax)` and the box check made once after the walk on that sphere, a lane that fails
    /// it walked again checking every candidate). Images byte-identical; in-process pair ratios
    /// (the two walks alternating frame by frame), new / old, 15 pairs each: dense field 1M
    /// 1.003 (1 thread) and 0.999 (2 threads), million_spheres 1.003 (1 thread); with `roots8`'s
    /// early exit kept, 1.001, 0.998 and 1.002. A shadow ray takes 0.46 steps on the dense
    /// field (0.22 on million_spheres), and the per-packet work the form adds ate what its
    /// steps saved.
    #[inline]
    pub fn occluded8(
        &self,
        p: &RayPacket8,
        pre: &SphereRay8,
        s: &Spheres,
        formula: SphereFormula,
    ) -> (Mask8, u64) {
        let mut blocked = self.occluded8_rest(p, pre, s, formula);
        let mut cells = 0u64;
        let q = RayPacket8 {
            active: simd::and_not(p.active, blocked),
            ..*p
        };
        if simd::none(q.active) {
            return (blocked, cells);
        }
        // Shadow rays start on surfaces, as reflection rays do (see `walk`).
        let prefetch = self.prefetch;
        self.walk(
            &q,
            pre,
            p.tmax,
            prefetch,
            |lanes, t_exit, cell_ids, half| {
                cells += 1;
                let tmax = p.tmax;
                self.test_cells(
                    &q,
                    pre,
                    formula,
                    lanes,
                    cells == 1,
                    cell_ids,
                    half,
                    |t, _, cand, sphere| {
                        let hits = simd::and(cand, simd::lt(t, tmax));
                        if simd::any(hits) {
                            let (c, r, _) = sphere();
                            let counted = sphere::admits8(q.origin, pre, c, r, t);
                            blocked = simd::or(blocked, simd::and(hits, counted));
                        }
                    },
                );
                // Done: blocked, or the segment ends within this cell.
                let ends = simd::le(tmax, t_exit * simd::splat(1.0 - STOP_SLACK));
                simd::and_not(simd::and_not(lanes, blocked), ends)
            },
        );
        (simd::and(blocked, p.active), cells)
    }

    /// Tests the spheres of each lane's cell (`cell_ids`, lanes in `lanes`; on a walk's `first`
    /// step not the inline spheres every lane leaves, `leave_their_spheres`) and hands every
    /// valid candidate (`t > 0`, the sphere's line met) to `found(t, ids, candidates, sphere)`,
    /// where `sphere()` gives the tested spheres' centres, radii and materials: the cells'
    /// inline spheres first, then their further ones in order.
    ///
    /// The cells' first halves come from the walk (`half`, loaded a step ahead); the second
    /// halves (id, material, the overflow range) are read only when some lane has a candidate
    /// or a cell has further spheres (`RADIUS_MORE`), as `closest8`'s walk reads them. (Before
    /// the walk was pipelined this read whole rows, transposed, `simd::load_rows8`: a step ahead
    /// they would have been eight vectors to carry; see `walk` for the two measured together.)
    ///
    /// The records come as rows, transposed, not as one gather per word (centre, radius,
    /// overflow count; id and material on a candidate): on the AMD EPYC
    /// (Zen 3) the profile had a quarter of the walk's samples waiting on those gathers even
    /// with the grid in L2 (10,000-sphere field). Dense field 1M, 2 threads, six alternating
    /// rounds (each the fastest of 3 frames): frame median 152.5 → 121.2 ms; 1 thread, three
    /// rounds, primary class 87.6/93.4/118.1 → 85.2/86.7/84.3 ms (images byte-identical).
    ///
    /// Measured and not kept: when every active lane's cell is the same, one broadcast load per
    /// word instead of the eight rows and the transpose (measured together with a bare
    /// float-to-index conversion in `dda_cell`, four instructions fewer per step). That holds
    /// for 21% of the steps on the dense field 1M (31% at 100k; counted over a frame), and it
    /// was no faster: 1 thread, three rounds, primary class 71.3/72.2/72.1 → 71.2/73.5/(a
    /// disturbed round) ms; 2 threads, five rounds, frame median 106.8 → 106.3 ms. The
    /// transpose is not what a step waits on.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn test_cells(
        &self,
        p: &RayPacket8,
        pre: &SphereRay8,
        formula: SphereFormula,
        lanes: Mask8,
        first: bool,
        cell_ids: simd::U8,
        half: Half8,
        mut found: impl FnMut(F8, simd::U8, Mask8, &dyn Fn() -> (Vec3x8, F8, simd::U8)),
    ) {
        let as_f = |u: simd::U8| wide::bytemuck::cast::<simd::U8, F8>(u);
        let [x, y, z, r_more] = half;
        let c = Vec3x8::new(as_f(x), as_f(y), as_f(z));
        let r = record_radius(r_more);
        let rows = self.rows();
        if !(first && leave_their_spheres(p, lanes, c, r)) {
            let (t, valid) = sphere::sphere_t8::<true>(p.origin, p.dir, pre, c, r, formula);
            let cand = simd::and(simd::and(lanes, valid), simd::gt(t, simd::splat(0.0)));
            // Only where some lane has a candidate (most tests miss); the id and material are
            // then read from the rows' second halves.
            if simd::any(cand) {
                let w = simd::load_half_rows8::<1>(rows, cell_ids);
                let (id, material) = (w[REC_ID - 4], w[REC_MATERIAL - 4]);
                found(t, id, cand, &|| (c, r, material));
            }
        }
        let more = simd::and(lanes, simd::u_lt(simd::u_splat(!RADIUS_MORE), r_more));
        if simd::any(more) {
            let w = simd::load_half_rows8::<1>(rows, cell_ids);
            self.test_more(
                p,
                pre,
                formula,
                more,
                w[REC_MORE - 4],
                w[REC_MORE_COUNT - 4],
                |t, ids, cand, slot, c, r| {
                    let material = || simd::gather8_u(&self.more_materials, slot);
                    found(t, ids, cand, &|| (c, r, material()));
                },
            );
        }
    }

    /// The lockstep DDA (`pre`: the packet's `SphereRay8`, for the direction's reciprocals): clips
    /// each active lane to the grid and `(0, tmax)`, then calls
    /// `visit(lanes, t_exit, cell_ids, half)` for the lanes' current cells until it returns no
    /// lane, `half` being the first halves of the cells' records (`Half8`), loaded a step ahead
    /// (see the end of this doc); lanes that leave the grid drop out. `visit` must drop every
    /// lane whose segment ends in the cell (`tmax ≤ (1 − STOP_SLACK) · t_exit`): the walk itself
    /// does not test it.
    ///
    /// A packet walks until its last lane is done: on the dense field 1M the lanes of a step
    /// were 55% busy for primary rays, 43% for reflections and 48% for shadow rays. Walking a
    /// wave as a stream instead (a lane whose ray is done takes the wave's next ray at once,
    /// its terms gathered by a rank table of the free lanes) cut the steps per ray (primary 0.68 →
    /// 0.38, bounce 1 1.07 → 0.50, shadow 0.46 → 0.32) but not the time: dense field 1M, 2
    /// threads, three alternating rounds, primary class 50–61 → 64–77 ms, shadow 15–17 →
    /// 19–23 ms, bounce 1 36–46 → 31–38 ms; dense field 100k, 1 thread, bounce 1 58–67 →
    /// 59–66 ms. A step's time is the wait for its lanes' cell records, one cache line per
    /// lane, whether the lanes are busy or not; a stream's lanes drift apart and share fewer
    /// lines, and the refill costs a gather per ray term. Not kept.
    ///
    /// Tried again on the Intel Xeon (Sapphire Rapids class, AVX-512), 2026-12-23, with a
    /// cheaper refill: a tile's primary packets, or a wave's reflection packets, queued term by
    /// term (15 terms a ray: origin, direction, reciprocal, cell index, `a`, `1/a`, `t`; and the
    /// id and slot) by left-packing stores, each free lane given the next ray by one load, one
    /// permute (a rank table of the free lanes) and one blend per term, the hits written back by
    /// slot and finished as `closest8` finishes them. The same images, bit for bit. On an
    /// in-lane measure, the packet walk's lanes were 48.6% busy on the dense field 1M, 57.1% on
    /// the 100k field and 74.3% on million_spheres (lane-steps over 8 × steps, one frame). In
    /// the same in-process pairs as above (1 thread, medians of the pair ratios, stream / packet):
    /// refilled as soon as a lane is free, steps per ray primary 0.68 → 0.38 and bounce 1 1.07 →
    /// 0.50, but dense field 1M 1.122, million_spheres 1.237, 100k 1.232 (slower in every pair);
    /// refilled without a branch on the step's own results (a lane freed at one step takes its
    /// ray at the step after the next, the finished lanes logged by left-packing stores, so that
    /// no step waits on the last one's sphere test), primary 0.47 cells per ray, 1.210 and
    /// 1.316. The step's extra work (17 permuted loads and blends, three packing stores, the
    /// lane state through the stack) costs more than the idle lanes' steps it saves.
    ///
    /// Measured later: the wait is not the records' memory level. With the 1,000,000-sphere
    /// field (32 MB of records), the 100,000 (3.2 MB) and the 10,000 (0.3 MB, in L2), the
    /// primary class took the same 86–88 ms (1 thread, one run), though its steps per ray grow
    /// 0.51 → 0.68; the eight-lane gathers themselves were the cost (see `test_cells`).
    ///
    /// And later again (2026-12-21, in-process pair ratios, 15 pairs each, new / old): the
    /// step's sphere read from a dense copy of the records' first halves (16 bytes a cell, 16 MB
    /// on the dense field 1M, instead of half of each 32-byte row, 32 MB) was no faster. With
    /// the copy on huge pages and its offsets formed in the vector as `load_half_rows8` forms
    /// them: dense field 1M 1.003 (2 threads) and 1.024 (1 thread), million_spheres 1.043 (2
    /// threads); with 4 KB pages, 1.045, 1.050 and 1.032. The footprint of the records is not
    /// what a step waits on.
    ///
    /// Nor is it their cache level (2026-12-24, AMD EPYC, 1 thread, a throwaway build): each
    /// primary packet's query run a second time right after the first, with all it reads then
    /// in cache, took 0.874 of the first run's cycles on the dense field 1M, 0.903 on the 100k
    /// field, 0.811 on million_spheres and 0.902 on sphere_cube (cycle counters around both
    /// runs, six frames each).
    ///
    /// Also measured and not kept, with the records already loaded as rows: a leaner DDA (one
    /// fused multiply-add per axis from a precomputed `cell/d` and `(min + ahead − o)/d`, the
    /// step's sign from `cell/d`, and lanes stopped by the grid's exit distance instead of
    /// per-axis index checks): dense field 1M, 2 threads, six alternating rounds (each the
    /// fastest of 3 frames), frame median 116.2 → 107.0 ms but fastest round 92.2 → 96.8 ms;
    /// million_spheres 72.9 → 71.5 ms, fastest 58.4 → 67.8 ms. Not clearly faster, and its stop
    /// rule would have needed its own exactness argument. (Measured again on 2026-12-24, AMD
    /// EPYC, with the per-axis exit test kept and lanes with a non-finite `cell/d` or offset
    /// given an exit of +∞, in-process pairs of 21, new / old, 2 threads: dense field 1M 0.987
    /// and 0.995 (1 thread, 15 pairs: 0.989), dense_field_100k 1.037, million_spheres 0.998,
    /// sphere_cube 0.988; images byte-identical. Within the noise, and its boundary distances'
    /// error would have been about 12 ε·R instead of 9 at the safe radius.) Walking two packets
    /// interleaved, one step of each in turn (for more loads in flight), was slower: primary
    /// class 55–61 → 76–80 ms (three rounds, 2 threads); so was a branch-free step (the hit's
    /// record fetched once after the walk): frame 124–150 → 151–156 ms.
    ///
    /// Measured and not kept: a sliced walk for coherent packets (Wald et al. 2006's coherent
    /// grid traversal, per 8-ray packet): the grid cut into slices one cell thick across the
    /// axis every lane travels in the same direction; per slice, the rectangle of cells the
    /// lanes' segments cross, each cell tested against all lanes with one broadcast sphere;
    /// the DDA took over once a rectangle held more than a limit of cells. The same images, bit
    /// for bit. Slower on every scene and class: 2 threads, three alternating rounds, frame
    /// medians of 5, DDA only → at most 2 / 8 cells per slice: dense field 1M 114.2/121.6/107.8
    /// → 136.9/133.8/131.9 / 136.4/131.8/105.9 ms (primary class 47.3/49.9/39.6 → 55.3/52.0/
    /// 49.6 ms at 2; shadow 15.5/16.7/13.3 → 20.9/19.5/18.5 ms); dense_field_100k 72.5/74.9/
    /// 76.0 → 87.6/76.6/97.0 / 109.5/82.1/93.8 ms; million_spheres 63.3/67.9/70.7 → 78.3/83.5/
    /// 85.2 / 94.3/97.0/79.2 ms. A packet's rectangles held more cells than the DDA takes steps
    /// (cells tested per closest-hit ray 0.85 → 0.96 at 2, 1.03 at 8; per shadow ray 0.46 →
    /// 0.57, 0.80): a lane crosses ~1.5 cells per slice, and the lanes' footprints add up. A
    /// broadcast test costs more than half a step (a step is mostly its sphere test and hit
    /// update, not its loads and DDA), so the sliced walk did more work. Larger groups of
    /// packets would only widen the rectangles. Measured again on the current walk
    /// (2026-12-25, AMD EPYC Zen 5, 2 threads, cross-binary, alternating, primary class
    /// medians of 7 frames), for primary packets only, with the ranges reduced over the busy
    /// lanes and each cell's sphere tested branch-free: 16.1/16.2 → 24.0/24.3 ms (cells
    /// tested per ray 0.68 → 0.93, 7.4 a packet against 5.4 steps); with the kernel's early
    /// exit, 19.6/20.2 → 28.0/29.0 ms (the machine busier); every layer's 2×2 cells tested
    /// without a branch on the range, 25.7/19.6 → 41.0/38.8 ms (1.90 tests per ray). Not kept.
    ///
    /// Also measured and not kept: finishing a packet's last lanes one ray at a time (once at
    /// most 1, 2 or 3 lanes were left, each walked on alone, the same DDA and stop rule with
    /// the scalar kernel; 37% of the primary class's steps had at most two busy lanes). Dense
    /// field 1M, 2 threads, three alternating rounds, frame medians of 5: packet only
    /// 108.3/109.3/83.6 ms, one lane 108.6/91.4/76.9, two 123.6/98.6/95.9, three
    /// 118.8/121.3/106.8; million_spheres 50.9/63.4/68.7, 55.1/65.4/71.2, 52.9/78.8/68.9,
    /// 62.7/82.3/71.9 ms. A lone lane's scalar step costs nearly what the packet's step does.
    ///
    /// Also measured and not kept: a budgeted walk with re-packing. Each packet walked at most
    /// 3 cells (also tried: 5); the lanes still walking were queued with their DDA state and
    /// best hit (19 words per lane), packed densely into new packets and walked another leg,
    /// until none was left; a tile's 32 primary packets, and each wave's reflection packets,
    /// went through as one batch and were shaded afterwards in their own order. The images
    /// were the same bit for bit, and the steps per ray fell as a simulation from per-lane
    /// step counts had predicted (dense field 1M: primary 0.68 → 0.47, bounce 1 1.07 → 0.67,
    /// bounce 2 1.30 → 0.90), but the time did not: dense field 1M, 2 threads, five alternating
    /// rounds, frame medians of 5: 129.7/136.3/133.3/130.4/129.8 → 166.1/153.2/153.9/171.5/
    /// 169.3 ms (primary class 54.0/61.3/54.9/59.3/53.6 → 77.2/67.9/65.0/69.0/86.2 ms, bounce 1
    /// 32.5/37.0/32.9/35.1/32.1 → 38.7/34.9/34.5/33.4/40.8 ms); million_spheres 77.6/90.4/81.6
    /// → 99.7/94.3/94.1 ms; dense_field_100k 106.4/115.6 → 129.1/140.8 ms. (On the previous
    /// machine, one run: bounce 1 25.8/26.5 → 20.6/20.1 ms, primary the same.) The queue's
    /// compaction stores, the reloads and the per-leg restarts (the sphere box check, the
    /// cold recheck of done lanes) cost more than the idle lanes' steps they saved: a step's
    /// cost barely falls with fewer busy lanes, as the stream experiment above also showed.
    ///
    /// And (2026-12-25, AMD EPYC, 2 threads, cross-binary, alternating rounds, frame medians of
    /// 7): a packet's last busy lanes marched on alone, eight cells a step. Once at most
    /// `k` lanes were busy, the walk handed each one's DDA state to a scalar DDA. That DDA ran
    /// eight cells ahead with the same boundary distances and choice of axis, and the eight
    /// cells' inline spheres were tested against the one ray, broadcast, in one 8-wide kernel.
    /// The images were the same bit for bit. Counting a march as one step, the steps per ray
    /// fell (primary 0.68 → 0.53, bounce 1 1.07 → 0.74 at `k` = 2). The time rose: dense field
    /// 1M, `k` = 2, 47.4/46.7/43.8 → 65.3/66.5/67.1 ms; `k` = 1, 43.8/41.1 → 51.2/46.6 ms
    /// (primary 0.58 cells per ray, bounce 1 0.80). A 1-thread profile put 30% of the samples
    /// in the march, while the walk fell only from 47% to 27%. A march is one ray's serial
    /// chain: DDA, then eight record loads, then the kernel, then the stop test. About 550
    /// cycles each, against ~90 for a packet step, whose eight lanes overlap. The lone lanes
    /// had too few cells left to pay for it.
    ///
    /// And (2026-12-25, AMD EPYC Zen 5, 2 threads, cross-binary, alternating rounds, frame
    /// medians of 7): the DDA moved to the integer registers, so that the step's ~40 DDA
    /// operations would leave the FP scheduler, which a step fills (see below). Each lane's
    /// three boundary distances were held in 64-bit fixed point, scaled by a power of two from
    /// the lane's smallest per-cell distance, and advanced by adding that axis's distance. The
    /// cell id moved by a per-axis stride, with a count of cells left per axis for the exit.
    /// The eight row loads took their addresses straight from those registers. The vector side
    /// kept the sphere test and the stop test, with the exit distance converted back
    /// (`vcvtuqq2ps` and one multiply). The images were the same bit for bit (dense field,
    /// million_spheres). The time doubled: dense field 1M 39.3/45.6 → 77.4/78.5 ms, primary
    /// class 17.9/18.7 → 32.7/38.6 ms, shadow 6.1/6.4 → 13.3/15.3 ms. Its loop spanned 663
    /// instructions with its rare paths, 418 of them scalar and 197 of them stack references;
    /// this walk's loop spans 333 (~176 on the common path). One vector operation does a DDA
    /// step for eight lanes. Done lane by lane, the same work is eight times the instructions,
    /// and most of the lanes' state lives on the stack. The front end then becomes the limit,
    /// not the FP scheduler.
    ///
    /// And (2026-12-23, Intel Xeon, in-process pairs, 1 thread, 10 each): the loop's exit tested
    /// on the lanes a step started with instead of those it leaves, so that the exit branch
    /// does not wait on the step's own sphere test (at the price of one step with no lane per
    /// walk): dense field 1M 1.059, million_spheres 1.062. A step with no busy lane costs about
    /// 35 ns (~90 cycles): a step is bound by its work, not by the mispredicted exit.
    ///
    /// Nor by the latency of its chain (record → kernel → square root → division → stop test):
    /// two cells per step (each lane's current cell and the one after it, the DDA advanced twice
    /// and the stop test made once after both, so that the two chains overlap; timed as a
    /// prototype, 2026-12-23, AMD EPYC, in-process pairs, 1 thread, 11 each) took packet steps
    /// per primary ray 0.68 → 0.36 and the time 1.002× on the dense field 1M, 1.005× on
    /// million_spheres. A step costs its instructions (~180 on the common path: ~50 DDA and
    /// cell id, ~30 row loads and transpose, ~60 sphere kernel, ~25 hit and stop bookkeeping,
    /// ~15 spills), and two cells are twice as many.
    ///
    /// What does shorten it a little: the walk is software-pipelined. Each step first moves the
    /// DDA on and loads the next cells' half rows, then tests the cells whose rows the step
    /// before loaded, so that the sphere test's inputs are in registers when it issues, and the
    /// next rows' loads run under it. (The cell after a walk's last is loaded for nothing; a
    /// lane that steps out of the grid there has its id clamped by `load_half_rows8`.)
    /// `llvm-mca -mcpu=znver3` of the step's common path (176 instructions) gives ~98 cycles a
    /// step with every load in L1, its dispatch stalled on a full FP scheduler in 96% of the
    /// stall cycles: the step's ~165 vector operations wait on its own chain (cell id → rows →
    /// the kernel's square root and division → hit update), and about one step fits in the
    /// scheduler at a time; pipelined, ~90 cycles. Measured 2026-12-24 (AMD EPYC, 2 threads,
    /// in-process pairs of 21, the two forms as separate monomorphized copies of `closest8` and
    /// `occluded8`, the old one exactly the previous code, with whole rows in the shadow walk):
    /// frame 0.974 on the dense field 1M (faster in 14 of 21), 0.971 on the 100k field (15),
    /// 0.989 on million_spheres (12), 0.982 on sphere_cube (14), 0.990 on mirror_hall (11);
    /// shadow class 0.971, 0.932, 1.017, 0.940, 1.001. Against the pipelined closest-hit walk
    /// alone (shadows on half rows in both): dense field 1M 0.981, 0.953, and 0.988 with 1
    /// thread (15 pairs). Images byte-identical on the 24 scenes in `scenes/` (the nine shipped,
    /// the stability scenes and the examples). Small, and within
    /// the noise of any one scene, but below 1 on all five. (A first form switched inside one
    /// function, with both loops in it, had looked better, 0.95–0.98, but that binary's frames
    /// were slower than the plain build's: dense field 1M, three alternating rounds, 66–72 →
    /// 82–88 ms. An in-process switch needs the two forms in separate copies.) A third stage
    /// was slower: the DDA and loads two cells ahead, the sphere test one cell ahead and the hit
    /// update, tie and further spheres of the current cell after them (so that the update's
    /// inputs are ready when it issues, the walk's exit still tested before the next test):
    /// closest-hit walk only, the same pairs, frame 1.043 on the dense field 1M (faster in 1 of
    /// 21), 1.034 on million_spheres, 1.027 on the 100k field; the state carried across steps
    /// (two cells' ids, exits and rows, and the test's roots) costs more than the waits it saves.
    ///
    /// `prefetch`: the walk also asks the cache for the records of each lane's cell after the
    /// next one, guessed as the next cell's neighbour along the ray's main axis
    /// (`main_stride`: one add a step, and eight prefetches), so that a record not in the
    /// caches has two steps to arrive instead of one. For the reflection and shadow walks of
    /// large grids (`SphereGrid::prefetch`): their lanes scatter, and on the dense field 1M
    /// their steps waited on memory. Measured first (2026-12-24, AMD EPYC, 1 thread, cycle
    /// counters, a throwaway build): each packet's closest-hit query run a second time right
    /// after the first, with what it read then in cache, took 0.63 of the first run's cycles
    /// for bounce 1 and 0.58 for deeper bounces on the dense field 1M (32 MB of records),
    /// against 0.81 and 0.65 on the 100k field (3.5 MB) and 0.93 and 0.955 for primary
    /// packets; and a reflection step cost ~1.46× a primary one on the 1M field, ~1.05× on the
    /// 100k field. Then, in-process pairs of 21 (2 threads, separate copies of the queries,
    /// with / without), dense field 1M, frame, bounce 1, bounces 2–5, shadow: this form
    /// 0.964/0.923/0.922/0.982 and again 0.954/0.928/0.905/0.988. Not kept: the cell three
    /// ahead (twice the stride) 0.975/0.942/0.954/0.996; both two and three ahead
    /// 0.981/0.941/0.952/1.027; the exact cell after the next (the DDA's own choice of axis
    /// from the next cell's exit distances, ten operations more a step) 0.994/0.970/0.951/
    /// 1.039; primary walks prefetching too, primary class 1.025 (their lanes share the
    /// records' lines and find them in cache); and the second cell's record (the neighbour of
    /// the origin's cell along the main axis) prefetched when a reflection or shadow ray is
    /// made in shading, long before its walk: frame 1.046 on the dense field 1M (slower in 20
    /// of 21 pairs, every class 1.05), 1.003 on the 100k field; nor at the walk's start, the
    /// guessed second cell prefetched before the first step: 1.001 on the dense field 1M,
    /// 1.004 on the 500,000-sphere field (its record is seldom far: the first step's load
    /// finds it in cache, as the primary walks do theirs). Nor the offsets stored to the stack
    /// and read back as scalars for the prefetches (one store and eight integer loads instead
    /// of seven extracts on the FP ports; volatile reads, or LLVM folds them back into
    /// extracts): 0.997 on the dense field 1M, 0.999 at 500,000 spheres, 0.997 on
    /// million_spheres (2026-12-24, pairs of 21), within the noise; nor that with the second
    /// axis's neighbour prefetched too: 1.011, 1.028, 1.026 (shadow class 1.08). Nor a done
    /// lane's cell id held at its last cell (one blend a step), so that the lanes a walk still
    /// carries load a record already in cache instead of walking on past their hits (57% of a
    /// reflection step's lanes are done): every walk, frame 0.994 on the dense field 1M
    /// (bounce 1 0.965, primary 1.012), 1.008 at 500,000 spheres, 1.009 on million_spheres,
    /// 1.010 on the 100k field; the prefetching walks only, 0.999 and 1.005. Where the
    /// records fit in the
    /// caches the prefetch only costs (see `GridRule::prefetch_min_bytes`).
    #[inline(always)]
    fn walk(
        &self,
        p: &RayPacket8,
        pre: &SphereRay8,
        tmax: F8,
        prefetch: bool,
        mut visit: impl FnMut(Mask8, F8, simd::U8, Half8) -> Mask8,
    ) {
        let (mut dda, enters) = self.dda_start(p.origin, p.dir, pre.inv_dir, tmax);
        let mut lanes = simd::and(p.active, enters);
        if simd::none(lanes) {
            return;
        }
        let rows = self.rows();
        let (mut exit, mut t_exit, mut ids) = self.dda_cell(&dda);
        let mut half = simd::load_half_rows8::<0>(rows, ids);
        let stride = if prefetch {
            self.main_stride(&dda)
        } else {
            simd::u_splat(0)
        };
        loop {
            // The next cells and their records first, then this step's test (see the end of
            // this function's doc).
            // (`load_half_rows8` clamps the ids of lanes that step out of the grid here.)
            let out = self.dda_advance(&mut dda, &exit);
            let (exit_next, t_exit_next, ids_next) = self.dda_cell(&dda);
            let half_next = simd::load_half_rows8::<0>(rows, ids_next);
            if prefetch {
                simd::prefetch_rows8(rows, ids_next + stride);
            }
            lanes = visit(lanes, t_exit, ids, half);
            // Leaving the grid. A lane whose segment ends in this cell, `tmax ≤ (1 − STOP_SLACK)
            // · t_exit`, is already dropped by `visit`: `occluded8`'s visitor makes that very
            // test, and `closest8`'s drops a lane whose hit lies before that bound, where the
            // hit (which only shortens) is at most the `tmax` passed in. (With the slack: the
            // exit distance's rounding must not drop a lane whose segment reaches the next
            // cell.)
            lanes = simd::and_not(lanes, out);
            if simd::none(lanes) {
                return;
            }
            (exit, t_exit, ids, half) = (exit_next, t_exit_next, ids_next, half_next);
        }
    }

    /// Each lane's step in cell id along its ray's main axis (the one its direction has the
    /// largest component on): `ids + stride` is the cell after `ids` when the ray crosses that
    /// axis's face next, for `walk`'s prefetch (wrapping: a negative step is the two's
    /// complement).
    #[inline(always)]
    fn main_stride(&self, dda: &Dda) -> simd::U8 {
        let [ax, ay, az] = dda.inv.map(|i| i.abs());
        // The largest component has the smallest reciprocal.
        let on_x = simd::and(simd::le(ax, ay), simd::le(ax, az));
        let on_y = simd::and_not(simd::le(ay, az), on_x);
        let nx = self.dims[0] as f32;
        let nxy = (self.dims[0] * self.dims[1]) as f32;
        let stride = simd::select(
            on_x,
            dda.step[0],
            simd::select(
                on_y,
                dda.step[1] * simd::splat(nx),
                dda.step[2] * simd::splat(nxy),
            ),
        );
        wide::bytemuck::cast::<wide::i32x8, simd::U8>(stride.round_int())
    }

    /// Each lane's DDA state where its ray enters the grid (clipped to `(0, tmax)`), and the
    /// lanes whose ray enters at all. `inv`: the direction's safe reciprocals
    /// (`simd::safe_rcp`), taken from the packet's `SphereRay8`, which holds them already.
    ///
    /// (They were formed again here, three divisions a walk. Taken from `SphereRay8`, measured
    /// 2026-12-24 (AMD EPYC, 2 threads, in-process pairs of 21, the two forms as separate
    /// copies of `closest8` and `occluded8`, medians of the pair ratios, new / old), frame:
    /// dense field 1M 0.985 and 1.016 (0.980 with 1 thread, 15 pairs), million_spheres 0.979
    /// and 0.981 (primary class 0.976, 0.965), the 100k field 0.992, sphere_cube 0.982.)
    #[inline(always)]
    fn dda_start(&self, o: Vec3x8, d: Vec3x8, inv: Vec3x8, tmax: F8) -> (Dda, Mask8) {
        let slab = crate::geometry::aabb::SlabRay8 {
            origin: o,
            inv_dir: inv,
        };
        let (t0, enters) = crate::geometry::aabb::slab8(&slab, &self.bounds, tmax);
        let b = &self.bounds;
        let axis = |o: F8, d: F8, inv: F8, k: usize| {
            let entry = o + d * t0;
            let i = ((entry - simd::splat(b.min[k])) * simd::splat(self.inv_cell[k]))
                .floor()
                .max(simd::splat(0.0))
                .min(simd::splat((self.dims[k] - 1) as f32));
            // The direction's sign from the reciprocal, which `safe_rcp` gives the sign of a ±0
            // component: a −0 component then steps down and its boundary distance is +huge,
            // never the nearest (deciding by `d ≥ 0` walked such rays along the wrong axis).
            let up = simd::gt(inv, simd::splat(0.0));
            let step = simd::select(up, simd::splat(1.0), simd::splat(-1.0));
            // The next boundary's offset from the cell's index: +1 going up, 0 going down.
            let ahead = simd::select(up, simd::splat(1.0), simd::splat(0.0));
            // The index a lane reaches when it steps out of the grid along this axis: it starts
            // within `[0, dims − 1]` and moves by `step` only.
            let outside = simd::select(up, simd::splat(self.dims[k] as f32), simd::splat(-1.0));
            (i, step, ahead, outside)
        };
        let ax = [
            axis(o.x, d.x, inv.x, 0),
            axis(o.y, d.y, inv.y, 1),
            axis(o.z, d.z, inv.z, 2),
        ];
        let dda = Dda {
            index: ax.map(|a| a.0),
            step: ax.map(|a| a.1),
            ahead: ax.map(|a| a.2),
            outside: ax.map(|a| a.3),
            origin: [o.x, o.y, o.z],
            inv: [inv.x, inv.y, inv.z],
        };
        (dda, enters)
    }

    /// (Measured and not kept, 2026-12-23, Intel Xeon, in-process pairs, 1 thread, 15 each: the
    /// walk's state held as `index + ahead` per axis, with the cell id less one per-lane offset
    /// and the exit index moved by `ahead`, which drops three adds and two live vectors a step
    /// and gives the same values: dense field 1M 1.004, million_spheres 1.007. Nor, 2026-12-24,
    /// AMD EPYC, in-process pairs of 21, 2 threads, the two forms as separate copies of the
    /// queries: the cell id kept as an integer beside the indices and moved by a per-axis
    /// stride at each step, two blends and an add instead of this recomputation's two
    /// multiplies, two adds and a conversion, which also takes the loads' addresses off the
    /// float chain: dense field 1M 0.979, million_spheres 1.011, dense_field_100k 1.007.)
    ///
    /// The lanes' current cells: each axis's exit distance, the nearest of them, the cell ids.
    #[inline(always)]
    fn dda_cell(&self, dda: &Dda) -> ([F8; 3], F8, simd::U8) {
        // Recomputed from the index every step (no accumulated drift).
        let exit: [F8; 3] = std::array::from_fn(|k| {
            ((dda.index[k] + dda.ahead[k]) * simd::splat(self.cell[k])
                + simd::splat(self.bounds.min[k])
                - dda.origin[k])
                * dda.inv[k]
        });
        let t_exit = simd::fast_min(simd::fast_min(exit[0], exit[1]), exit[2]);
        let nx = simd::splat(self.dims[0] as f32);
        let nxy = simd::splat((self.dims[0] * self.dims[1]) as f32);
        let id = dda.index[0] + nx * dda.index[1] + nxy * dda.index[2];
        (exit, t_exit, simd::f_to_u(id))
    }

    /// Steps every lane into its next cell, along the axis whose boundary comes first (x before
    /// y before z on ties); returns the lanes that thereby leave the grid.
    ///
    /// A lane leaves when one axis's index reaches `Dda::outside`, one comparison per axis,
    /// and the walk no longer makes the segment-end test that its visitors make (see `walk`):
    /// about eight instructions fewer per step (six in the exit test, two in the end test).
    /// Measured against the previous build (2026-12-21), frame medians of 5, alternating
    /// rounds, medians of the rounds: dense field 1M, 1 thread, five rounds, 413.2 → 407.7 ms;
    /// 2 threads, four rounds, 207.2 → 202.3 ms; million_spheres, 2 threads, four rounds,
    /// 133.1 → 130.0 ms (shadow class 18.0–22.9 → 17.9–19.1 ms); dense_field_100k, three
    /// rounds, 172.6 → 170.2 ms; sphere_cube, three rounds, 154.4 → 137.0 ms. Faster in 12 of
    /// 19 rounds and in every median, each by less than the machine's noise; images
    /// byte-identical on all four scenes.
    ///
    /// (Prefetching the record of that next cell while the current cell's spheres are tested
    /// measured slower: dense field 1M, 2 threads, three alternating rounds, frame median
    /// 127–137 → 155–171 ms. The loads themselves moved a step ahead, as `walk` now makes them,
    /// were a little faster: see there.)
    #[inline(always)]
    fn dda_advance(&self, dda: &mut Dda, exit: &[F8; 3]) -> Mask8 {
        let sx = simd::and(simd::le(exit[0], exit[1]), simd::le(exit[0], exit[2]));
        let sy = simd::and_not(simd::le(exit[1], exit[2]), sx);
        let sz = simd::and_not(simd::and_not(simd::mask_all(), sx), sy);
        let mut out = simd::mask_none();
        for (k, m) in [sx, sy, sz].into_iter().enumerate() {
            let i = simd::select(m, dda.index[k] + dda.step[k], dda.index[k]);
            dda.index[k] = i;
            // One comparison per axis: an index leaves `[0, dims − 1]` only by stepping onto
            // `outside` (the two-sided range test it replaces cost five instructions more per
            // step).
            out = simd::or(out, simd::eq(i, dda.outside[k]));
        }
        out
    }

    /// The rays whose origin lies within `safe_radius` (see `accepts`), as a lane mask.
    #[inline]
    fn near_lanes(&self, p: &RayPacket8) -> Mask8 {
        let lim = simd::splat(self.safe_radius);
        let o = p.origin;
        // `|o| < lim` is false for a NaN origin, which therefore takes the BVH too.
        simd::and(
            p.active,
            simd::and(
                simd::and(simd::lt(o.x.abs(), lim), simd::lt(o.y.abs(), lim)),
                simd::lt(o.z.abs(), lim),
            ),
        )
    }

    /// The `rest` spheres' closest hits for the packet (the part of `closest8` beside the walk),
    /// with their records; each closer candidate put to the box check when `CHECKED`. Unchecked
    /// (before `closest8`'s walk) it leaves the grounds to `closest8_grounds_reached`, after the
    /// walk; the checked re-walk of `closest8_recheck` tests them all here.
    ///
    /// Measured and not kept (2026-12-21): skipping a `rest` sphere that every active lane
    /// moves away from (here and in `occluded8_rest`). Exact by a padded test: `b = −f·d < 0`
    /// as the kernel evaluates it, and `f·f > r²·(1 + 2⁻²⁰)`, which make both roots ≤ 0 in
    /// either formula. The dense field's ground sphere is behind every shadow ray (the light is
    /// above), and the kernel takes its f64 `c` there (`c` cancels near the surface). Images
    /// byte-identical, but no faster: dense field 1M, 2 threads, five alternating rounds, frame
    /// medians of 5: 216.2/206.7/200.2/222.2/212.5 → 207.3/204.1/214.0/204.3/205.5 ms, shadow
    /// class median 27.2 → 26.6 ms; 1 thread, five rounds: shadow class median 52.6 → 52.3 ms,
    /// bounce 2 35.5 → 38.1 ms (there the packets mix directions and the check rarely pays).
    /// The profile had put the ground sphere's f64 path at ~0.3% of the frame. (Measured again
    /// in in-process pairs on 2026-12-23, the skip pays for shadow rays and a ground: kept in
    /// `occluded8_rest`, see there.)
    ///
    /// Measured and not kept (2026-12-24, AMD EPYC, 2 threads, in-process pairs of 21, new /
    /// old): each non-ground `rest` sphere tested only on the lanes whose ray enters its box by
    /// `reach(hit.t)` (`admits8`, as `closest8_grounds_reached` gates a ground; here and in
    /// `occluded8_rest` at `tmax`), and skipped when none does. Exact, images byte-identical,
    /// but no faster: 20 spheres of r = 5 beside a grid of 50,000 of r = 0.1, frame 1.005; 8 of
    /// them 1.011; sphere_cube (3) 1.013; dense field 1M (its ground only, in the shadow test)
    /// 1.005. The kernel's own early exit (no lane's line meets the sphere) already ends most
    /// of these tests about as soon.
    #[inline]
    fn closest8_rest<const CHECKED: bool>(
        &self,
        p: &RayPacket8,
        pre: &SphereRay8,
        s: &Spheres,
        formula: SphereFormula,
        hit: &mut Hit8,
        rec: &mut SphereRecord8,
    ) {
        // The checked walk (`closest8_recheck`) takes the grounds in order with the others.
        let spheres = if CHECKED {
            &self.rest
        } else {
            &self.rest_others
        };
        for &i in spheres {
            rest_sphere8::<CHECKED>(p, pre, s, i as usize, formula, hit, rec);
        }
    }

    /// The grounds' closest hits after `closest8`'s walk, with their records, on the lanes whose
    /// ray enters the ground's box by `reach(hit.t)` (`admits8` at the walk's hit: no other lane
    /// can have a candidate there that counts, see `closest8`).
    ///
    /// Why after the walk: a packet whose lanes all hit the field before the ground's box, or
    /// miss the box (the sky), then skips the ground's test, which takes the f64 form of `c`
    /// near its surface (every ray of the dense field is within its cancellation range:
    /// `|c| < NORM_CANCELLATION · f·f`). Under the dense field the walk leaves the grid's box
    /// before it meets the ground, so it takes no more steps without the ground's bound.
    /// Measured (2026-12-23, AMD EPYC, in-process pairs, medians of the pair ratios, new / the
    /// ground first): dense field 1M, 2 threads, 21 pairs each, frame 0.959, 0.956, 0.977,
    /// 0.984, 0.996, 0.992 (1 thread, 15 pairs: 0.981, 13 of 15 faster), primary class 0.96–0.99,
    /// bounce 1 0.96–0.99; dense_field_100k 0.976 (16 of 21) and 0.996 (9 of 15);
    /// million_spheres (no `rest` sphere) 1.002. Every `rest` sphere tested after the walk cost
    /// where they are not grounds, since their hits no longer end the walks early: 20 spheres of
    /// r = 5 among 50,000 of r = 0.1 (all 20 beside the grid), frame 1.069, bounce 1 1.237; 8
    /// of them, 1.016.
    #[inline]
    fn closest8_grounds_reached(
        &self,
        p: &RayPacket8,
        pre: &SphereRay8,
        s: &Spheres,
        formula: SphereFormula,
        hit: &mut Hit8,
        rec: &mut SphereRecord8,
    ) {
        for (&i, b) in self.rest_grounds.iter().zip(&self.rest_ground_boxes) {
            let i = i as usize;
            let reach = simd::and(p.active, sphere::admits8_box(p.origin, pre, b, hit.t));
            if simd::none(reach) {
                continue;
            }
            let q = RayPacket8 {
                active: reach,
                ..*p
            };
            rest_sphere8::<false>(&q, pre, s, i, formula, hit, rec);
        }
    }

    /// The packet's active lanes that a `rest` sphere blocks (the part of `occluded8` beside
    /// the walk).
    ///
    /// A ground (`ground_radius`) that every active lane leaves (`leave_their_spheres`: the
    /// packet's shadow rays start above it and head up to a light above it) is skipped: its
    /// test, which takes the f64 form of `c` for every lane near its surface, cannot block them.
    /// Measured (2026-12-23, AMD EPYC, 2 threads, in-process pairs, shadow class time from
    /// instrumented frames, new / without): dense field 1M 0.950, 0.946 and 0.948 (frame 0.996,
    /// 0.985, 0.995), dense_field_100k 0.948. Asked of every `rest` sphere it cost where none is
    /// a ground and few packets leave one: 50,000 small spheres with 8 large ones beside the
    /// grid, shadow class 1.033, frame 1.042; sphere_cube (3) 1.012; asked only of a ground,
    /// 0.994 and 0.999 there. (In 2026-12-21's cross-binary rounds the same skip, of every
    /// `rest` sphere, had looked no faster: see `closest8_rest`.) For reflection rays in
    /// `closest8_rest`, whose packets mix rays going up and down, it measured 1.000 / 0.994
    /// (bounce 1) and 1.013 / 1.001 (deeper) on the two dense fields: not kept.
    #[inline]
    fn occluded8_rest(
        &self,
        p: &RayPacket8,
        pre: &SphereRay8,
        s: &Spheres,
        formula: SphereFormula,
    ) -> Mask8 {
        // The others first, then the grounds: the blocked lanes are the union either way.
        let mut blocked = simd::mask_none();
        let others = self.rest_others.iter().map(|&i| (i as usize, false));
        let grounds = self.rest_grounds.iter().map(|&i| (i as usize, true));
        for (i, ground) in others.chain(grounds) {
            let q = RayPacket8 {
                active: simd::and_not(p.active, blocked),
                ..*p
            };
            let (c, r) = (Vec3x8::splat(s.center(i)), s.r[i]);
            if ground && leave_their_spheres(&q, q.active, c, simd::splat(r)) {
                continue;
            }
            blocked = simd::or(blocked, sphere::occluded8_pre(&q, pre, s, i, formula));
        }
        blocked
    }
}

/// Whether `rest` sphere `i` is a ground: larger than the grid's box (`ground_radius`, see
/// there).
fn is_ground(s: &Spheres, i: usize, ground_radius: f32) -> bool {
    s.r[i] > ground_radius
}

/// Sphere `i`'s (a `rest` sphere's) closest hit for the packet's active lanes, and its record on
/// the lanes it wins; each closer candidate put to the box check when `CHECKED`.
#[inline(always)]
fn rest_sphere8<const CHECKED: bool>(
    p: &RayPacket8,
    pre: &SphereRay8,
    s: &Spheres,
    i: usize,
    formula: SphereFormula,
    hit: &mut Hit8,
    rec: &mut SphereRecord8,
) {
    sphere::intersect8_pre_checked::<CHECKED>(p, pre, s, i, formula, hit);
    let won = simd::and(p.active, simd::u_eq(hit.prim, simd::u_splat(i as u32)));
    if simd::any(won) {
        let c = Vec3x8::splat(s.center(i));
        rec.set(won, c, simd::splat(s.r[i]), simd::u_splat(s.material[i]));
    }
}

/// Cells per block of `sort_by_cell`'s prefix pass and of the overflow gather.
const SORT_BLOCK: usize = 1 << 14;

/// The cell entries of `SphereGrid::build`, sorted by cell: `start` (`cells + 1` offsets into
/// `items`), `items` (sphere indices, increasing within a cell), `more_start` (where each cell's
/// second and later spheres start in the overflow arrays) and the entry count.
type CellEntries = (Vec<u32>, Vec<u32>, Vec<u32>, usize);

/// A pointer that threads may share to write disjoint elements of one array.
struct SharedOut(*mut u32);
// SAFETY: only used by `sort_by_cell`, whose threads write disjoint elements.
unsafe impl Sync for SharedOut {}

/// Counting sort of the spheres `small` (in increasing index order) into the cells their spans
/// (`lo..=hi` per axis) cover (the caller has bounded their entries). In parallel over chunks
/// of spheres: each chunk counts its entries per cell into its own array; a prefix over cells
/// (and within a cell over the chunks, in chunk order) turns the counts into each chunk's write
/// offsets; each chunk then fills its entries.
/// Chunks are consecutive runs of `small`, so a cell's spheres come out in increasing index
/// whatever the chunk count, as the serial count-and-fill made them.
///
/// Why: the serial count and fill were most of the grid build. Measured, dense field 1M, 2
/// threads, alternating with the serial version in one binary: this sort 47.1 → 29.4 ms and
/// 39.9 → 32.7 ms (medians of 3 and 4 rounds, two sessions); the whole grid build against the
/// parent commit, 3 alternating rounds each in two sessions: 74.1/91.1/83.2 → 57.6/66.7/66.7 ms
/// and 88.8/61.1/63.4 → 67.8/55.3/53.9 ms; dense field 100k 8.6/12.7/9.2 → 6.7/6.9/5.6 ms;
/// million_spheres 85.6/97.4/71.8 → 112.7/73.3/76.1 ms (noise; median 85.6 → 76.1). Costs a
/// count array of 4 bytes per cell per thread while it runs.
fn sort_by_cell(small: &[u32], spans: &[([u32; 3], [u32; 3])], dims: [u32; 3]) -> CellEntries {
    let cells = (dims[0] * dims[1] * dims[2]) as usize;
    let id = |x: u32, y: u32, z: u32| (x + dims[0] * (y + dims[1] * z)) as usize;
    // One chunk per thread: each costs a count array of 4 bytes per cell.
    let per = small
        .len()
        .div_ceil(rayon::current_num_threads().clamp(1, 8))
        .max(1);
    let mut counts: Vec<(Vec<u32>, usize)> = spans
        .par_chunks(per)
        .map(|chunk| {
            let mut count = vec![0u32; cells];
            let mut entries = 0usize;
            for (lo, hi) in chunk {
                for z in lo[2]..=hi[2] {
                    for y in lo[1]..=hi[1] {
                        for x in lo[0]..=hi[0] {
                            count[id(x, y, z)] += 1;
                            entries += 1;
                        }
                    }
                }
            }
            (count, entries)
        })
        .collect();
    let entries: usize = counts.iter().map(|c| c.1).sum();
    // The prefix in blocks of cells: each block's totals (entries, and entries beyond a cell's
    // first), a scan of those for each block's base, then each block's prefix from its base.
    let block_totals: Vec<(u32, u32)> = (0..cells.div_ceil(SORT_BLOCK))
        .into_par_iter()
        .map(|b| {
            let (mut all, mut more) = (0u32, 0u32);
            for c in b * SORT_BLOCK..((b + 1) * SORT_BLOCK).min(cells) {
                let k: u32 = counts.iter().map(|(count, _)| count[c]).sum();
                all += k;
                more += k.saturating_sub(1);
            }
            (all, more)
        })
        .collect();
    let bases: Vec<(u32, u32)> = block_totals
        .iter()
        .scan((0u32, 0u32), |acc, &(all, more)| {
            let base = *acc;
            *acc = (acc.0 + all, acc.1 + more);
            Some(base)
        })
        .collect();
    let mut start = vec![0u32; cells];
    let mut more_start = vec![0u32; cells];
    // Block `b`'s slice of every chunk's counts, which the prefix overwrites with offsets.
    let mut offsets: Vec<Vec<&mut [u32]>> = (0..bases.len()).map(|_| Vec::new()).collect();
    for (count, _) in counts.iter_mut() {
        for (b, block) in count.chunks_mut(SORT_BLOCK).enumerate() {
            offsets[b].push(block);
        }
    }
    offsets
        .par_iter_mut()
        .zip(start.par_chunks_mut(SORT_BLOCK))
        .zip(more_start.par_chunks_mut(SORT_BLOCK))
        .zip(bases.par_iter())
        .for_each(|(((offsets, start), more_start), &(mut acc, mut more))| {
            for c in 0..start.len() {
                start[c] = acc;
                more_start[c] = more;
                let first = acc;
                for chunk in offsets.iter_mut() {
                    let k = chunk[c];
                    chunk[c] = acc;
                    acc += k;
                }
                more += (acc - first).saturating_sub(1);
            }
        });
    drop(offsets);
    start.push(entries as u32);
    let mut items = vec![0u32; entries];
    let out = SharedOut(items.as_mut_ptr());
    let out = &out;
    small
        .par_chunks(per)
        .zip(spans.par_chunks(per))
        .zip(counts.par_iter_mut())
        .for_each(|((ids, chunk), (fill, _))| {
            for (&i, (lo, hi)) in ids.iter().zip(chunk) {
                for z in lo[2]..=hi[2] {
                    for y in lo[1]..=hi[1] {
                        for x in lo[0]..=hi[0] {
                            let c = id(x, y, z);
                            // SAFETY: `fill[c]` runs over this chunk's own offsets of cell `c`
                            // (disjoint from every other chunk's and cell's, all below
                            // `entries`), and `items` outlives the loop.
                            unsafe { *out.0.add(fill[c] as usize) = i };
                            fill[c] += 1;
                        }
                    }
                }
            }
        });
    (start, items, more_start, entries)
}

/// Eight lanes' DDA state: per axis the cell index (as `f32`, exact below 2²⁴), the step (±1),
/// the next boundary's offset from the index (1 going up, 0 going down) and the first index
/// outside the grid in the step's direction (`dims` going up, −1 going down); the rays'
/// origins and reciprocal directions, from which the boundary distances are formed.
#[derive(Clone, Copy)]
struct Dda {
    index: [F8; 3],
    step: [F8; 3],
    ahead: [F8; 3],
    outside: [F8; 3],
    origin: [F8; 3],
    inv: [F8; 3],
}

/// `GridRule::min_efficiency`'s measure: occupied fraction of `cells` over entries per occupied
/// cell (0 for a grid without entries).
fn grid_efficiency(cells: usize, occupied: usize, entries: usize) -> f64 {
    if entries == 0 {
        return 0.0;
    }
    (occupied as f64 / cells as f64) / (entries as f64 / occupied as f64)
}

/// The cell count along axis `k` (extent `ext` from `min`) near `d0`: the one in `[0.6·d0,
/// 1.4·d0]` that minimizes the mean number of cells a sampled sphere spans along the axis,
/// weighted by `√(d0/d)` so that coarser cells must earn their extra tests. For spheres on a
/// lattice (SCENE.md's field: one sphere per cell, none crossing its cell) the lattice's count
/// spans one cell per sphere and wins; for a random field the optimum is a cell about a
/// sphere's diameter.
fn axis_dims(s: &Spheres, sample: &[u32], k: usize, min: f32, ext: f64, d0: u32) -> u32 {
    let (lo, hi) = (
        ((d0 as f64 * 0.6) as u32).max(1),
        ((d0 as f64 * 1.4).ceil() as u32).min(2048),
    );
    let coord = |i: usize| match k {
        0 => s.cx[i],
        1 => s.cy[i],
        _ => s.cz[i],
    };
    // Each sampled sphere's extent along the axis from `min`, formed once: the candidates'
    // costs then run over two dense arrays (they gathered the sample from the scene's arrays
    // for every candidate: ~800 candidates × 4096 spheres per axis on million_spheres). The
    // same expressions, so the same counts (the shipped scenes' grids unchanged); the whole
    // grid build, 2 threads, five alternating runs, medians: million_spheres 158.5 → 97.7 ms,
    // dense field 1M 107.0 → 100.1 ms.
    let (below, above): (Vec<f64>, Vec<f64>) = sample
        .iter()
        .map(|&i| {
            let (c, r) = (coord(i as usize) as f64, s.r[i as usize] as f64);
            (c - r - min as f64, c + r - min as f64)
        })
        .unzip();
    let cost = |d: u32| {
        let scale = d as f64 / ext;
        let last = d as f64 - 1.0;
        // Four partial sums (so that the loop vectorizes); each span is a small integer, so
        // the sum is exact and the same in any order.
        let mut sums = [0.0f64; 4];
        let (b4, a4) = (below.chunks_exact(4), above.chunks_exact(4));
        let tail = b4.remainder().iter().zip(a4.remainder());
        let span = |b: f64, a: f64| {
            let first = (b * scale).floor().max(0.0);
            let end = (a * scale).floor().min(last);
            (end - first).max(0.0) + 1.0
        };
        for (b, a) in b4.zip(a4) {
            for j in 0..4 {
                sums[j] += span(b[j], a[j]);
            }
        }
        let spans = sums.iter().sum::<f64>() + tail.map(|(&b, &a)| span(b, a)).sum::<f64>();
        spans / sample.len().max(1) as f64 * (d0 as f64 / d as f64).sqrt()
    };
    // The lowest cost, the smallest count on a tie (deterministic whatever the threads).
    let best = (lo..=hi.max(lo))
        .into_par_iter()
        .map(|d| (cost(d), d))
        .reduce(
            || (f64::INFINITY, d0),
            |a, b| {
                if b.0 < a.0 || (b.0 == a.0 && b.1 < a.1) {
                    b
                } else {
                    a
                }
            },
        );
    best.1
}
