//! Triangle meshes: watertightness of the Woop–Benthin–Wald kernels in both widths, interpolated
//! and flat normals, "no triangle work without triangles", the triangle BVH, and OBJ errors.

use std::collections::HashMap;
use std::process::Command;

use glam::Vec3A;
use wavetrace::accel::{Accel, QueryStats, SphereSearch, triangle_bounds};
use wavetrace::bvh::BuildParams;
use wavetrace::geometry::triangle;
use wavetrace::geometry::{Ray1, RayPacket8};
use wavetrace::render::{packet, reference};
use wavetrace::scene::{self, Scene, prim_id};

use crate::common::{Rng, TempDir};
use crate::common::{accel, scene_from};

const HEADER: &str = r#"
[camera]
position = [0.0, 1.0, -6.0]
look_at = [0.0, 0.5, 0.0]
vfov = 40
width = 48
height = 32

[[materials]]
kind = "diffuse"
color = [0.8, 0.8, 0.8]

[[lights]]
position = [3.0, 6.0, -4.0]
intensity = 60.0
"#;

/// A closed icosphere, moved off the origin and rotated so that no coordinate is special.
fn icosphere_scene(subdivisions: u32, shading: &str) -> Scene {
    scene_from(&format!(
        "{HEADER}
[[meshes]]
kind = \"icosphere\"
subdivisions = {subdivisions}
radius = 1.3
rotate = [17.0, 31.0, -9.0]
translate = [0.3, 0.7, 0.2]
material = 0
shading = \"{shading}\"
"
    ))
}

fn v(p: [f32; 3]) -> Vec3A {
    Vec3A::from_array(p)
}

/// Points on the shared edges of a closed mesh, vertices included (`steps + 1` per edge), each
/// with the faces that share it (two for an edge point, the whole fan for a vertex).
fn edge_points(s: &Scene, steps: usize) -> Vec<(Vec3A, Vec<usize>)> {
    let t = &s.triangles;
    let mut edges: HashMap<(u32, u32), Vec<usize>> = HashMap::new();
    let mut fans: HashMap<u32, Vec<usize>> = HashMap::new();
    for i in 0..t.len() {
        let ids = [t.v0[i], t.v1[i], t.v2[i]];
        for k in 0..3 {
            let (a, b) = (ids[k], ids[(k + 1) % 3]);
            edges.entry((a.min(b), a.max(b))).or_default().push(i);
            fans.entry(a).or_default().push(i);
        }
    }
    let mut keys: Vec<_> = edges.keys().copied().collect();
    keys.sort_unstable();
    let mut out = Vec::new();
    for (a, b) in keys {
        let faces = &edges[&(a, b)];
        assert_eq!(faces.len(), 2, "the mesh must be closed");
        let (pa, pb) = (v(t.position(a)), v(t.position(b)));
        out.push((pa, fans[&a].clone()));
        for j in 1..steps {
            let f = j as f32 / steps as f32;
            out.push((pa + (pb - pa) * f, faces.clone()));
        }
    }
    out
}

/// Whether every face in `faces` faces `origin` clearly (cosine above 0.05): then a ray from
/// `origin` at a point they share crosses the surface there and is not a grazing silhouette ray,
/// which may legitimately miss.
fn seen_from_front(s: &Scene, faces: &[usize], origin: Vec3A) -> bool {
    faces.iter().all(|&i| {
        let n = triangle::geometric_normal1::<f32>(&s.triangles, i);
        let to = (origin - v(s.triangles.corners(i)[0])).normalize();
        n.dot(to) > 0.05
    })
}

/// Traces the rays `origin → target` through `closest1::<f32>` and, eight at a time, through
/// `closest8`; returns the leaks of each (rays that hit nothing), described.
fn leaks(accel: &Accel, rays: &[Ray1<f32>]) -> (Vec<String>, Vec<String>) {
    let mut stats = QueryStats::default();
    let mut scalar = Vec::new();
    let mut packet = Vec::new();
    for (k, r) in rays.iter().enumerate() {
        if accel.closest1(r, &mut stats).prim == prim_id::MISS {
            scalar.push(format!("ray {k}: {:?} dir {:?}", r.origin, r.dir));
        }
    }
    for (c, chunk) in rays.chunks(8).enumerate() {
        let mut lanes = [chunk[0]; 8];
        lanes[..chunk.len()].copy_from_slice(chunk);
        let bits = (1u32 << chunk.len()) - 1;
        let hit = accel.closest8(&RayPacket8::from_rays(&lanes, bits), &mut stats);
        for lane in 0..chunk.len() {
            if hit.lane(lane).prim == prim_id::MISS {
                let r = &chunk[lane];
                packet.push(format!(
                    "ray {}: {:?} dir {:?}",
                    c * 8 + lane,
                    r.origin,
                    r.dir
                ));
            }
        }
    }
    (scalar, packet)
}

fn aimed(origin: Vec3A, target: Vec3A) -> Ray1<f32> {
    Ray1 {
        origin,
        dir: (target - origin).normalize(),
        tmax: f32::INFINITY,
    }
}

#[track_caller]
fn assert_no_leaks(label: &str, accel: &Accel, rays: &[Ray1<f32>]) {
    let (scalar, packet) = leaks(accel, rays);
    assert!(
        scalar.is_empty() && packet.is_empty(),
        "{label}: {} of {} rays leaked in closest1, {} in closest8; first: {:?} / {:?}",
        scalar.len(),
        rays.len(),
        packet.len(),
        scalar.first(),
        packet.first()
    );
}

/// Rays from a grid of origins (axes and diagonals around `center`, so every dominant axis and
/// sign is used) at the shared edges and vertices of `a`'s closed mesh.
fn grid_rays(a: &Accel, center: Vec3A) -> Vec<Ray1<f32>> {
    let points = edge_points(&a.scene, 8);
    let mut origins = Vec::new();
    for x in [-1.0f32, 0.0, 1.0] {
        for y in [-1.0f32, 0.0, 1.0] {
            for z in [-1.0f32, 0.0, 1.0] {
                if (x, y, z) != (0.0, 0.0, 0.0) {
                    origins.push(center + Vec3A::new(x, y, z).normalize() * 4.0);
                }
            }
        }
    }
    let s = &a.scene;
    origins
        .iter()
        .flat_map(|&o| {
            points
                .iter()
                .filter(move |(_, faces)| seen_from_front(s, faces, o))
                .map(move |(p, _)| aimed(o, *p))
        })
        .collect()
}

#[test]
fn rays_at_shared_edges_and_vertices_of_closed_icosphere_never_leak() {
    let a = accel(icosphere_scene(2, "smooth"));
    let rays = grid_rays(&a, Vec3A::new(0.3, 0.7, 0.2));
    assert!(rays.len() > 20_000, "{} rays", rays.len());
    assert_no_leaks("moved and rotated icosphere", &a, &rays);
}

#[test]
fn axis_aligned_rays_at_vertices_of_untransformed_icosphere_never_leak() {
    // At the origin and unrotated, the icosahedron's vertices have zero coordinates and rays from
    // the axes meet them with edge functions that round to exactly 0: the case the paper's
    // double-precision fallback is for (not implemented; zeros count as inside).
    let a = accel(scene_from(&format!(
        "{HEADER}\n[[meshes]]\nkind = \"icosphere\"\nsubdivisions = 1\nmaterial = 0\n"
    )));
    let mut rays = grid_rays(&a, Vec3A::ZERO);
    for (p, _) in edge_points(&a.scene, 1) {
        for k in 0..3 {
            let mut o = p;
            o[k] = if p[k] >= 0.0 { 5.0 } else { -5.0 };
            let mut d = Vec3A::ZERO;
            d[k] = if p[k] >= 0.0 { -1.0 } else { 1.0 };
            rays.push(Ray1 {
                origin: o,
                dir: d,
                tmax: f32::INFINITY,
            });
        }
    }
    assert_no_leaks("untransformed icosphere", &a, &rays);
}

#[test]
fn rays_from_random_origins_at_icosphere_edges_never_leak() {
    let a = accel(icosphere_scene(1, "flat"));
    let points = edge_points(&a.scene, 16);
    let center = Vec3A::new(0.3, 0.7, 0.2);
    let mut rng = Rng::new(0x6d65_7368);
    let mut rays = Vec::new();
    while rays.len() < 60_000 {
        let o = center + rng.direction() * rng.range(1.5, 40.0);
        let (p, faces) = &points[rng.below(points.len())];
        if seen_from_front(&a.scene, faces, o) {
            rays.push(aimed(o, *p));
        }
    }
    assert_no_leaks("random origins", &a, &rays);
}

#[test]
fn packet_and_scalar_triangle_kernels_agree_bit_for_bit() {
    let a = accel(icosphere_scene(1, "smooth"));
    let points = edge_points(&a.scene, 5);
    let mut rng = Rng::new(7);
    let mut stats = QueryStats::default();
    for chunk in points.chunks(8).filter(|c| c.len() == 8) {
        let rays: [Ray1<f32>; 8] = std::array::from_fn(|k| {
            let o = Vec3A::new(0.3, 0.7, 0.2) + rng.direction() * rng.range(1.5, 9.0);
            aimed(o, chunk[k].0 + rng.direction() * 0.05)
        });
        let hit = a.closest8(&RayPacket8::from_rays(&rays, 0xff), &mut stats);
        for (k, r) in rays.iter().enumerate() {
            let h = a.closest1(r, &mut stats);
            let p = hit.lane(k);
            assert_eq!((h.prim, h.t.to_bits()), (p.prim, p.t.to_bits()), "{r:?}");
        }
    }
}

/// A ray from outside straight at point `target` of face `i`.
fn ray_at(s: &Scene, i: usize, target: Vec3A) -> Ray1<f32> {
    let n = triangle::geometric_normal1::<f32>(&s.triangles, i);
    aimed(target + n * 3.0, target)
}

#[test]
fn interpolated_normal_at_a_vertex_is_that_vertex_normal() {
    let s = icosphere_scene(1, "smooth");
    let t = &s.triangles;
    for i in 0..t.len() {
        for (k, vid) in [t.v0[i], t.v1[i], t.v2[i]].into_iter().enumerate() {
            let mut b = [0.0f64; 3];
            b[k] = 1.0;
            let n = triangle::interpolated_normal1::<f64>(t, i, b).unwrap();
            let want = t.normal(vid);
            for c in 0..3 {
                assert!((n[c] - want[c] as f64).abs() < 1e-7, "face {i} vertex {k}");
            }
        }
    }
    // The barycentrics the shading recomputes put weight 1 on the vertex a ray is aimed at.
    let c = t.corners(0);
    let b = triangle::barycentrics1::<f64>(&ray_at_f64(&s, 0, c[1]), t, 0);
    assert!(
        (b[1] - 1.0).abs() < 1e-6 && b[0].abs() < 1e-6 && b[2].abs() < 1e-6,
        "{b:?}"
    );
}

fn ray_at_f64(s: &Scene, i: usize, target: [f32; 3]) -> Ray1<f64> {
    let r = ray_at(s, i, v(target));
    Ray1 {
        origin: r.origin.as_dvec3(),
        dir: r.dir.as_dvec3(),
        tmax: f64::INFINITY,
    }
}

#[test]
fn interpolated_normal_at_the_centroid_is_the_normalized_mean() {
    let s = icosphere_scene(1, "smooth");
    let t = &s.triangles;
    for i in 0..t.len() {
        let c = t.corners(i);
        let centroid = (v(c[0]) + v(c[1]) + v(c[2])) / 3.0;
        let r = ray_at(&s, i, centroid);
        let (n, _) = triangle::normals1(&r, t, i);
        let mean = (v(t.normal(t.v0[i])) + v(t.normal(t.v1[i])) + v(t.normal(t.v2[i]))) / 3.0;
        let mean = mean.normalize();
        // Facing the ray, which comes from outside, so the outward mean is kept.
        assert!((n - mean).length() < 1e-5, "face {i}: {n} vs {mean}");
        let b = triangle::barycentrics1(&r, t, i);
        assert!(
            b.iter().all(|x| (x - 1.0 / 3.0).abs() < 1e-4),
            "face {i}: {b:?}"
        );
    }
}

#[test]
fn flat_shading_gives_the_face_normal_facing_the_ray() {
    let s = icosphere_scene(1, "flat");
    let t = &s.triangles;
    for i in 0..t.len() {
        let c = t.corners(i);
        let geo = (v(c[1]) - v(c[0])).cross(v(c[2]) - v(c[0])).normalize();
        let target = v(c[0]) * 0.2 + v(c[1]) * 0.3 + v(c[2]) * 0.5;
        let r = ray_at(&s, i, target);
        let (n, g) = triangle::normals1(&r, t, i);
        assert_eq!(n, g, "face {i}: flat shading uses the geometric normal");
        assert!((n - geo).length() < 1e-6, "face {i}: {n} vs {geo}");
        // From the inside the same face shows its normal flipped to face the ray.
        let inside = aimed(Vec3A::new(0.3, 0.7, 0.2), target);
        let (n_in, _) = triangle::normals1(&inside, t, i);
        assert!((n_in + geo).length() < 1e-6, "face {i} from inside: {n_in}");
    }
}

#[test]
fn a_scene_without_triangles_does_no_triangle_work() {
    let plain = scene_from(&format!(
        "{HEADER}\n[[spheres]]\ncenter = [0.0, 0.5, 0.0]\nradius = 0.5\nmaterial = 0\n"
    ));
    let a = accel(plain);
    assert!(a.triangle_bvh.is_none());
    let (_, ps) = packet::render(&a, &|| {});
    let (_, rs) = reference::render::<f32>(&a, &|| {});
    assert_eq!(ps.queries.triangle_tests, 0, "packet path");
    assert_eq!(rs.queries.triangle_tests, 0, "reference path");
    let with = accel(icosphere_scene(1, "smooth"));
    let (_, ps) = packet::render(&with, &|| {});
    let (_, rs) = reference::render::<f32>(&with, &|| {});
    assert!(ps.queries.triangle_tests > 0 && rs.queries.triangle_tests > 0);
}

#[test]
fn triangle_bvh_validates_and_matches_brute_force() {
    for sub in [0, 2, 3] {
        let a = accel(icosphere_scene(sub, "smooth"));
        let bvh = a.triangle_bvh.as_ref().expect("a triangle BVH");
        bvh.validate(&triangle_bounds(&a.scene))
            .unwrap_or_else(|e| panic!("subdivisions {sub}: {e}"));
        let b = Accel::new(
            a.scene.clone(),
            SphereSearch::BruteForce,
            BuildParams::default(),
        );
        let mut rng = Rng::new(sub as u64 + 1);
        let mut stats = QueryStats::default();
        for _ in 0..2000 {
            let o = rng.direction() * rng.range(1.5, 6.0);
            let r = aimed(o, rng.direction() * 0.8);
            let (h1, h2) = (a.closest1(&r, &mut stats), b.closest1(&r, &mut stats));
            assert_eq!((h1.t.to_bits(), h1.prim), (h2.t.to_bits(), h2.prim));
            let sr = Ray1 { tmax: 3.0, ..r };
            assert_eq!(a.occluded1(&sr, &mut stats), b.occluded1(&sr, &mut stats));
        }
    }
}

#[test]
fn torus_and_obj_meshes_load_with_their_sizes() {
    let s = scene_from(&format!(
        "{HEADER}
[[meshes]]
kind = \"torus\"
segments = 12
rings = 6
material = 0

[[meshes]]
obj = \"meshes/mirror_quad.obj\"
material = 0
shading = \"flat\"
"
    ));
    assert_eq!(s.triangles.len(), 2 * 12 * 6 + 2);
    assert_eq!(s.triangles.meshes.len(), 2);
}

// ----- errors ----------------------------------------------------------------------------------

fn obj_scene(obj: &str) -> String {
    format!("{HEADER}\n[[meshes]]\nobj = \"{obj}\"\nmaterial = 0\n")
}

#[track_caller]
fn expect_obj_error(test: &str, obj_text: Option<&str>, needles: &[&str]) {
    let tmp = TempDir::new(test);
    let dir = tmp.0.clone();
    if let Some(text) = obj_text {
        std::fs::write(dir.join("m.obj"), text).unwrap();
    }
    let e = scene::load_str(&obj_scene("m.obj"), "t.toml", &dir)
        .expect_err("the mesh should have been rejected");
    assert_eq!(e.exit_code(), 2);
    let msg = e.to_string();
    assert!(msg.starts_with("t.toml:"), "{msg}");
    assert!(msg.contains("meshes[0]"), "{msg}");
    assert!(msg.contains(&dir.join("m.obj").display().to_string()) || obj_text.is_some());
    for n in needles {
        assert!(msg.contains(n), "{n:?} not in: {msg}");
    }
}

#[test]
fn missing_obj_is_an_input_error_naming_the_path() {
    expect_obj_error("missing", None, &["cannot read OBJ file", "m.obj"]);
}

/// A malformed OBJ line is named with its file and line (`tobj`'s own message had neither
/// line nor value: "malformed OBJ file m.obj: position parse error").
#[test]
fn malformed_obj_is_an_input_error_naming_the_path_and_line() {
    expect_obj_error(
        "malformed",
        Some("v 0 0 0\nv 1 0 zero\nv 0 1 0\nf 1 2 3\n"),
        &[
            "OBJ file ",
            "m.obj:2: a vertex needs 3 numbers, found `1 0 zero`",
        ],
    );
}

#[test]
fn obj_face_index_out_of_range_is_an_error() {
    expect_obj_error(
        "index",
        Some("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 7\n"),
        &["m.obj"],
    );
}

/// A vertex or normal that is not a finite f32 is refused with the OBJ file and its line (the
/// message had named neither: `meshes[0]: vertex 1 is not finite`). `1e39` is finite as text
/// but `tobj` reads it as an f32, inf.
#[test]
fn obj_non_finite_vertex_or_normal_is_an_error_naming_its_line() {
    for (obj, want) in [
        (
            "v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n",
            "m.obj:2: a vertex coordinate is not a finite number within f32 range: `nan`",
        ),
        (
            "v 0 0 0\nv 1 0 0\nv 0 inf 0\nf 1 2 3\n",
            "m.obj:3: a vertex coordinate is not a finite number within f32 range: `inf`",
        ),
        (
            "v 0 0 0\nv 1 0 0\nv 0 1 -1e39 # far\nf 1 2 3\n",
            "m.obj:3: a vertex coordinate is not a finite number within f32 range: `-1e39`",
        ),
        (
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 NaN\nf 1//1 2//1 3//1\n",
            "m.obj:4: a normal coordinate is not a finite number within f32 range: `NaN`",
        ),
    ] {
        expect_obj_error("nan", Some(obj), &[want]);
    }
}

#[test]
fn obj_without_faces_is_an_error() {
    expect_obj_error("empty", Some("v 0 0 0\n"), &["has no faces", "m.obj"]);
}

#[test]
fn degenerate_obj_faces_load_without_nan_normals() {
    let tmp = TempDir::new("degenerate");
    let dir = tmp.0.clone();
    // Face 2 is collinear; vertex 4 only belongs to it.
    let obj = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 2 0 0\nf 1 2 3\nf 1 2 4\n";
    std::fs::write(dir.join("m.obj"), obj).unwrap();
    let s = scene::load_str(&obj_scene("m.obj"), "t.toml", &dir).unwrap();
    let t = &s.triangles;
    assert!(t.nx.iter().chain(&t.ny).chain(&t.nz).all(|c| c.is_finite()));
    assert_eq!(t.normal(0), [0.0, 0.0, 1.0]);
}

#[test]
fn mesh_with_both_obj_and_kind_is_an_error() {
    let text = format!("{HEADER}\n[[meshes]]\nobj = \"a.obj\"\nkind = \"torus\"\nmaterial = 0\n");
    let e = scene::load_str(&text, "t.toml", std::path::Path::new("/nonexistent")).unwrap_err();
    assert!(e.to_string().contains("either `obj` or `kind`"), "{e}");
}

#[test]
fn cli_render_with_missing_obj_exits_2_naming_the_path() {
    let tmp = TempDir::new("cli");
    let dir = tmp.0.clone();
    let scene_path = dir.join("s.toml");
    std::fs::write(&scene_path, obj_scene("no_such_mesh.obj")).unwrap();
    let out_png = dir.join("out.png");
    let out = Command::new(env!("CARGO_BIN_EXE_wavetrace"))
        .args(["render", scene_path.to_str().unwrap(), "-o"])
        .arg(&out_png)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("no_such_mesh.obj"), "{stderr}");
    assert!(!out_png.exists(), "no output on bad input");
}

#[test]
fn triangle_kernels_leave_inactive_nan_lanes_untouched() {
    use wavetrace::geometry::Hit8;
    use wavetrace::simd;
    let a = accel(icosphere_scene(1, "smooth"));
    let t = &a.scene.triangles;
    let good = aimed(Vec3A::new(0.3, 0.7, -5.0), Vec3A::new(0.3, 0.7, 0.2));
    let nan = Ray1 {
        origin: Vec3A::splat(f32::NAN),
        dir: Vec3A::splat(f32::NAN),
        tmax: f32::NAN,
    };
    let rays: [Ray1<f32>; 8] = std::array::from_fn(|k| if k % 2 == 0 { good } else { nan });
    let p = RayPacket8::from_rays(&rays, 0b0101_0101);
    let pre = triangle::TriRay8::new(p.origin, p.dir);
    let start_t = simd::from_array([7.0, -3.0, 7.0, -3.0, 7.0, -3.0, 7.0, -3.0]);
    let mut hit = Hit8::miss(start_t);
    let mut blocked = simd::mask_none();
    for i in 0..t.len() {
        triangle::intersect8(&p, &pre, t, i, &mut hit);
        blocked = simd::or(blocked, triangle::occluded8(&p, &pre, t, i));
    }
    for lane in 0..8 {
        let h = hit.lane(lane);
        if lane % 2 == 1 {
            assert_eq!((h.t, h.prim), (-3.0, prim_id::MISS), "inactive lane {lane}");
            assert_eq!(
                simd::mask_bits(blocked) & (1 << lane),
                0,
                "inactive lane {lane}"
            );
        } else {
            assert_ne!(
                h.prim,
                prim_id::MISS,
                "active lane {lane} hits the icosphere"
            );
        }
    }
}

#[test]
fn packet_queries_match_scalar_on_the_mesh_scene() {
    let a = crate::equivalence::shipped("meshes.toml");
    let mut rng = Rng::new(0x6d31);
    let (lo, hi) = (Vec3A::new(-4.0, -0.5, -5.0), Vec3A::new(4.0, 3.5, 4.0));
    let mut rays = Vec::new();
    for _ in 0..4096 {
        let tmax = if rng.unit() < 0.5 {
            f32::INFINITY
        } else {
            rng.range(0.1, 6.0)
        };
        rays.push(Ray1 {
            origin: rng.point_in(lo, hi),
            dir: rng.direction(),
            tmax,
        });
    }
    // Rays aimed at the triangles' vertices and edges, from random points.
    let t = &a.scene.triangles;
    for _ in 0..4096 {
        let i = rng.below(t.len());
        let c = t.corners(i);
        let f = rng.unit();
        let target = v(c[0]) + (v(c[1]) - v(c[0])) * f;
        rays.push(aimed(rng.point_in(lo, hi), target));
    }
    let tally = crate::equivalence::compare_queries(a, &rays).unwrap_or_else(|e| panic!("{e}"));
    assert!(tally.hits > 1000 && tally.occluded > 100, "{tally:?}");
}

#[test]
fn mesh_parameter_errors_name_the_mesh_and_the_key() {
    let cases = [
        (
            "kind = \"icosphere\"\nsubdivisions = 9",
            "subdivisions must be at most 8",
        ),
        (
            "kind = \"icosphere\"\nradius = -1.0",
            "radius must be positive",
        ),
        (
            "kind = \"icosphere\"\nsegments = 8",
            "`segments` does not apply to an icosphere",
        ),
        ("kind = \"torus\"\nrings = 2", "rings must be 3 to 4096"),
        ("kind = \"torus\"\nscale = 0.0", "scale must be positive"),
        (
            "kind = \"torus\"\ntranslate = [0.0, nan, 0.0]",
            "translate[1] must be finite",
        ),
        ("kind = \"cube\"", "unknown variant"),
        ("kind = \"torus\"\nshading = \"phong\"", "unknown variant"),
        ("kind = \"torus\"\ncolour = 1", "unknown field"),
        ("radius = 1.0", "expected `obj"),
    ];
    for (body, needle) in cases {
        let text = format!("{HEADER}\n[[meshes]]\nmaterial = 0\n{body}\n");
        let e = scene::load_str(&text, "t.toml", std::path::Path::new("/nonexistent"))
            .expect_err(body)
            .to_string();
        assert!(e.starts_with("t.toml:"), "{body}: {e}");
        assert!(e.contains(needle), "{body}: {needle:?} not in {e}");
    }
}

#[test]
fn secondary_rays_off_a_far_translated_smooth_mesh_do_not_rehit_it() {
    // Convex mesh: a ray leaving a face outwards can only be blocked by that face itself (acne).
    use wavetrace::geometry::offset::offset1;
    use wavetrace::scene::OffsetMode;
    let s = scene_from(&format!(
        "{HEADER}\n[[meshes]]\nkind = \"icosphere\"\nsubdivisions = 2\nradius = 0.5\ntranslate = [1000.0, -700.0, 300.0]\nmaterial = 0\n"
    ));
    let a = accel(s);
    let center = Vec3A::new(1000.0, -700.0, 300.0);
    let mut rng = Rng::new(99);
    let mut stats = QueryStats::default();
    let mut tested = 0;
    for _ in 0..4000 {
        let r = aimed(
            center + rng.direction() * 3.0,
            center + rng.direction() * 0.1,
        );
        let hit = a.closest1(&r, &mut stats);
        assert_ne!(hit.prim, prim_id::MISS);
        let i = (hit.prim & prim_id::INDEX_MASK) as usize;
        let p = r.origin + r.dir * hit.t;
        let (_, geo) = triangle::normals1(&r, &a.scene.triangles, i);
        let dir = rng.direction();
        if dir.dot(geo) <= 0.05 {
            continue;
        }
        let origin = offset1::<f32>(
            p,
            geo,
            wavetrace::geometry::offset::hit_scale1(&a.scene, &r, &hit),
            OffsetMode::Scaled,
        );
        let out = Ray1 {
            origin,
            dir,
            tmax: 10.0f32,
        };
        assert!(!a.occluded1(&out, &mut stats), "re-hit from face {i}");
        tested += 1;
    }
    assert!(tested > 1000);
}

#[test]
fn smooth_obj_uses_the_files_normals_normalized_and_rotated() {
    let tmp = TempDir::new("normals");
    let dir = tmp.0.clone();
    let obj = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 2\nvn 0 3 3\nvn 1 0 1\nf 1//1 2//2 3//3\n";
    std::fs::write(dir.join("m.obj"), obj).unwrap();
    let text =
        format!("{HEADER}\n[[meshes]]\nobj = \"m.obj\"\nrotate = [0.0, 0.0, 90.0]\nmaterial = 0\n");
    let s = scene::load_str(&text, "t.toml", &dir).unwrap();
    let t = &s.triangles;
    let h = std::f32::consts::FRAC_1_SQRT_2;
    // Rz(90) maps (x, y, z) to (−y, x, z).
    let want = [[0.0, 0.0, 1.0], [-h, 0.0, h], [0.0, h, h]];
    for (k, w) in want.iter().enumerate() {
        let n = v(t.normal(k as u32));
        assert!((n - v(*w)).length() < 1e-6, "vertex {k}: {n} vs {w:?}");
    }
}
