//! Property tests (proptest) of the query engine on random scenes and random, often degenerate,
//! rays: packet lanes equal the scalar path bit for bit, hits lie on their surface within an f32
//! error bound, and the BVH finds what brute force finds.

use glam::Vec3A;
use proptest::prelude::*;
use wavetrace::accel::{Accel, QueryStats, SphereSearch};
use wavetrace::bvh::BuildParams;
use wavetrace::geometry::{Hit1, Ray1, RayPacket8};
use wavetrace::scene::{
    Camera, Material, MaterialKind, Planes, Scene, Settings, SphereFormula, Spheres, prim_id,
};
use wavetrace::simd::{self, LANES};

/// Cases per property: enough to hit the degenerate values below many times, few enough that
/// the whole file runs in a couple of seconds.
const CASES: u32 = 192;

/// The hit-point bound, `| |P − C| − r | ≤ SURFACE_K · ε · (|O| + t|D| + |C| + r)` for a sphere and
/// `|N·P + d| / |N| ≤ SURFACE_K · ε · (|O| + t|D| + |d|)` for a plane, with ε = 2⁻²⁴ the f32 unit
/// roundoff and P = O + tD evaluated exactly (in f64) from the f32 O, D and t the kernel returned.
///
/// Derivation for the robust sphere kernel (Ray Tracing Gems ch. 7). Every intermediate is a sum
/// of products whose magnitudes are bounded by the scale S = |O| + t|D| + |C| + r:
/// - `f = O − C` carries an absolute error ≤ ε(|O| + |C|) per component;
/// - `l = f + d·(b/a)` is the point of closest approach relative to C; `b/a` costs 2 roundings of
///   a dot product (3 terms each, ≤ 3ε relative) and the multiply-add 2 more, so
///   |l̂ − l| ≤ 7ε·S;
/// - the half chord `√(r² − l·l)` then is off by at most that much in distance along the ray,
///   plus 3ε·S from the dot and subtraction inside the root: the exact t of the computed disc puts
///   the point within (7 + 3)ε·S of the sphere;
/// - `q = b ± √disc` adds no cancellation (Press et al.), and `c/q` or `q/a` each add ≤ 3 roundings
///   relative to t, moving P by ≤ 3ε·t|D| ≤ 3ε·S along the ray.
///
/// That is about 13ε·S to first order; k = 32 leaves a factor of over 2 for second-order terms
/// and the f32 rounding of the stored centre (already in C). The plane `t = −(N·O + d)/(N·D)` costs
/// 3 roundings in each dot, 1 in the sum and 1 in the division: ≤ 9ε·S. Measured: the largest
/// ratio seen over these properties is reported by `hit_points_lie_on_their_surface` on failure.
const SURFACE_K: f64 = 32.0;
const EPS: f64 = f32::EPSILON as f64 * 0.5;

/// Scene coordinates: mostly modest, sometimes at 1e4 scale, where fixed epsilons break.
fn coord() -> impl Strategy<Value = f32> {
    prop_oneof![
        8 => -20.0f32..20.0,
        1 => -2.0e4f32..2.0e4,
        1 => Just(0.0f32),
    ]
}

fn radius() -> impl Strategy<Value = f32> {
    prop_oneof![
        6 => 0.05f32..4.0,
        1 => 1e-3f32..0.05,
        1 => 50.0f32..2000.0,
    ]
}

fn spheres() -> impl Strategy<Value = Vec<([f32; 3], f32)>> {
    prop::collection::vec(([coord(), coord(), coord()], radius()), 1..48)
}

/// Plane normals: axis-aligned (exactly representable unit vectors) or random, normalized in f64
/// the way the loader does.
fn planes() -> impl Strategy<Value = Vec<([f32; 3], f32)>> {
    let normal = prop_oneof![
        Just([0.0f32, 1.0, 0.0]),
        Just([0.0f32, 0.0, -1.0]),
        [-1.0f32..1.0, -1.0f32..1.0, -1.0f32..1.0],
    ];
    prop::collection::vec((normal, -30.0f32..30.0), 0..3)
}

fn build_scene(spheres: &[([f32; 3], f32)], planes: &[([f32; 3], f32)]) -> Scene {
    let mut s = Spheres::default();
    for (i, (c, r)) in spheres.iter().enumerate() {
        s.push(*c, *r, (i % 2) as u32);
    }
    let mut p = Planes::default();
    for (n, d) in planes {
        let len = (n.iter().map(|&v| v as f64 * v as f64).sum::<f64>()).sqrt();
        if len < 1e-3 {
            continue;
        }
        let unit = n.map(|v| (v as f64 / len) as f32);
        p.push(unit, *d, 0);
    }
    Scene {
        spheres: s,
        planes: p,
        triangles: Default::default(),
        materials: vec![
            Material {
                kind: MaterialKind::Diffuse,
                color: [0.5; 3],
            },
            Material {
                kind: MaterialKind::Mirror,
                color: [0.9; 3],
            },
        ],
        lights: vec![],
        camera: Camera {
            position: [0.0, 0.0, -10.0],
            look_at: [0.0; 3],
            up: [0.0, 1.0, 0.0],
            vfov_deg: 40.0,
            width: 8,
            height: 8,
            projection: Default::default(),
            fit: false,
        },
        settings: Settings {
            sphere_formula: SphereFormula::Robust,
            ..Settings::default()
        },
    }
}

/// A direction component: ordinary, or one of the values that break slab tests and quadratics.
fn dir_component() -> impl Strategy<Value = f32> {
    prop_oneof![
        6 => -1.0f32..1.0,
        1 => Just(0.0f32),
        1 => Just(-0.0f32),
        1 => prop_oneof![Just(1e-30f32), Just(-1e-30f32), Just(f32::MIN_POSITIVE), Just(1e-7f32)],
        1 => prop_oneof![Just(1e20f32), Just(-1e15f32), Just(3e4f32)],
    ]
}

/// An ordinary direction component or a signed zero.
fn plain_component() -> impl Strategy<Value = f32> {
    prop_oneof![4 => -1.0f32..1.0, 1 => Just(0.0f32), 1 => Just(-0.0f32)]
}

fn tmax() -> impl Strategy<Value = f32> {
    prop_oneof![
        3 => Just(f32::INFINITY),
        1 => Just(f32::MAX),
        2 => 1e-3f32..100.0,
    ]
}

/// Where a ray starts: anywhere, at the origin (with a −0.0 component), or inside sphere `k`.
#[derive(Clone, Debug)]
enum Start {
    Free([f32; 3]),
    NegZero,
    InsideSphere(usize, [f32; 3]),
}

fn start() -> impl Strategy<Value = Start> {
    prop_oneof![
        4 => [coord(), coord(), coord()].prop_map(Start::Free),
        1 => Just(Start::NegZero),
        2 => (any::<usize>(), [-0.5f32..0.5, -0.5f32..0.5, -0.5f32..0.5])
            .prop_map(|(k, u)| Start::InsideSphere(k, u)),
    ]
}

fn make_ray(scene: &Scene, start: &Start, dir: [f32; 3], tmax: f32) -> Ray1<f32> {
    let origin = match start {
        Start::Free(o) => *o,
        Start::NegZero => [-0.0, 0.0, -0.0],
        Start::InsideSphere(k, u) => {
            let s = &scene.spheres;
            let i = k % s.len();
            let c = s.center(i);
            // |u| < 0.87, so the point is inside (before f32 rounding of large centres).
            [
                c[0] + u[0] * s.r[i],
                c[1] + u[1] * s.r[i],
                c[2] + u[2] * s.r[i],
            ]
        }
    };
    Ray1 {
        origin: Vec3A::from_array(origin),
        dir: Vec3A::from_array(dir),
        tmax,
    }
}

type RaySpec = (Start, [f32; 3], f32);

fn ray_spec() -> impl Strategy<Value = RaySpec> {
    (
        start(),
        [dir_component(), dir_component(), dir_component()],
        tmax(),
    )
}

fn accel_of(scene: Scene, search: SphereSearch, max_leaf: usize) -> Accel {
    let params = BuildParams {
        max_leaf,
        ..BuildParams::default()
    };
    Accel::new(scene, search, params)
}

fn hit_desc(a: &Accel, h: &Hit1<f32>) -> String {
    if !h.is_hit() {
        return format!("miss (t = {})", h.t);
    }
    let i = (h.prim & prim_id::INDEX_MASK) as usize;
    match h.prim & !prim_id::INDEX_MASK {
        prim_id::SPHERE => format!(
            "sphere {i} c={:?} r={} at t={:e}",
            a.scene.spheres.center(i),
            a.scene.spheres.r[i],
            h.t
        ),
        _ => format!("plane {i} at t={:e}", h.t),
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: CASES, ..ProptestConfig::default() })]

    /// Every active lane of `closest8`/`occluded8` equals `closest1::<f32>`/`occluded1` on the same
    /// Accel (same tree, same leaf order): t to the bit and the same primitive. Inactive lanes
    /// keep `tmax` and `MISS` and are never reported blocked.
    #[test]
    fn packet_lanes_equal_scalar_rays(
        spheres in spheres(),
        planes in planes(),
        rays in prop::collection::vec(ray_spec(), LANES),
        active_bits in 1u32..256,
        max_leaf in prop_oneof![Just(1usize), Just(4usize)],
    ) {
        let accel = accel_of(build_scene(&spheres, &planes), SphereSearch::Bvh, max_leaf);
        let scalar: [Ray1<f32>; LANES] =
            std::array::from_fn(|i| make_ray(&accel.scene, &rays[i].0, rays[i].1, rays[i].2));
        let packet = RayPacket8::from_rays(&scalar, active_bits);
        let mut stats = QueryStats::default();
        let hit8 = accel.closest8(&packet, &mut stats);
        let occ8 = simd::mask_bits(accel.occluded8(&packet, &mut stats));
        for (i, ray) in scalar.iter().enumerate() {
            let lane = hit8.lane(i);
            if active_bits & (1 << i) == 0 {
                prop_assert_eq!(lane.t.to_bits(), ray.tmax.to_bits(), "inactive lane {} changed t", i);
                prop_assert_eq!(lane.prim, prim_id::MISS, "inactive lane {} changed prim", i);
                prop_assert_eq!(occ8 & (1 << i), 0, "inactive lane {} reported blocked", i);
                continue;
            }
            let one = accel.closest1(ray, &mut stats);
            prop_assert!(
                lane.t.to_bits() == one.t.to_bits() && lane.prim == one.prim,
                "lane {i} of {ray:?}: packet {} but scalar {}",
                hit_desc(&accel, &lane),
                hit_desc(&accel, &one)
            );
            let blocked1 = accel.occluded1(ray, &mut stats);
            prop_assert_eq!(occ8 & (1 << i) != 0, blocked1, "occluded lane {} of {:?}", i, ray);
        }
    }

    /// A reported hit lies on its surface within the f32 bound derived at [`SURFACE_K`], and t is
    /// in (0, tmax). Directions here keep |D|² a normal f32 (every component is ordinary or zero):
    /// the renderers only trace unit-length directions, and `a = D·D` underflowing to a subnormal
    /// or zero is outside the kernel's contract.
    #[test]
    fn hit_points_lie_on_their_surface(
        spheres in spheres(),
        planes in planes(),
        start in start(),
        dir in [plain_component(), plain_component(), plain_component()],
        tmax in tmax(),
    ) {
        prop_assume!(dir.iter().map(|v| v * v).sum::<f32>() > 1e-6);
        let accel = accel_of(build_scene(&spheres, &planes), SphereSearch::Bvh, 4);
        let ray = make_ray(&accel.scene, &start, dir, tmax);
        let hit = accel.closest1(&ray, &mut QueryStats::default());
        if !hit.is_hit() {
            return Ok(());
        }
        prop_assert!(hit.t > 0.0 && hit.t < tmax, "t = {} outside (0, {})", hit.t, tmax);
        let o = ray.origin.as_dvec3();
        let d = ray.dir.as_dvec3();
        let t = hit.t as f64;
        let p = o + d * t;
        let i = (hit.prim & prim_id::INDEX_MASK) as usize;
        let (residual, scale) = if hit.prim & !prim_id::INDEX_MASK == prim_id::SPHERE {
            let s = &accel.scene.spheres;
            let c = glam::DVec3::from_array(s.center(i).map(f64::from));
            let r = s.r[i] as f64;
            (((p - c).length() - r).abs(), o.length() + t * d.length() + c.length() + r)
        } else {
            let pl = &accel.scene.planes;
            let n = glam::DVec3::new(pl.nx[i] as f64, pl.ny[i] as f64, pl.nz[i] as f64);
            let off = pl.d[i] as f64;
            ((n.dot(p) + off).abs() / n.length(), o.length() + t * d.length() + off.abs())
        };
        let bound = SURFACE_K * EPS * scale;
        prop_assert!(
            residual <= bound,
            "{}: off the surface by {residual:e} > bound {bound:e} (ratio {:.1} ε·S)",
            hit_desc(&accel, &hit),
            residual / (EPS * scale)
        );
    }

    /// The BVH's closest hit equals brute force over every sphere: the same t to the bit, and the
    /// same sphere by centre and radius (the BVH permutes spheres into leaf order, so indices
    /// differ) or the same plane. Any-hit agrees too.
    #[test]
    fn bvh_closest_hit_equals_brute_force(
        spheres in spheres(),
        planes in planes(),
        rays in prop::collection::vec(ray_spec(), 1..16),
        max_leaf in prop_oneof![Just(1usize), Just(2usize), Just(8usize)],
    ) {
        let scene = build_scene(&spheres, &planes);
        let bvh = accel_of(scene.clone(), SphereSearch::Bvh, max_leaf);
        let brute = accel_of(scene, SphereSearch::BruteForce, max_leaf);
        if let Some(tree) = &bvh.sphere_bvh {
            prop_assert!(tree.validate(&wavetrace::accel::sphere_bounds(&bvh.scene)).is_ok());
        }
        let mut stats = QueryStats::default();
        for (start, dir, tmax) in &rays {
            let ray = make_ray(&brute.scene, start, *dir, *tmax);
            let a = bvh.closest1(&ray, &mut stats);
            let b = brute.closest1(&ray, &mut stats);
            let same_prim = |a: &Hit1<f32>, b: &Hit1<f32>| {
                if a.prim == prim_id::MISS || b.prim == prim_id::MISS {
                    return a.prim == b.prim;
                }
                let (ka, kb) = (a.prim & !prim_id::INDEX_MASK, b.prim & !prim_id::INDEX_MASK);
                let (ia, ib) = ((a.prim & prim_id::INDEX_MASK) as usize, (b.prim & prim_id::INDEX_MASK) as usize);
                ka == kb && if ka == prim_id::SPHERE {
                    bvh.scene.spheres.center(ia) == brute.scene.spheres.center(ib)
                        && bvh.scene.spheres.r[ia] == brute.scene.spheres.r[ib]
                } else {
                    ia == ib
                }
            };
            prop_assert!(
                a.t.to_bits() == b.t.to_bits() && same_prim(&a, &b),
                "{ray:?}: BVH {} but brute force {}",
                hit_desc(&bvh, &a),
                hit_desc(&brute, &b)
            );
            prop_assert_eq!(
                bvh.occluded1(&ray, &mut stats),
                brute.occluded1(&ray, &mut stats),
                "any-hit of {:?}", ray
            );
        }
    }
}
