//! The sphere BVH: its invariants (`Bvh::validate`) on the shipped scenes and on degenerate
//! inputs, and its answers against brute force on the same spheres. The BVH permutes spheres into
//! leaf order, so hits are compared by `t` bits and by the hit sphere itself (centre, radius,
//! material), never by raw index.

use glam::{DVec3, Vec3A};
use wavetrace::accel::{Accel, QueryStats, sphere_bounds};
use wavetrace::bvh::{self, BuildParams, STACK_SIZE};
use wavetrace::geometry::{Hit1, Ray1, RayPacket8};
use wavetrace::real::Real;
use wavetrace::scene::{Scene, Spheres, prim_id};
use wavetrace::simd::{self, LANES};

use crate::common::Rng;
use crate::common::{accel, brute};
use crate::equivalence::{
    describe_prim, describe_ray, describe_t, nan_ray, random_sphere_scene, ray, ray_sets,
    shipped_accels, sphere_extent,
};

/// Validates `accel`'s BVH against its spheres in leaf order, and that no leaf exceeds the
/// builder's hard cap.
fn validate(label: &str, accel: &Accel, params: BuildParams) {
    let n = accel.scene.spheres.len();
    let Some(bvh) = &accel.sphere_bvh else {
        assert_eq!(n, 0, "{label}: {n} spheres but no BVH");
        return;
    };
    bvh.validate(&sphere_bounds(&accel.scene))
        .unwrap_or_else(|e| panic!("{label}: invalid BVH over {n} spheres: {e}"));
    assert!(
        bvh.depth as usize <= STACK_SIZE,
        "{label}: depth {}",
        bvh.depth
    );
    let wide = accel
        .sphere_wide
        .as_ref()
        .unwrap_or_else(|| panic!("{label}: a sphere BVH but no wide BVH"));
    wide.validate(&sphere_bounds(&accel.scene))
        .unwrap_or_else(|e| panic!("{label}: invalid wide BVH over {n} spheres: {e}"));
    let biggest = bvh.nodes().iter().map(|node| node.count).max().unwrap_or(0);
    assert!(
        biggest as usize <= params.max_leaf,
        "{label}: a leaf holds {biggest} spheres, more than max_leaf = {}",
        params.max_leaf
    );
}

#[test]
fn bvh_is_valid_on_every_shipped_scene() {
    let mut with_spheres = 0;
    for (name, accel) in shipped_accels() {
        // `validate` also checks that a scene without spheres has no BVH.
        validate(name, accel, BuildParams::default());
        with_spheres += accel.sphere_bvh.is_some() as usize;
    }
    assert!(
        with_spheres >= 3,
        "only {with_spheres} shipped scenes have spheres"
    );
}

/// A scene holding exactly these spheres (and the random scene's materials, lights, camera).
fn scene_with(spheres: Spheres) -> Scene {
    let mut s = random_sphere_scene(0, 1, false);
    s.spheres = spheres;
    s
}

#[test]
fn bvh_build_over_zero_primitives_is_valid_and_empty() {
    let (bvh, order) = bvh::build(&[], BuildParams::default());
    assert!(order.is_empty());
    assert_eq!(bvh.prim_count, 0);
    bvh.validate(&[]).expect("empty BVH must validate");
    // An Accel without spheres answers misses (and still tests its planes).
    let scene = random_sphere_scene(0, 2, true);
    let a = accel(scene);
    validate("no spheres", &a, BuildParams::default());
    let mut qs = QueryStats::default();
    let down = ray(Vec3A::new(0.0, 5.0, 0.0), Vec3A::NEG_Y, f32::INFINITY);
    let h = a.closest1(&down, &mut qs);
    assert_eq!(h.prim, prim_id::PLANE, "down to the ground plane: {h:?}");
    let up = ray(Vec3A::new(0.0, 5.0, 0.0), Vec3A::Y, f32::INFINITY);
    assert!(!a.closest1(&up, &mut qs).is_hit() && !a.occluded1(&up, &mut qs));
}

#[test]
fn bvh_over_one_sphere_is_a_single_leaf() {
    let mut s = Spheres::default();
    s.push([1.0, 2.0, 3.0], 0.5, 0);
    let a = accel(scene_with(s));
    validate("one sphere", &a, BuildParams::default());
    let bvh = a.sphere_bvh.as_ref().unwrap();
    assert_eq!((bvh.node_count(), bvh.depth), (1, 1));
    let mut qs = QueryStats::default();
    let r = ray(Vec3A::new(1.0, 2.0, -10.0), Vec3A::Z, f32::INFINITY);
    let h = a.closest1(&r, &mut qs);
    assert_eq!((h.prim, h.t), (prim_id::SPHERE, 12.5));
}

/// `n` nested spheres with distinct radii (0.01 growing by `step`), so each hit names one
/// sphere; every centroid coincides.
fn spheres_at_one_centre(n: usize, step: f32) -> Scene {
    let mut s = Spheres::default();
    for k in 0..n {
        s.push([0.25, -0.5, 2.0], 0.01 + step * k as f32, (k % 4) as u32);
    }
    scene_with(s)
}

/// `n` random spheres and one a million times larger (radius 5e5), which makes SAH peel it off
/// one level at a time.
fn one_huge_sphere_among(n: usize, seed: u64) -> Scene {
    let mut scene = random_sphere_scene(n, seed, false);
    scene.spheres.push([3.0, -2.0, 1.0], 1e6 * 0.5, 0);
    scene
}

/// Builds `scene`'s BVH, validates it, and compares `rays` random and adversarial rays with
/// brute force on the same spheres.
fn check_against_brute_force(label: &str, scene: Scene, seed: u64, rays: usize) {
    let a = accel(scene.clone());
    validate(label, &a, BuildParams::default());
    compare_with_brute_force(label, &a, &brute(scene), seed, rays);
}

#[test]
fn bvh_over_spheres_sharing_one_centre_is_valid_and_capped() {
    let scene = spheres_at_one_centre(1000, 0.001);
    check_against_brute_force("1000 spheres at one centre", scene, 0xcc, 512);
}

#[test]
fn bvh_with_one_sphere_a_million_times_larger_stays_within_stack() {
    // Rays from outside the huge sphere and from inside it, where the small spheres are.
    let scene = one_huge_sphere_among(4000, 0xb16);
    check_against_brute_force("one huge sphere among 4000", scene, 0xb17, 512);
}

/// The two degenerate cases above, at sizes past the builder's parallel threshold (4096
/// primitives), so that its parallel levels take the object-median fallback too: 10,000
/// coincident centroids (no extent to bin), and one huge sphere among 20,000 (SAH peels it off
/// level after level until the depth limit forces median splits).
#[test]
fn bvh_degenerate_cases_stay_valid_past_the_parallel_threshold() {
    let scene = spheres_at_one_centre(10_000, 0.0001);
    check_against_brute_force("10000 spheres at one centre", scene, 0xcd, 64);
    let scene = one_huge_sphere_among(20_000, 0xb18);
    check_against_brute_force("one huge sphere among 20000", scene, 0xb19, 64);
}

#[test]
fn bvh_over_100k_random_spheres_is_valid() {
    let scene = random_sphere_scene(100_000, 0x100_000, false);
    let a = accel(scene.clone());
    validate("100k random spheres", &a, BuildParams::default());
    compare_with_brute_force("100k random spheres", &a, &brute(scene), 0x100_001, 32);
}

#[test]
fn bvh_is_valid_for_every_leaf_cap() {
    let scene = random_sphere_scene(3000, 0x1eaf, false);
    for max_leaf in [1, 2, 4, 16] {
        let params = BuildParams {
            max_leaf,
            ..BuildParams::default()
        };
        let mut a = Accel::new(scene.clone(), wavetrace::accel::SphereSearch::Bvh, params);
        a.build_wide();
        validate(&format!("max_leaf {max_leaf}"), &a, params);
    }
}

// ----- BVH against brute force ------------------------------------------------------------------

/// What a hit names, independent of the sphere order: the sphere's bits, or the plane index.
#[derive(Debug, PartialEq)]
enum Identity {
    Miss,
    Sphere {
        center: [u32; 3],
        r: u32,
        material: u32,
    },
    Other(u32),
}

fn identity(a: &Accel, prim: u32) -> Identity {
    if prim == prim_id::MISS {
        return Identity::Miss;
    }
    if prim & !prim_id::INDEX_MASK != prim_id::SPHERE {
        return Identity::Other(prim);
    }
    let s = &a.scene.spheres;
    let i = (prim & prim_id::INDEX_MASK) as usize;
    Identity::Sphere {
        center: s.center(i).map(f32::to_bits),
        r: s.r[i].to_bits(),
        material: s.material[i],
    }
}

fn to_f64(r: &Ray1<f32>) -> Ray1<f64> {
    Ray1 {
        origin: DVec3::new(r.origin.x as f64, r.origin.y as f64, r.origin.z as f64),
        dir: DVec3::new(r.dir.x as f64, r.dir.y as f64, r.dir.z as f64),
        tmax: r.tmax as f64,
    }
}

/// One closest hit of each accel at precision `R`, compared by `t` bits and sphere identity.
fn same_hit<R: Real>(bvh: &Accel, hb: Hit1<R>, brute: &Accel, hf: Hit1<R>) -> Result<(), String> {
    let (ib, if_) = (identity(bvh, hb.prim), identity(brute, hf.prim));
    if hb.t.to_f64().to_bits() != hf.t.to_f64().to_bits() || ib != if_ {
        return Err(format!(
            "BVH {} = {ib:?} at t = {:e}, brute force {} = {if_:?} at t = {:e}",
            describe_prim(hb.prim),
            hb.t.to_f64(),
            describe_prim(hf.prim),
            hf.t.to_f64()
        ));
    }
    Ok(())
}

/// Random and adversarial rays through `bvh` and `brute` (the same spheres, in leaf order and in
/// input order): closest hits in f32, f64 and 8-wide, and occlusion, must agree.
fn compare_with_brute_force(label: &str, bvh: &Accel, brute: &Accel, seed: u64, n: usize) {
    let mut qs = QueryStats::default();
    let mut hits = 0;
    let mut rays = 0;
    for (set, set_rays) in ray_sets(bvh, seed, n) {
        let fail = |k: usize, r: &Ray1<f32>, what: &str, e: String| -> ! {
            panic!(
                "{label}, {set}, ray {k}: {what} differs: {}\n  {e}",
                describe_ray(r)
            )
        };
        for (k, r) in set_rays.iter().enumerate() {
            let (hb, hf) = (bvh.closest1(r, &mut qs), brute.closest1(r, &mut qs));
            same_hit(bvh, hb, brute, hf).unwrap_or_else(|e| fail(k, r, "closest1::<f32>", e));
            let r64 = to_f64(r);
            let (hb64, hf64) = (bvh.closest1(&r64, &mut qs), brute.closest1(&r64, &mut qs));
            same_hit(bvh, hb64, brute, hf64).unwrap_or_else(|e| fail(k, r, "closest1::<f64>", e));
            let (ob, of) = (bvh.occluded1(r, &mut qs), brute.occluded1(r, &mut qs));
            if ob != of {
                fail(
                    k,
                    r,
                    "occluded1::<f32>",
                    format!("BVH {ob}, brute force {of}"),
                );
            }
            let (ob, of) = (bvh.occluded1(&r64, &mut qs), brute.occluded1(&r64, &mut qs));
            if ob != of {
                fail(
                    k,
                    r,
                    "occluded1::<f64>",
                    format!("BVH {ob}, brute force {of}"),
                );
            }
            hits += hb.is_hit() as usize;
            rays += 1;
        }
        for (k, chunk) in set_rays.chunks(LANES).enumerate() {
            let mut lanes = [nan_ray(); LANES];
            lanes[..chunk.len()].copy_from_slice(chunk);
            let p = RayPacket8::from_rays(&lanes, (1 << chunk.len()) - 1);
            let (hb, hf) = (bvh.closest8(&p, &mut qs), brute.closest8(&p, &mut qs));
            let (ob, of) = (
                simd::mask_bits(bvh.occluded8(&p, &mut qs)),
                simd::mask_bits(brute.occluded8(&p, &mut qs)),
            );
            for (i, r) in chunk.iter().enumerate() {
                same_hit(bvh, hb.lane(i), brute, hf.lane(i))
                    .unwrap_or_else(|e| fail(k * LANES + i, r, "closest8", e));
                if ob >> i & 1 != of >> i & 1 {
                    fail(
                        k * LANES + i,
                        r,
                        "occluded8",
                        format!("BVH {}, brute force {}", ob >> i & 1, of >> i & 1),
                    );
                }
            }
        }
    }
    assert!(
        hits > 0 && hits < rays,
        "{label}: {hits} hits of {rays} rays; the comparison tests nothing"
    );
}

#[test]
fn bvh_matches_brute_force_on_random_spheres() {
    let scene = random_sphere_scene(3000, 0xb7, true);
    compare_with_brute_force(
        "3000 random spheres",
        &accel(scene.clone()),
        &brute(scene),
        0xb8,
        1024,
    );
}

#[test]
fn bvh_matches_brute_force_on_hundred_spheres() {
    let name = "hundred_spheres.toml";
    let s = crate::common::shipped_scene(name, 16, 9);
    compare_with_brute_force(name, &accel(s.clone()), &brute(s), 0xb9, 1024);
}

#[test]
fn bvh_culls_nothing_it_should_hit_for_rays_aimed_at_every_sphere() {
    // One ray per sphere, from far outside the cloud straight at its centre: brute force must
    // find a hit for each, and so must the BVH, with the same t.
    let scene = random_sphere_scene(2000, 0xa1, false);
    let (a, b) = (accel(scene.clone()), brute(scene));
    let (lo, hi) = sphere_extent(&a.scene);
    let mut rng = Rng::new(0xa2);
    let mut qs = QueryStats::default();
    let s = &a.scene.spheres;
    for i in 0..s.len() {
        let c = Vec3A::from(s.center(i));
        let o = c + rng.direction() * (hi - lo).length();
        let r = ray(o, (c - o).normalize(), f32::INFINITY);
        let (hb, hf) = (a.closest1(&r, &mut qs), b.closest1(&r, &mut qs));
        assert!(
            hf.is_hit(),
            "brute force misses sphere {i}: {}",
            describe_ray(&r)
        );
        same_hit(&a, hb, &b, hf).unwrap_or_else(|e| {
            panic!(
                "sphere {i}, {}: {e} (t {} vs {})",
                describe_ray(&r),
                describe_t(hb.t),
                describe_t(hf.t)
            )
        });
    }
}

/// The wide BVH's checker must catch what it claims to: a child box that no longer holds its
/// primitives, a leaf dropped, and a slot mask with a hole.
#[test]
fn wide_bvh_validate_detects_broken_trees() {
    let a = accel(random_sphere_scene(2000, 5, false));
    let bounds = sphere_bounds(&a.scene);
    let wide = a.sphere_wide.clone().expect("wide BVH");
    wide.validate(&bounds).expect("the built wide BVH is valid");
    assert!(wide.nodes.len() > 10, "{} wide nodes", wide.nodes.len());
    let leaf_slot = |w: &bvh::wide::WideBvh| {
        w.nodes
            .iter()
            .enumerate()
            .find_map(|(i, n)| (0..8).find(|&s| n.count[s] > 0).map(|s| (i, s)))
            .unwrap()
    };
    let mut shrunk = wide.clone();
    let (i, s) = leaf_slot(&shrunk);
    shrunk.nodes[i].max[0][s] = shrunk.nodes[i].min[0][s];
    assert!(
        shrunk
            .validate(&bounds)
            .unwrap_err()
            .contains("does not contain")
    );
    let mut dropped = wide.clone();
    let (i, s) = leaf_slot(&dropped);
    dropped.nodes[i].count[s] -= 1;
    assert!(
        dropped
            .validate(&bounds)
            .unwrap_err()
            .contains("reached 0 times")
    );
    let mut holed = wide.clone();
    holed.nodes[0].slots &= !1;
    assert!(holed.validate(&bounds).unwrap_err().contains("slots"));
}

/// The wide BVH is no deeper than the binary one (the adversarial huge-sphere case that forces
/// median splits), so its stack bound holds.
#[test]
fn wide_bvh_depth_stays_within_its_stack() {
    let mut s = random_sphere_scene(5000, 9, false);
    s.spheres.push([0.0, 0.0, 0.0], 1e6, 0);
    let a = accel(s);
    let (b, w) = (
        a.sphere_bvh.as_ref().unwrap(),
        a.sphere_wide.as_ref().unwrap(),
    );
    w.validate(&sphere_bounds(&a.scene)).unwrap();
    assert!(
        w.depth <= b.depth,
        "wide depth {} > binary {}",
        w.depth,
        b.depth
    );
}
