//! The packet renderer (the product): per-tile wavefront with 8-wide packets.
//!
//! A rayon task owns a band of `TILE` rows and walks its `TILE`×`TILE` tiles. For each tile:
//! primary rays go out in 4×2-pixel packets → closest hit → 8-wide shading, where each diffuse
//! lane queues one shadow ray per light with N·L > 0 (`wave::ShadowQueue`; the wave's shadow
//! rays are traced together in dense packets once the wave is shaded, and only then is the
//! diffuse radiance written), and mirror lanes push their reflection ray (offset origin,
//! direction, colour weight, pixel) onto the next wave's queue. The queue is
//! appended in lane order, packet after packet, so it is already compacted *stably*; it is read
//! back as full 8-lane packets plus one masked tail. Then: swap → trace → shade → push, until the
//! wave is empty or `max_depth` is reached; in the tile while its waves are large, and in the
//! band (all its tiles' small deep waves together) after the tiles (`MIN_TILE_WAVE`). Every
//! pixel receives exactly one contribution, so the image is bit-identical for any thread count
//! and any wave grouping.

use super::camera::{CENTER, CameraBasis, sample_offset};
use super::stats::Stats;
use super::wave::{ShadowQueue, WaveQueue};
use super::{Framebuffer, TILE};
use crate::accel::Accel;
use crate::geometry::{Hit8, RayPacket8, SphereRecord8, offset};
use crate::scene::{MaterialKind, prim_id};
use crate::simd::{self, F8, LANES, Mask8, Vec3x8};
use rayon::prelude::*;

/// Primary packet footprint: 4 columns × 2 rows. Measured against it (2 threads, three
/// alternating rounds, frame medians of five, 2026-12-18): 8×1 slower on the dense field 1M
/// (69.1/69.3/69.5 → 72.0/71.9/71.9 ms; grid steps per primary ray 0.68 → 0.78) and the 100k
/// field (56.4/57.9/57.1 → 59.5/59.8/59.6), the same on million_spheres; 2×4 a little faster on
/// the dense field 1M (→ 68.3/67.9/68.6 ms, steps 0.68 → 0.66) and the 100k field (→
/// 56.3/56.5/56.7) but slower on million_spheres, whose camera looks at the horizon
/// (38.8/39.9/40.0 → 41.4/40.8/42.4 ms, primary class 23.4 → 24.8 ms). Not changed. Measured
/// again with the grid walk of 2026-12-25 (AMD EPYC, 2 threads, cross-binary, three alternating
/// rounds, primary class medians of 7 frames, 4×2 → 2×4): dense field 1M 16.5/15.7/17.8 →
/// 20.2/17.1/17.0 ms (steps per ray 0.68 → 0.66), million_spheres 18.7/18.1/19.6 →
/// 18.1/19.7/19.5, the 100k field 15.5/14.7/18.7 → 15.6/18.4/18.6: no gain within the noise.
///
/// A wavefront starts as one `TILE`×`TILE` tile (see `MIN_TILE_WAVE` for the deeper waves). Wider
/// tiles (16 rows × 64 or 256 columns) fill the deep waves' packets better (dense_field_100k at
/// 256: bounce 5 occupancy 28% → 86%, shadow 89% → 99%) but make them less coherent (bounce 2
/// nodes per ray 9.96 → 10.20), and the waves' time moved by about 1 ms of a 75 ms frame
/// (640×360, 1 thread), within the machine's noise; kept 16. (Measured before the grid existed.)
const PACKET_W: usize = 4;
const PACKET_H: usize = 2;

/// A tile's second and deeper reflection waves are traced in the tile while they hold at least
/// this many rays (eight full packets); a smaller one joins the band's queue of its depth, and
/// the band's queues are traced once all its tiles are done (`Ctx::trace_band`), where a tile's
/// few deep rays would have left most lanes empty. The first reflection wave always stays in
/// its tile: it starts where the tile's primary rays ended, whose cell records are then still
/// in cache.
///
/// Measured 2026-12-23 (AMD EPYC, 2 threads unless said; in-process pairs, the variants
/// alternating frame by frame, medians of the pair ratios, 15 pairs each; against every wave
/// in its tile): dense field 1M 0.982/0.987 (0.987 with 1 thread), dense_field_100k 0.978,
/// million_spheres 0.994, sphere_cube 1.001, mirror_hall 0.999/1.000, a camera inside a box of
/// 250,000 spheres 0.996. On the dense field 1M the deep waves' packets fill (occupancy bounce 3
/// 79% → 99.7%, bounce 5 38% → 98.4%; shadow 88% → 96%) and their rays ran at 16–17 Mrays/s
/// instead of 8–14 (measured with the first form below). Against 64: 32 rays 1.007 and 128 rays 1.003 (dense field 1M). Measured
/// and not kept: every wave after the first in the band (a fixed depth, not a size): dense
/// field 1M 0.984–0.996, million_spheres 0.990–0.993, but mirror_hall 1.050, whose tiles'
/// deep waves are full (~110 rays each) and lose their cache locality in the band; the band's
/// first wave too, dense field 1M 1.014–1.047; the first wave by size as the deeper ones,
/// dense field 1M 0.990–0.996.
const MIN_TILE_WAVE: usize = 64;

/// Per-worker buffers, allocated once per rayon job and reused for every tile.
struct Buffers {
    current: WaveQueue,
    next: WaveQueue,
    /// Scratch for `WaveQueue::sort_by_octant`.
    scratch: WaveQueue,
    /// The current wave's shadow rays.
    shadows: ShadowQueue,
    /// The band's rays left by its tiles' waves, per depth (see `MIN_TILE_WAVE`), gathered
    /// tile after tile.
    deferred: Vec<WaveQueue>,
    /// One sample of a band when `samples` > 1 (empty otherwise).
    sample: Vec<[f32; 3]>,
}

impl Buffers {
    fn new() -> Self {
        Buffers {
            current: WaveQueue::with_capacity(TILE * TILE),
            next: WaveQueue::with_capacity(TILE * TILE),
            scratch: WaveQueue::with_capacity(TILE * TILE),
            shadows: ShadowQueue::with_capacity(TILE * TILE),
            deferred: Vec::new(),
            sample: Vec::new(),
        }
    }
}

struct Ctx<'a> {
    accel: &'a Accel,
    cam: CameraBasis<f32>,
    width: usize,
    height: usize,
    /// Time each wave and the shadow queries (for `bench`; off in a plain render).
    timing: bool,
    /// The scene's materials as one-vector tables, when there are at most 8 of them.
    materials8: Option<MaterialTable8>,
    /// The scene's planes likewise.
    planes8: Option<PlaneTable8>,
    /// One light: the shadow queue holds no records (`ShadowQueue::push_direct`).
    direct_shadows: bool,
    /// The background is black (+0 in every channel): a missed lane writes nothing where its
    /// weight is finite, leaving the band's zero (`weight · 0` is +0 for a weight ≥ 0); a
    /// packet with a non-finite weight on a missed lane writes its misses (NaN there) as any
    /// background. The dense field's sky is black, and most of its reflection rays end there.
    /// Measured 2026-12-24 (AMD EPYC, 2 threads, in-process pairs of 21, both forms in one
    /// build, medians of the pair ratios, new / every miss written), frame: dense field 1M
    /// 0.973 and 0.975 (bounce 1 0.980 and 0.961, bounces 2–5 0.961 and 0.943), the 100k field
    /// 0.980; million_spheres 1.004 and sphere_cube 1.000, whose skies are not black (unchanged).
    black_background: bool,
}

/// The lanes whose three components are all finite (below +∞, and not NaN).
#[inline(always)]
fn finite_lanes(v: &Vec3x8) -> Mask8 {
    let inf = simd::splat(f32::INFINITY);
    simd::and(
        simd::and(simd::lt(v.x, inf), simd::lt(v.y, inf)),
        simd::lt(v.z, inf),
    )
}

/// A scene's planes (at most 8) as lookup tables of one vector per word, as `MaterialTable8`:
/// the normal, `|d|` (the offset's scale) and the material of each plane lane by one permute
/// per word, instead of five loads and stores per plane lane. Measured (2026-12-23, AMD EPYC,
/// 2 threads, in-process pairs, medians of the pair ratios, new / the per-lane loads, frame):
/// mirror_hall (3 planes) 0.859 (15 of 15 faster); sphere_cube (1) 0.959 (17 of 21; primary
/// class 0.924, 21 of 21); million_spheres (1) 0.964 and 0.987 (21 pairs each); the dense
/// field (none) 0.996. Images byte-identical on the shipped scenes.
struct PlaneTable8 {
    normal: [F8; 3],
    scale: F8,
    /// The material indices, as the bits of the lanes.
    material: F8,
}

impl PlaneTable8 {
    fn new(pl: &crate::scene::Planes) -> Option<PlaneTable8> {
        if pl.len() > LANES {
            return None;
        }
        let word =
            |v: &[f32]| simd::from_array(std::array::from_fn(|i| v.get(i).map_or(0.0, |x| *x)));
        let d: Vec<f32> = pl.d.iter().map(|d| d.abs()).collect();
        let material: Vec<f32> = pl.material.iter().map(|&m| f32::from_bits(m)).collect();
        Some(PlaneTable8 {
            normal: [word(&pl.nx), word(&pl.ny), word(&pl.nz)],
            scale: word(&d),
            material: word(&material),
        })
    }
}

/// A scene's materials (at most 8) as lookup tables of one vector per word, lane `i` holding
/// material `i`'s: a packet's colours and mirror flags are then one permute per word
/// (`simd::lookup8`), not a load per lane and word from the material list, whose stores into
/// per-lane arrays and reloads as vectors the profile had at a sixth of `shade8`'s samples.
/// Measured (2026-12-23, AMD EPYC, 2 threads, in-process pairs, medians of the pair ratios, new
/// / the per-lane loads, frame): dense field 1M 0.967 and 0.985 (21 pairs; 16 and 12 faster;
/// primary class 0.966, 0.973), 1 thread 0.978 (15); dense_field_100k 0.967 (14 of 15);
/// million_spheres 0.985 (21); sphere_cube 0.964 (13 of 15); mirror_hall 0.918 (15 of 15).
/// Images byte-identical on the shipped scenes.
struct MaterialTable8 {
    color: [F8; 3],
    /// All bits set in a mirror's lane (a mask once looked up).
    mirror: F8,
}

impl MaterialTable8 {
    fn new(materials: &[crate::scene::Material]) -> Option<MaterialTable8> {
        if materials.len() > LANES {
            return None;
        }
        let word = |f: &dyn Fn(&crate::scene::Material) -> f32| {
            simd::from_array(std::array::from_fn(|i| materials.get(i).map_or(0.0, f)))
        };
        let mirror_bits = materials
            .iter()
            .enumerate()
            .filter(|(_, m)| m.kind == MaterialKind::Mirror)
            .fold(0u32, |bits, (i, _)| bits | 1 << i);
        Some(MaterialTable8 {
            color: [0, 1, 2].map(|k| word(&|m| m.color[k])),
            mirror: simd::mask_from_bits(mirror_bits),
        })
    }
}

/// Per-lane surface data gathered from the hit primitives.
struct Surface {
    /// The hit point (for spheres formed as `geometry::sphere::surface8` says).
    point: Vec3x8,
    /// The shading normal, facing the incoming ray.
    normal: Vec3x8,
    /// The geometric normal, which places secondary-ray origins; it differs from `normal` only
    /// on smooth triangles.
    geo: Vec3x8,
    /// The primitive's error scale for the secondary-ray offset (see `geometry::offset`).
    scale: F8,
    color: Vec3x8,
    mirror: Mask8,
}

impl Ctx<'_> {
    /// Rebuilds normals and materials from the hits (finding hits is kept apart from shading).
    /// A sphere lane with a record from the grid walk (`rec`) takes its centre, radius and
    /// material from it instead of from the scene's arrays, the same values without the loads
    /// (five cache lines per lane: the profile put the shading's hottest samples on them).
    /// Measured, 2 threads, three alternating rounds, frame medians: dense field 1M
    /// 111.2/115.5/131.4 → 102.2/104.2/124.9 ms; million_spheres 90.8/88.7/83.7 → 72.4/85.3/
    /// 83.9 ms.
    ///
    /// LLVM keeps this function out of line (6% of a 1-thread profile of the dense field 1M).
    /// Measured and not kept (2026-12-24, AMD EPYC, 2 threads, in-process pairs of 21, both
    /// forms in one build, medians of the pair ratios): its records path
    /// (`surface_of_records`) forced inline into `shade8` and the general path left out of
    /// line, frame / primary class 1.000 / 0.975 on the dense field 1M and 0.996 / 0.985 on
    /// million_spheres.
    #[inline]
    fn surface(
        &self,
        p: &RayPacket8,
        hit: &Hit8,
        hit_bits: u32,
        prim: &[u32; LANES],
        rec: &SphereRecord8,
    ) -> Surface {
        let scene = &self.accel.scene;
        let (s, pl) = (&scene.spheres, &scene.planes);
        let rec_bits = simd::mask_bits(rec.lanes) & hit_bits;
        let kind = hit.prim & simd::u_splat(!prim_id::INDEX_MASK);
        let plane_bits =
            hit_bits & simd::mask_bits(simd::u_eq(kind, simd::u_splat(prim_id::PLANE)));
        if rec_bits | plane_bits == hit_bits && !s.has_colors() {
            return self.surface_of_records(p, hit, hit_bits, plane_bits, prim, rec);
        }
        let rec_c = [rec.center.x, rec.center.y, rec.center.z].map(simd::to_array);
        let rec_r = simd::to_array(rec.radius);
        let rec_m = simd::u_to_array(rec.material);
        let mut sphere_bits = 0u32;
        let mut sphere_scale = [0.0f32; LANES];
        // Sphere lanes gather their centre and radius; other lanes keep C = 0, r = 1 (unused).
        let mut c = [[0.0f32; 3]; LANES];
        let mut r = [1.0f32; LANES];
        let mut color = [[0.0f32; 3]; LANES];
        let mut plane_bits = 0u32;
        let mut mirror_bits = 0u32;
        let mut plane_n = [[0.0f32; 3]; LANES];
        let mut tri_bits = 0u32;
        let mut tri_n = [[0.0f32; 3]; LANES];
        let mut tri_g = [[0.0f32; 3]; LANES];
        simd::for_each_lane(hit_bits, |lane| {
            let id = prim[lane];
            let i = (id & prim_id::INDEX_MASK) as usize;
            let mut sphere = None;
            let material = match id & !prim_id::INDEX_MASK {
                prim_id::SPHERE => {
                    sphere = Some(i);
                    sphere_bits |= 1 << lane;
                    let material = if rec_bits & (1 << lane) != 0 {
                        c[lane] = [rec_c[0][lane], rec_c[1][lane], rec_c[2][lane]];
                        r[lane] = rec_r[lane];
                        rec_m[lane]
                    } else {
                        c[lane] = s.center(i);
                        r[lane] = s.r[i];
                        s.material[i]
                    };
                    sphere_scale[lane] =
                        offset::sphere_scale::<f32>(glam::Vec3A::from_array(c[lane]), r[lane]);
                    material
                }
                prim_id::TRIANGLE => {
                    // Triangle lanes are shaded by the scalar f32 formulas, lane by lane, so
                    // they match the reference bit for bit. Not yet 8-wide; its cost against
                    // an 8-wide form has not been measured.
                    tri_bits |= 1 << lane;
                    let ray = p.lane(lane);
                    let (n, g) = crate::geometry::triangle::normals1(&ray, &scene.triangles, i);
                    tri_n[lane] = [n.x, n.y, n.z];
                    tri_g[lane] = [g.x, g.y, g.z];
                    scene.triangles.material(i)
                }
                _ => {
                    plane_bits |= 1 << lane;
                    plane_n[lane] = [pl.nx[i], pl.ny[i], pl.nz[i]];
                    pl.material[i]
                }
            };
            let m = &scene.materials[material as usize];
            color[lane] = match sphere {
                Some(i) => s.tint(i, m.color),
                None => m.color,
            };
            mirror_bits |= ((m.kind == MaterialKind::Mirror) as u32) << lane;
        });
        let ray_point = p.origin + p.dir * hit.t;
        let (mut point, mut normal) = (ray_point, ray_point);
        if sphere_bits != 0 {
            let (sp, sn) = crate::geometry::sphere::surface8(
                p,
                Vec3x8::from_lanes(c),
                simd::from_array(r),
                hit.t,
                self.accel.kernels.sphere_formula,
            );
            let m = simd::mask_from_bits(sphere_bits);
            point = Vec3x8::select(m, sp, point);
            normal = Vec3x8::select(m, sn, normal);
        }
        if plane_bits != 0 {
            let n = crate::geometry::plane::facing8(Vec3x8::from_lanes(plane_n), p.dir);
            normal = Vec3x8::select(simd::mask_from_bits(plane_bits), n, normal);
        }
        let mut geo = normal;
        if tri_bits != 0 {
            let m = simd::mask_from_bits(tri_bits);
            normal = Vec3x8::select(m, Vec3x8::from_lanes(tri_n), normal);
            geo = Vec3x8::select(m, Vec3x8::from_lanes(tri_g), geo);
        }
        Surface {
            point,
            normal,
            geo,
            scale: offset::hit_scale8_known(
                &self.accel.scene,
                p,
                hit,
                hit_bits,
                sphere_bits,
                &sphere_scale,
            ),
            color: Vec3x8::from_lanes(color),
            mirror: simd::mask_from_bits(mirror_bits),
        }
    }

    /// `surface` where every hit lane is a sphere with a record from the grid walk or a plane
    /// (`plane_bits`), and no sphere has its own colour (the dense field's packets, nearly all
    /// of them, and million_spheres', whose ground is a plane): the centres, radii and error
    /// scales formed 8-wide from the record, only the material (and a plane's normal and `|D|`)
    /// looked up per lane. The same values as the per-lane path, bit for bit
    /// (`offset::sphere_scale` is a chain of exact `max`es, formed here in the same order; a
    /// plane lane takes the ray's point and the facing normal, as there). Measured against the
    /// per-lane path, dense field 1M, 2 threads, six alternating rounds (each the fastest of 3
    /// frames): frame median 122.9 → 116.3 ms.
    ///
    /// Then (2026-12-21) the plane lanes taken here too, and in `shade8` the hit lanes found by
    /// one vector compare and the mirror lanes marked without a branch (the lane loops had a
    /// data-dependent branch per lane: half the field's spheres are mirrors). In-process pair
    /// ratios (the variants alternating frame by frame; medians, new / old): the plane lanes
    /// alone, million_spheres 0.992 (1 thread, 15 pairs, faster in 9) and 0.994 (2 threads, 9
    /// of 15); all three, million_spheres 0.965 (1 thread, 14 of 15) and 0.971 (2 threads, 11
    /// of 15), dense field 1M 0.981 (2 threads, 12 of 15). Images byte-identical (the shipped
    /// scenes, `cmp`).
    #[inline]
    fn surface_of_records(
        &self,
        p: &RayPacket8,
        hit: &Hit8,
        hit_bits: u32,
        plane_bits: u32,
        prim: &[u32; LANES],
        rec: &SphereRecord8,
    ) -> Surface {
        let scene = &self.accel.scene;
        let (materials, pl) = (&scene.materials, &scene.planes);
        let spheres = simd::mask_from_bits(hit_bits & !plane_bits);
        let c = rec.center;
        // Lanes without a sphere hold no record: r = 1 keeps their (unused) values finite.
        let r = simd::select(spheres, rec.radius, simd::splat(1.0));
        // The plane lanes' materials, normals and scales (only where a lane hit a plane).
        let mut material = rec.material;
        let mut plane = None;
        if plane_bits != 0 {
            let on_plane = simd::mask_from_bits(plane_bits);
            let (plane_material, n, scale) = match &self.planes8 {
                Some(table) => {
                    // Lanes that hit no plane look up what their index's low bits name, which
                    // only the plane lanes' selects use.
                    let ids = hit.prim & simd::u_splat(prim_id::INDEX_MASK);
                    let n = table.normal.map(|word| simd::lookup8(word, ids));
                    (
                        wide::bytemuck::cast(simd::lookup8(table.material, ids)),
                        Vec3x8::new(n[0], n[1], n[2]),
                        simd::lookup8(table.scale, ids),
                    )
                }
                None => {
                    let mut material = [0u32; LANES];
                    let mut plane_n = [[0.0f32; 3]; LANES];
                    let mut plane_scale = [0.0f32; LANES];
                    simd::for_each_lane(plane_bits, |lane| {
                        let i = (prim[lane] & prim_id::INDEX_MASK) as usize;
                        material[lane] = pl.material[i];
                        plane_n[lane] = [pl.nx[i], pl.ny[i], pl.nz[i]];
                        plane_scale[lane] = pl.d[i].abs();
                    });
                    (
                        simd::U8::from(material),
                        Vec3x8::from_lanes(plane_n),
                        simd::from_array(plane_scale),
                    )
                }
            };
            material = simd::select_u(on_plane, plane_material, material);
            plane = Some((on_plane, n, scale));
        }
        let (color, mirror) = if let Some(table) = &self.materials8 {
            let ids = material;
            // Lanes without a hit keep colour 0 and no mirror, as the per-lane loads left them.
            let hit = simd::mask_from_bits(hit_bits);
            let zero = simd::splat(0.0);
            let color = table
                .color
                .map(|word| simd::select(hit, simd::lookup8(word, ids), zero));
            let mirror = simd::and(hit, simd::lookup8(table.mirror, ids));
            (Vec3x8::new(color[0], color[1], color[2]), mirror)
        } else {
            let mut color = [[0.0f32; 3]; LANES];
            let mut mirror_bits = 0u32;
            let material = simd::u_to_array(material);
            simd::for_each_lane(hit_bits, |lane| {
                let m = &materials[material[lane] as usize];
                color[lane] = m.color;
                // Without a branch: half the field's spheres are mirrors, in no pattern.
                mirror_bits |= ((m.kind == MaterialKind::Mirror) as u32) << lane;
            });
            (Vec3x8::from_lanes(color), simd::mask_from_bits(mirror_bits))
        };
        let (mut point, mut normal) =
            crate::geometry::sphere::surface8(p, c, r, hit.t, self.accel.kernels.sphere_formula);
        let sphere_scale = simd::max(simd::max(simd::max(c.x.abs(), c.y.abs()), c.z.abs()), r);
        let mut scale = simd::select(spheres, sphere_scale, simd::splat(0.0));
        if let Some((on_plane, plane_n, plane_scale)) = plane {
            let n = crate::geometry::plane::facing8(plane_n, p.dir);
            normal = Vec3x8::select(on_plane, n, normal);
            point = Vec3x8::select(on_plane, p.origin + p.dir * hit.t, point);
            scale = simd::select(on_plane, plane_scale, scale);
        }
        Surface {
            point,
            normal,
            geo: normal,
            scale: offset::point_scale8(p.origin, p.dir, hit.t, scale),
            color,
            mirror,
        }
    }

    /// Shades one traced packet of wave `depth`: writes the background into `band` for missed
    /// lanes, queues the diffuse lanes' shadow rays on `shadows` (their radiance is written by
    /// `trace_shadows`) and pushes the mirror lanes' reflection rays onto `next`. Forced
    /// inline into the wave loops, with the query before it (see `Accel::closest8_with_record`).
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn shade8(
        &self,
        p: &RayPacket8,
        (hit, rec): (&Hit8, &SphereRecord8),
        weight: &Vec3x8,
        pixel: &[u32; LANES],
        depth: usize,
        band: &mut [[f32; 3]],
        next: &mut WaveQueue,
        shadows: &mut ShadowQueue,
        stats: &mut Stats,
    ) {
        let scene = &self.accel.scene;
        let settings = &scene.settings;
        let kernels = &self.accel.kernels;
        let zero = simd::splat(0.0);
        let prim = simd::u_to_array(hit.prim);
        let active_bits = simd::mask_bits(p.active);
        // One vector compare (a loop over the lanes with a branch on each measured slower; see
        // `surface_of_records`).
        let hit_bits =
            active_bits & !simd::mask_bits(simd::u_eq(hit.prim, simd::u_splat(prim_id::MISS)));
        let miss_bits = active_bits & !hit_bits;
        let misses = simd::mask_from_bits(miss_bits);
        if miss_bits != 0
            && !(self.black_background && simd::none(simd::and_not(misses, finite_lanes(weight))))
        {
            let bg = Vec3x8::splat(settings.background).mul_v(*weight);
            write_lanes(band, miss_bits, pixel, &bg);
        }
        if hit_bits == 0 {
            return;
        }
        let surf = self.surface(p, hit, hit_bits, &prim, rec);
        let point = surf.point;
        let hit_mask = simd::mask_from_bits(hit_bits);
        let diffuse = simd::and_not(hit_mask, surf.mirror);
        let diffuse_bits = simd::mask_bits(diffuse);

        if diffuse_bits != 0 {
            // The radiance is written when the wave's shadow rays are traced (`trace_shadows`).
            let first = if self.direct_shadows {
                // A lane whose ray is blocked or unlit writes nothing, leaving the band's zero:
                // its record's `weight · (colour · 0)` is +0 wherever the weight and colour are
                // finite (both are ≥ 0). Where not (an overflowed weight), that value (NaN) is
                // written now, and an open ray's radiance later overwrites it.
                let finite = simd::and(finite_lanes(weight), finite_lanes(&surf.color));
                if simd::any(simd::and_not(diffuse, finite)) {
                    let dark = weight.mul_v(surf.color * zero);
                    write_lanes(band, diffuse_bits, pixel, &dark);
                }
                0
            } else {
                shadows.push_records(diffuse_bits, weight, &surf.color, pixel)
            };
            for light in &scene.lights {
                let to_light = Vec3x8::splat(light.position) - point;
                let d2 = to_light.dot(to_light);
                let (d, l) = kernels.length_and_unit8(to_light, d2);
                let ndl = surf.normal.dot(l);
                // Only lanes with N·L > 0 cast a shadow ray, as in the lecture.
                let lit = simd::and(diffuse, simd::gt(ndl, zero));
                let lit_bits = simd::mask_bits(lit);
                if lit_bits == 0 {
                    continue;
                }
                stats.shadow_rays[depth] += lit_bits.count_ones() as u64;
                // Off the side of the geometric surface the shadow ray leaves by.
                let behind = simd::lt(surf.geo.dot(l), zero);
                let out = Vec3x8::select(behind, -surf.geo, surf.geo);
                let origin = kernels.offset8(point, out, surf.scale);
                let e = Vec3x8::splat(light.emission()) * (ndl / d2);
                let tmax = offset::shadow_tmax8(origin, l, d);
                if self.direct_shadows {
                    // The record's `weight · (colour · sum)` with `sum = 0 + e = e` exactly
                    // (`e ≥ 0`, never −0).
                    let radiance = weight.mul_v(surf.color.mul_v(e));
                    shadows.push_direct(lit_bits, &origin, &l, tmax, &radiance, pixel);
                } else {
                    shadows.push_rays(lit_bits, diffuse_bits, first, &origin, &l, tmax, &e);
                }
            }
        } else {
            // Diffuse lanes without lights stay black; nothing to write over the cleared band.
        }

        let mirror_bits = simd::mask_bits(surf.mirror) & hit_bits;
        if mirror_bits == 0 || depth == settings.max_depth as usize {
            // Past the cap a mirror returns black: the band already holds zero there.
            return;
        }
        let new_weight = weight.mul_v(surf.color);
        let mut keep = mirror_bits;
        if settings.weight_cutoff > 0.0 {
            let wmax = simd::max(simd::max(new_weight.x, new_weight.y), new_weight.z);
            keep &= !simd::mask_bits(simd::lt(wmax, simd::splat(settings.weight_cutoff)));
        }
        if keep == 0 {
            return;
        }
        let dn = p.dir.dot(surf.normal);
        let facing = Vec3x8::select(simd::gt(p.dir.dot(surf.geo), zero), -surf.geo, surf.geo);
        let origin = kernels.offset8(point, facing, surf.scale);
        let dir = p.dir - surf.normal * (simd::splat(2.0) * dn);
        next.push(keep, &origin, &dir, &new_weight, pixel);
    }

    /// Traces the wave's queued shadow rays in dense packets (8 per packet but the last; traced
    /// per primary packet they filled 46% of the lanes on the dense field; compacted, its shadow
    /// rays took 48.4–50.0 → 32.9–36.7 ms per frame, 2 threads, 1280×720, and 7.72 → 5.30 node
    /// visits per ray), adds each unblocked ray's light to
    /// its diffuse record, and writes every record's radiance, `weight · (colour · sum)` as the
    /// reference forms it, into `band`; with one light (`direct_shadows`), writes each unblocked
    /// ray's radiance, formed in shading (`ShadowQueue::push_direct`).
    fn trace_shadows(
        &self,
        depth: usize,
        band: &mut [[f32; 3]],
        q: &mut ShadowQueue,
        stats: &mut Stats,
    ) {
        let timer = self.timing.then(std::time::Instant::now);
        for start in (0..q.rays()).step_by(LANES) {
            let packet = q.load(start);
            stats.shadow_packets[depth] += 1;
            let blocked = self.accel.occluded8_adaptive(&packet, &mut stats.queries);
            q.mark_open(simd::mask_bits(simd::and_not(packet.active, blocked)));
        }
        if self.direct_shadows {
            q.write_open(band);
        } else {
            q.add_open();
        }
        if let Some(t) = timer {
            stats.shadow_nanos[depth] += t.elapsed().as_nanos() as u64;
        }
        if self.direct_shadows {
            q.clear();
            return;
        }
        // Measured and not kept (2026-12-21): these products formed eight records at a time
        // (the queue's vectors loaded as packets, the lanes stored one by one): in-process pair
        // ratios, new / old, 15 pairs each, million_spheres 1.010 (1 thread) and 1.007 (2
        // threads), dense field 1M 1.013 (2 threads).
        //
        // The nine component arrays are cut to the records' count first, so that the loop has
        // no bounds check but the pixel's: indexed whole, each array was checked per record
        // and their nine lengths and pointers did not fit in registers (38 instructions a
        // record, against 19). Measured 2026-12-24 (AMD EPYC, 2 threads, in-process pairs of
        // 21, both loops in one build, medians of the pair ratios, cut / whole): frame 0.984
        // and 0.990 on the dense field 1M, 0.978 on million_spheres, 0.974 on the 100k field,
        // 0.986 on sphere_cube.
        let records = q.pixel.len();
        let [weight, color, sum] =
            [&q.weight, &q.color, &q.sum].map(|v| v.each_ref().map(|v| &v[..records]));
        for (i, &p) in q.pixel.iter().enumerate() {
            band[p as usize] = std::array::from_fn(|k| weight[k][i] * (color[k][i] * sum[k][i]));
        }
        q.clear();
    }

    /// Renders the band whose first row is `y0` into `band`: one sample per pixel written in
    /// place, or `samples` of them, each traced into the scratch band and added up in sample
    /// order, then divided by their count (a box filter), exactly as the reference sums them.
    fn render_band(&self, y0: usize, band: &mut [[f32; 3]], buf: &mut Buffers, stats: &mut Stats) {
        let n = self.accel.scene.settings.samples.max(1);
        if n == 1 {
            self.trace_band(y0, CENTER, band, buf, stats);
            return;
        }
        let mut sample = std::mem::take(&mut buf.sample);
        sample.resize(band.len(), [0.0; 3]);
        for s in 0..n {
            sample.fill([0.0; 3]);
            self.trace_band(y0, sample_offset(s, n), &mut sample, buf, stats);
            for (acc, c) in band.iter_mut().zip(&sample) {
                *acc = [acc[0] + c[0], acc[1] + c[1], acc[2] + c[2]];
            }
        }
        let nf = n as f32;
        for acc in band.iter_mut() {
            *acc = [acc[0] / nf, acc[1] / nf, acc[2] / nf];
        }
        buf.sample = sample;
    }

    /// Traces the sample at sub-pixel position `off` of every pixel of the band into `band`,
    /// which must hold zero there: tile by tile, the primary wave, the first reflection wave and
    /// the deeper ones while they hold at least `MIN_TILE_WAVE` rays; a smaller wave joins the
    /// band's queue of its depth, and once every tile is done the band's waves are traced depth
    /// by depth, each with its queue and the rays the band's previous wave left.
    fn trace_band(
        &self,
        y0: usize,
        off: [f32; 2],
        band: &mut [[f32; 3]],
        buf: &mut Buffers,
        stats: &mut Stats,
    ) {
        let max_depth = self.accel.scene.settings.max_depth as usize;
        if buf.deferred.len() < max_depth + 1 {
            buf.deferred.resize_with(max_depth + 1, WaveQueue::default);
        }
        buf.deferred.iter_mut().for_each(WaveQueue::clear);
        for tx0 in (0..self.width).step_by(TILE) {
            buf.next.clear();
            self.trace_primary(tx0, y0, off, band, buf, stats);
            // `buf.next` holds wave `depth + 1`'s rays.
            let mut depth = 0;
            while depth < max_depth && !buf.next.is_empty() {
                if depth >= 1 && buf.next.len() < MIN_TILE_WAVE {
                    buf.deferred[depth + 1].append(&buf.next);
                    break;
                }
                depth += 1;
                self.trace_wave(depth, band, buf, stats);
            }
        }
        buf.next.clear();
        for depth in 1..=max_depth {
            buf.next.append(&buf.deferred[depth]);
            if !buf.next.is_empty() {
                self.trace_wave(depth, band, buf, stats);
            }
        }
        buf.next.clear();
    }

    /// The tile's primary wave: its packets traced and shaded, their shadow rays traced, and
    /// their reflection rays appended to `buf.next`.
    fn trace_primary(
        &self,
        tx0: usize,
        y0: usize,
        off: [f32; 2],
        band: &mut [[f32; 3]],
        buf: &mut Buffers,
        stats: &mut Stats,
    ) {
        let band_rows = band.len() / self.width;
        let one = Vec3x8::splat([1.0; 3]);
        let lane_dx = simd::from_array(std::array::from_fn(|i| (i % PACKET_W) as f32));
        let lane_dy = simd::from_array(std::array::from_fn(|i| (i / PACKET_W) as f32));
        // Each lane's pixel offset from the packet's first (the band's pixel indices fit u32:
        // resolution is capped, see `scene::file`).
        let lane_pixel = simd::U8::from(std::array::from_fn::<u32, LANES, _>(|i| {
            ((i / PACKET_W) * self.width + i % PACKET_W) as u32
        }));
        let timer = self.timing.then(std::time::Instant::now);
        let mut walked = stats.queries.closest;
        for by in (0..TILE.min(band_rows)).step_by(PACKET_H) {
            for bx in (0..TILE).step_by(PACKET_W) {
                let (x0, yb) = (tx0 + bx, by);
                if x0 >= self.width {
                    break;
                }
                // The lanes inside the image and the band, and their pixels (0 outside), without
                // a branch per lane. Measured 2026-12-24 (AMD EPYC, 2 threads, in-process pairs
                // of 21, against a loop over the lanes testing each): frame 0.984 and 0.984 on
                // sphere_cube (primary class 0.965 and 0.964), 0.989 on the 100k field (0.975),
                // 0.992 and 0.998 on the dense field 1M, 1.000 on million_spheres.
                let (cols, rows) = (
                    (self.width - x0).min(PACKET_W),
                    (band_rows - yb).min(PACKET_H),
                );
                let row_bits = (1u32 << cols) - 1;
                let bits = (0..rows).fold(0, |b, row| b | row_bits << (row * PACKET_W));
                let pixel = simd::u_to_array(simd::select_u(
                    simd::mask_from_bits(bits),
                    simd::u_splat((yb * self.width + x0) as u32) + lane_pixel,
                    simd::u_splat(0),
                ));
                let xs = simd::splat(x0 as f32) + lane_dx;
                let ys = simd::splat((y0 + yb) as f32) + lane_dy;
                let (origin, dir) = self.cam.primary8(xs, ys, off, &self.accel.kernels);
                let packet = RayPacket8 {
                    origin,
                    dir,
                    tmax: simd::splat(f32::INFINITY),
                    active: simd::mask_from_bits(bits),
                };
                stats.rays[0] += bits.count_ones() as u64;
                stats.packets[0] += 1;
                let (hit, rec) =
                    self.accel
                        .closest8_with_record(&packet, false, &mut stats.queries);
                self.shade8(
                    &packet,
                    (&hit, &rec),
                    &one,
                    &pixel,
                    0,
                    band,
                    &mut buf.next,
                    &mut buf.shadows,
                    stats,
                );
            }
        }
        self.trace_shadows(0, band, &mut buf.shadows, stats);
        stats.record_wave_walk(0, &mut walked);
        if let Some(t) = timer {
            stats.wave_nanos[0] += t.elapsed().as_nanos() as u64;
        }
    }

    /// Wave `depth`, whose rays are in `buf.next`: swap → trace → shade → push; the wave's
    /// reflection rays are left in `buf.next`.
    fn trace_wave(
        &self,
        depth: usize,
        band: &mut [[f32; 3]],
        buf: &mut Buffers,
        stats: &mut Stats,
    ) {
        let mut walked = stats.queries.closest;
        let timer = self.timing.then(std::time::Instant::now);
        std::mem::swap(&mut buf.current, &mut buf.next);
        buf.next.clear();
        if self.accel.sort_waves {
            buf.current.sort_by_octant(&mut buf.scratch);
        }
        for start in (0..buf.current.len()).step_by(LANES) {
            let (packet, weight, pixel) = buf.current.load(start);
            stats.rays[depth] += simd::mask_bits(packet.active).count_ones() as u64;
            stats.packets[depth] += 1;
            let (hit, rec) =
                self.accel
                    .closest8_adaptive_with_record(&packet, true, &mut stats.queries);
            self.shade8(
                &packet,
                (&hit, &rec),
                &weight,
                &pixel,
                depth,
                band,
                &mut buf.next,
                &mut buf.shadows,
                stats,
            );
        }
        self.trace_shadows(depth, band, &mut buf.shadows, stats);
        stats.record_wave_walk(depth, &mut walked);
        if let Some(t) = timer {
            stats.wave_nanos[depth] += t.elapsed().as_nanos() as u64;
        }
    }
}

/// Writes lane `i` of `v` to `band[pixel[i]]` for every bit `i` of `bits`.
#[inline]
fn write_lanes(band: &mut [[f32; 3]], bits: u32, pixel: &[u32; LANES], v: &Vec3x8) {
    let (x, y, z) = (
        simd::to_array(v.x),
        simd::to_array(v.y),
        simd::to_array(v.z),
    );
    simd::for_each_lane(bits, |lane| {
        band[pixel[lane] as usize] = [x[lane], y[lane], z[lane]];
    });
}

/// Renders the frame with the packet path; `progress` is called once per finished band.
pub fn render(accel: &Accel, progress: &(dyn Fn() + Sync)) -> (Framebuffer, Stats) {
    render_with(accel, progress, false)
}

/// `render`, optionally timing each wave and the shadow queries into `Stats` (which costs two
/// clock reads per shadow packet).
///
/// A band of `TILE` rows is one rayon task, the bands taken in image order
/// (`Framebuffer::render_bands`). Measured and not kept (2026-12-23, Intel Xeon, 2
/// threads, in-process pairs, 15 each, new / old): each `TILE`×`TILE` tile a task of its own
/// (3,600 instead of 45, for a finer balance at the frame's end, where the benches saw the two
/// threads 2.8% idle on the dense field 1M and 4.4% on million_spheres), traced into a
/// tile-major buffer copied row by row into the frame: dense field 1M 1.010, million_spheres
/// 1.054 (slower in 14 and 15 of 15; another job was loading the machine by then); again
/// once it was quieter (dense field 1M 72 ms a frame): 1.008 and 1.090 (slower in 15 and 14).
/// The copy and the per-tile task cost more than the end-of-frame idle they recover.
pub fn render_with(
    accel: &Accel,
    progress: &(dyn Fn() + Sync),
    timing: bool,
) -> (Framebuffer, Stats) {
    let cam = &accel.scene.camera;
    let ctx = Ctx {
        accel,
        cam: CameraBasis::<f32>::new(cam),
        width: cam.width as usize,
        height: cam.height as usize,
        timing,
        materials8: MaterialTable8::new(&accel.scene.materials),
        planes8: PlaneTable8::new(&accel.scene.planes),
        direct_shadows: accel.scene.lights.len() == 1,
        black_background: accel.scene.settings.background.map(f32::to_bits) == [0; 3],
    };
    debug_assert!(ctx.height > 0);
    Framebuffer::render_bands(cam.width, cam.height, Buffers::new, |buf, index, band| {
        let mut stats = Stats::default();
        ctx.render_band(index * TILE, band, buf, &mut stats);
        progress();
        stats
    })
}

/// The primitive id hit by every pixel's primary ray, traced in the same 4×2 packets as a render.
pub fn primary_ids(accel: &Accel) -> Vec<u32> {
    let cam = &accel.scene.camera;
    let (w, h) = (cam.width as usize, cam.height as usize);
    let basis = CameraBasis::<f32>::new(cam);
    let mut ids = vec![prim_id::MISS; w * h];
    ids.par_chunks_mut(w * PACKET_H)
        .enumerate()
        .for_each(|(row_pair, rows)| {
            let rows_here = rows.len() / w;
            for x0 in (0..w).step_by(PACKET_W) {
                let mut bits = 0u32;
                for lane in 0..LANES {
                    if x0 + lane % PACKET_W < w && lane / PACKET_W < rows_here {
                        bits |= 1 << lane;
                    }
                }
                let xs = simd::from_array(std::array::from_fn(|i| (x0 + i % PACKET_W) as f32));
                let ys = simd::from_array(std::array::from_fn(|i| {
                    (row_pair * PACKET_H + i / PACKET_W) as f32
                }));
                let (origin, dir) = basis.primary8(xs, ys, CENTER, &accel.kernels);
                let packet = RayPacket8 {
                    origin,
                    dir,
                    tmax: simd::splat(f32::INFINITY),
                    active: simd::mask_from_bits(bits),
                };
                let hit = accel.closest8(&packet, &mut crate::accel::QueryStats::default());
                let prim = simd::u_to_array(hit.prim);
                simd::for_each_lane(bits, |lane| {
                    rows[(lane / PACKET_W) * w + x0 + lane % PACKET_W] = prim[lane];
                });
            }
        });
    ids
}
