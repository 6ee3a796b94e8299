//! `[[particles]]` files (PDB, mmCIF, XYZ, gzipped), their options and errors; `fit` framing;
//! EXR output read back with the `image` crate; the light-level warning.

use std::io::Write;
use std::path::Path;
use std::process::{Command, Output};

use wavetrace::accel::Accel;
use wavetrace::render::{self, Mode, camera, packet};
use wavetrace::scene::{self, Projection, Scene, elements, prim_id};

use crate::common::{TempDir, accel, gzip_with_a_lying_trailer, scenes_dir};

const HELIX: &str = "examples/alanine_helix.pdb";

fn wavetrace(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_wavetrace"))
        .args(args)
        .output()
        .expect("the wavetrace binary runs")
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A scene around `[[particles]]` entry `particles` (a TOML fragment without its header), with
/// two named materials: "floor" (0) and "chrome" (1).
fn scene_text(particles: &str) -> String {
    format!(
        r#"[camera]
position = [0.0, 10.0, -40.0]
look_at = [0.0, 0.0, 0.0]
vfov = 35
width = 96
height = 54
fit = true

[[materials]]
name = "floor"
kind = "diffuse"
color = [0.6, 0.6, 0.6]

[[materials]]
name = "chrome"
kind = "mirror"
color = [0.9, 0.9, 0.9]

[[lights]]
position = [-15.0, 35.0, -30.0]
intensity = 2000.0

[[particles]]
{particles}
"#
    )
}

fn load_in(dir: &Path, particles: &str) -> scene::Scene {
    scene::load_str(&scene_text(particles), "p.toml", dir).unwrap_or_else(|e| panic!("{e}"))
}

fn load_err(dir: &Path, particles: &str) -> String {
    scene::load_str(&scene_text(particles), "p.toml", dir)
        .expect_err("the scene should be refused")
        .to_string()
}

/// (element, x, y, z) of every ATOM/HETATM record, read by column as the PDB format defines.
fn pdb_records(path: &Path) -> Vec<(String, [f32; 3])> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .filter(|l| l.starts_with("ATOM  ") || l.starts_with("HETATM"))
        .map(|l| {
            let f = |a: usize, b: usize| l[a..b].trim().parse::<f32>().unwrap();
            let el = elements::canonical_symbol(l[76..78].trim()).unwrap();
            (el, [f(30, 38), f(38, 46), f(46, 54)])
        })
        .collect()
}

#[test]
fn pdb_atoms_become_spheres_with_bondi_radii_and_cpk_materials() {
    let dir = scenes_dir().join("examples");
    let s = load_in(&dir, "path = \"alanine_helix.pdb\"");
    let records = pdb_records(&dir.join("alanine_helix.pdb"));
    assert_eq!(s.spheres.len(), records.len());
    assert_eq!(records.len(), 143);
    for (i, (el, p)) in records.iter().enumerate() {
        assert_eq!(s.spheres.center(i), *p, "atom {i}");
        assert_eq!(s.spheres.r[i], elements::vdw_radius(el), "atom {i} ({el})");
        let m = s.materials[s.spheres.material[i] as usize];
        assert_eq!(m.color, elements::cpk_albedo(el), "atom {i} ({el})");
    }
    // One material per element (C, H, N, O), after the scene's two.
    assert_eq!(s.materials.len(), 2 + 4);
}

#[test]
fn particle_options_scale_override_map_and_drop() {
    let dir = scenes_dir().join("examples");
    let records = pdb_records(&dir.join("alanine_helix.pdb"));
    let hydrogens = records.iter().filter(|(e, _)| e == "H").count();
    let s = load_in(
        &dir,
        "path = \"alanine_helix.pdb\"\nradius_scale = 0.5\nradii = { o = 1.0 }\n\
         materials = { O = \"chrome\", N = 0 }\nhydrogens = false",
    );
    assert_eq!(s.spheres.len(), records.len() - hydrogens);
    let heavy: Vec<_> = records.iter().filter(|(e, _)| e != "H").collect();
    for (i, (el, _)) in heavy.iter().enumerate() {
        let (r, m) = (s.spheres.r[i], s.spheres.material[i]);
        match el.as_str() {
            "O" => assert_eq!((r, m), (0.5, 1)),
            "N" => assert_eq!((r, m), (1.55 * 0.5, 0)),
            "C" => assert_eq!(r, 1.70 * 0.5),
            other => panic!("unexpected element {other}"),
        }
    }
    // Only carbon needed a CPK material.
    assert_eq!(s.materials.len(), 3);

    let e = load_err(&dir, "path = \"alanine_helix.pdb\"\nradii = { O = -1 }");
    assert!(e.contains("particles[0]: radii.O must be positive"), "{e}");
    let e = load_err(
        &dir,
        "path = \"alanine_helix.pdb\"\nmaterials = { O = \"gold\" }",
    );
    assert!(e.contains("no material is named \"gold\""), "{e}");
    let e = load_err(&dir, "path = \"alanine_helix.pdb\"\nradii = { O2 = 1 }");
    assert!(e.contains("`O2` is not an element symbol"), "{e}");
    let e = load_err(&dir, "path = \"alanine_helix.pdb\"\nradius_scale = 0");
    assert!(e.contains("radius_scale must be positive"), "{e}");
}

/// Particle spheres are held to the limits every sphere has, on the scene's load path: a radius
/// at most 1e18 (the kernels square it in f32), whether it comes from `radii` or from
/// `radius_scale` times Bondi's, and centre ± radius within 1e18 of the origin. Before, a
/// `radius_scale` of 1e30 loaded and gave the BVH an SAH cost of NaN.
#[test]
fn particle_spheres_are_held_to_the_sphere_limits_when_loaded() {
    let dir = TempDir::new("particle-limits");
    let d = dir.path("");
    std::fs::write(dir.path("w.xyz"), "2\nwater\nO 0 0 0\nH 0.96 0 0\n").unwrap();
    std::fs::write(dir.path("far.xyz"), "1\nfar\nO 1e30 0 0\n").unwrap();
    let e = load_err(&d, "path = \"w.xyz\"\nradii = { O = 1e20 }");
    assert!(
        e.contains("particles[0]: radii.O = 1e20 is too large"),
        "{e}"
    );
    let e = load_err(&d, "path = \"w.xyz\"\nradius_scale = 1e30");
    assert!(
        e.contains("the radius of O (1.52 × radius_scale 1e30 = 1.520e30) is too large"),
        "{e}"
    );
    let e = load_err(
        &d,
        "path = \"w.xyz\"\nradii = { O = 1e-30 }\nradius_scale = 1e-30",
    );
    assert!(
        e.contains("the radius of O (1e-30 × radius_scale 1e-30) = 1e-60 rounds to 0"),
        "{e}"
    );
    let e = load_err(&d, "path = \"far.xyz\"");
    assert!(
        e.contains("the O atoms: a sphere reaches 1e30 on axis 0"),
        "{e}"
    );
    // Within the limits the same file loads: two spheres.
    let s = load_in(&d, "path = \"w.xyz\"\nradius_scale = 1e17");
    assert_eq!(s.spheres.len(), 2);
}

#[test]
fn mmcif_xyz_and_gzip_give_the_same_atoms_as_the_pdb() {
    let dir = TempDir::new("particle-formats");
    let pdb_path = scenes_dir().join(HELIX);
    let pdb_bytes = std::fs::read(&pdb_path).unwrap();
    std::fs::write(dir.path("h.pdb"), &pdb_bytes).unwrap();
    // mmCIF written by pdbtbx itself from the PDB.
    let (pdb, _) = pdbtbx::ReadOptions::new()
        .set_format(pdbtbx::Format::Pdb)
        .set_level(pdbtbx::StrictnessLevel::Loose)
        .read(s(&pdb_path))
        .unwrap();
    pdbtbx::save_mmcif(&pdb, s(&dir.path("h.cif")), pdbtbx::StrictnessLevel::Loose).unwrap();
    // XYZ written by hand.
    let records = pdb_records(&pdb_path);
    let mut xyz = format!("{}\nalanine helix\n", records.len());
    for (el, p) in &records {
        xyz.push_str(&format!("{el} {} {} {}\n", p[0], p[1], p[2]));
    }
    dir.write("h.xyz", &xyz);
    // Gzipped copies.
    for name in ["h.pdb", "h.cif", "h.xyz"] {
        let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
        gz.write_all(&std::fs::read(dir.path(name)).unwrap())
            .unwrap();
        std::fs::write(dir.path(&format!("{name}.gz")), gz.finish().unwrap()).unwrap();
    }
    let want = load_in(&dir.0, "path = \"h.pdb\"");
    for name in ["h.cif", "h.xyz", "h.pdb.gz", "h.cif.gz", "h.xyz.gz"] {
        let got = load_in(&dir.0, &format!("path = \"{name}\""));
        assert_eq!(got.spheres, want.spheres, "{name}");
        assert_eq!(got.materials, want.materials, "{name}");
    }
}

/// Each bad file: written as `name`, refused by `info` and `render` with exit 2 and a message
/// naming the scene item, the file and the line; no output file.
#[test]
fn bad_particle_files_exit_2_with_file_and_line() {
    let helix = std::fs::read_to_string(scenes_dir().join(HELIX)).unwrap();
    let head: String = helix.lines().take(8).map(|l| format!("{l}\n")).collect();
    let cif = "data_W\nloop_\n_atom_site.group_PDB\n_atom_site.id\n_atom_site.type_symbol\n\
        _atom_site.label_atom_id\n_atom_site.label_comp_id\n_atom_site.label_asym_id\n\
        _atom_site.label_seq_id\n_atom_site.Cartn_x\n_atom_site.Cartn_y\n_atom_site.Cartn_z\n\
        HETATM 1 O O HOH A 1 0.0 0.0 0.0\nHETATM 2 H H1 HOH A 1 0.757 zz 0.0\n";
    let atom9 = helix.lines().nth(8).unwrap();
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        (
            "coord.pdb",
            format!("{head}ATOM      9  HA  ALA A   1      -9.369  abcdef   2.542  1.00 10.00           H\n").into_bytes(),
            "coord.pdb:9: ATOM record: y (columns 39-46) is not a number: `abcdef`",
        ),
        (
            "short.pdb",
            format!("{head}ATOM  xx\n").into_bytes(),
            "short.pdb:9: ATOM record is 8 columns long",
        ),
        ("w.cif", cif.as_bytes().to_vec(), "w.cif:14: _atom_site.Cartn_y is not a number: `zz`"),
        // Outside the `_atom_site` loop the reader's message had been "Not a number" alone.
        (
            "cell.cif",
            cif.replacen("data_W\n", "data_W\n_cell.length_a\n  abc\n", 1)
                .replace("0.757 zz", "0.757 0.586")
                .into_bytes(),
            "cell.cif:3: _cell.length_a `abc`: not a number",
        ),
        (
            "nogroup.cif",
            cif.replace("_atom_site.group_PDB\n", "").replace("HETATM ", "").into_bytes(),
            "nogroup.cif:2: the _atom_site loop has no `_atom_site.group_PDB` column",
        ),
        (
            "tab.pdb",
            format!("{head}{}\n", atom9.replacen(" ALA", "\tALA", 1)).into_bytes(),
            "tab.pdb:9: ATOM record: a tab at column 17",
        ),
        (
            "accent.pdb",
            format!("{head}{}\n", atom9.replacen("ALA", "AL\u{c9}", 1)).into_bytes(),
            "accent.pdb:9: ATOM record: a non-ASCII byte (0xC3) at column 20",
        ),
        (
            "mac.pdb",
            helix.replace('\n', "\r").into_bytes(),
            "mac.pdb:1: a carriage return (CR) at column 67 does not end the line",
        ),
        (
            "few.xyz",
            b"3\nwater\nO 0 0 0\nH 0.757 0.586 0\n".to_vec(),
            "few.xyz:5: the header promises 3 atoms, the file ends after 2",
        ),
        ("word.xyz", b"3\nc\nO 0 0 0\nH x 0 0\n".to_vec(), "word.xyz:4: x: cannot parse `x`"),
        // (Its last four bytes are the gzip trailer's size: 16 B here. Left as the text's
        // "bage", they said 1.7 GB, which the budget refuses where memory is short.)
        (
            "broken.pdb.gz",
            b"\x1f\x8b\x08\x00garbage\x10\x00\x00\x00".to_vec(),
            "broken.pdb.gz: cannot decompress",
        ),
        ("empty.pdb", b"HEADER    NOTHING\nEND\n".to_vec(), "empty.pdb: No Atoms"),
        ("atoms.gro", b"x\n".to_vec(), "atoms.gro: unknown particle format"),
    ];
    for (name, bytes, want) in cases {
        let dir = TempDir::new("bad-particles");
        std::fs::write(dir.path(name), &bytes).unwrap();
        let scene = dir.write("scene.toml", &scene_text(&format!("path = \"{name}\"")));
        let out = dir.path("out.png");
        for cmd in ["info", "render"] {
            let o = if cmd == "info" {
                wavetrace(&["info", s(&scene)])
            } else {
                wavetrace(&["render", s(&scene), "-o", s(&out)])
            };
            let err = String::from_utf8_lossy(&o.stderr);
            assert_eq!(o.status.code(), Some(2), "{name} ({cmd}): {err}");
            assert!(
                err.contains("scene.toml:23:1: particles[0]: "),
                "{name}: {err}"
            );
            assert!(err.contains(want), "{name}: want {want:?} in\n{err}");
            assert!(!err.contains("panicked"), "{name}: {err}");
        }
        assert!(!out.exists(), "{name}: an output file was written");
    }
}

/// Records the tracer does not read (headers, remarks, crystallographic records) cannot stop a
/// PDB file, whatever they hold: each of these did, with a message about byte offsets or a field
/// error in the record.
#[test]
fn pdb_records_the_tracer_does_not_read_are_skipped() {
    let helix = std::fs::read(scenes_dir().join(HELIX)).unwrap();
    let dir = TempDir::new("skipped-records");
    for (k, extra) in [
        &b"REMARK   1 caf\xc3\xa9 \xc3\xbe\n"[..],
        b"REMARK   1 latin-1 \xfe\n",
        b"CRYST1  abc\n",
        b"SCALE1  1.0\n",
        b"ORIGX1  1.0\n",
        b"MTRIX1  1\n",
        b"SSBOND   1\n",
        b"SEQADV 1ABC\n",
        b"MODRES 1\n",
        b"ANISOU    1  N   ALA\n",
    ]
    .iter()
    .enumerate()
    {
        let mut bytes = extra.to_vec();
        bytes.extend_from_slice(&helix);
        std::fs::write(dir.path(&format!("h{k}.pdb")), &bytes).unwrap();
        let s = load_in(&dir.0, &format!("path = \"h{k}.pdb\""));
        assert_eq!(s.spheres.len(), 143, "{}", String::from_utf8_lossy(extra));
    }
    // Records trimmed of their trailing blanks (no element columns) and without an element: the
    // atom name's first letter, so the C-alphas (` CA `) are carbon, not calcium.
    let text = String::from_utf8(helix).unwrap();
    let trimmed: String = text
        .lines()
        .map(|l| match l.starts_with("ATOM  ") {
            true => format!("{}\n", &l[..66]),
            false => format!("{l}\n"),
        })
        .collect();
    dir.write("trimmed.pdb", &trimmed);
    let want = load_in(
        &scenes_dir().join("examples"),
        "path = \"alanine_helix.pdb\"",
    );
    let got = load_in(&dir.0, "path = \"trimmed.pdb\"");
    assert_eq!(got.spheres, want.spheres);
    assert_eq!(got.materials, want.materials);
}

/// A `.gz` file inflates within `--max-memory`: a file of two members, the last small, records
/// only that member's size in its trailer, which the estimate before reading takes; inflating it
/// stops where the memory budget would have refused the text.
#[test]
fn gzip_inflates_within_max_memory() {
    let dir = TempDir::new("gzip-budget");
    let bytes = gzip_with_a_lying_trailer();
    std::fs::write(dir.path("big.pdb.gz"), &bytes).unwrap();
    let scene = dir.write("scene.toml", &scene_text("path = \"big.pdb.gz\""));
    let o = wavetrace(&["info", s(&scene), "--max-memory", "8M"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("big.pdb.gz: inflates to more than 271.4 KiB, the most text that fits the memory budget (--max-memory is 8.0 MiB"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    // Within a budget that allows it, the same file renders the helix.
    let o = wavetrace(&["info", s(&scene), "--max-memory", "200M"]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(out.contains("spheres: 143 "), "{out}");
}

#[test]
fn element_keys_must_be_elements_and_unknown_file_elements_warn() {
    let dir = scenes_dir().join("examples");
    for (table, value) in [("radii", "1.0"), ("materials", "0")] {
        let e = load_err(
            &dir,
            &format!("path = \"alanine_helix.pdb\"\n{table} = {{ Qq = {value} }}"),
        );
        assert!(
            e.contains(&format!(
                "particles[0]: {table}: `Qq` is not an element symbol"
            )),
            "{e}"
        );
    }
    // Any element, also one the tables do not list.
    load_in(
        &dir,
        "path = \"alanine_helix.pdb\"\nradii = { Mo = 1.9, og = 2.0 }",
    );

    // A dummy element in the file: drawn, with one warning naming it and its count.
    let tmp = TempDir::new("unknown-elements");
    tmp.write(
        "d.xyz",
        "4\ndummies\nZz 0 0 0\nC 1.5 0 0\nZz 3 0 0\nXx 4.5 0 0\n",
    );
    let scene = tmp.write("scene.toml", &scene_text("path = \"d.xyz\""));
    for args in [
        vec!["info", s(&scene)],
        vec!["render", s(&scene), "-o", s(&tmp.path("d.png"))],
    ] {
        let o = wavetrace(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(0), "{err}");
        let warnings: Vec<&str> = err.lines().filter(|l| l.contains("warning")).collect();
        assert_eq!(warnings.len(), 1, "{err}");
        assert!(
            warnings[0].starts_with("warning: ")
                && warnings[0].contains("d.xyz: 3 atoms of elements the tracer has no radius or colour for (Zz ×2, Xx ×1)"),
            "{err}"
        );
    }
    let o = wavetrace(&["info", s(&scene)]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("spheres: 4 "));
    // The shipped example has none.
    let ok = wavetrace(&["info", s(&scenes_dir().join("examples/alanine_helix.toml"))]);
    assert!(!String::from_utf8_lossy(&ok.stderr).contains("warning"));
}

/// The pixels of the primary-hit id image that hit a sphere: (min x, max x, min y, max y).
fn hit_box(a: &Accel) -> (usize, usize, usize, usize) {
    let ids = packet::primary_ids(a);
    let w = a.scene.camera.width as usize;
    let mut b = (usize::MAX, 0, usize::MAX, 0);
    for (k, &id) in ids.iter().enumerate() {
        if id != prim_id::MISS && id & !prim_id::INDEX_MASK == prim_id::SPHERE {
            let (x, y) = (k % w, k / w);
            b = (b.0.min(x), b.1.max(x), b.2.min(y), b.3.max(y));
        }
    }
    b
}

/// After `fit`, the spheres lie inside the frame with the margin of `FIT_FILL` free on every
/// side, and touch it (within two pixels) on the tighter axis; the view direction is kept.
fn check_fit(name: &str, mut scene: Scene) {
    let before = scene.camera;
    scene.camera.fit = true;
    camera::fit(&mut scene).unwrap();
    let (w, h) = (scene.camera.width as f64, scene.camera.height as f64);
    let dir = |c: &scene::Camera| {
        let d: Vec<f64> = (0..3)
            .map(|k| (c.look_at[k] - c.position[k]) as f64)
            .collect();
        let n = d.iter().map(|x| x * x).sum::<f64>().sqrt();
        d.iter().map(|x| x / n).collect::<Vec<_>>()
    };
    let (d0, d1) = (dir(&before), dir(&scene.camera));
    assert!(
        (0..3).all(|k| (d0[k] - d1[k]).abs() < 1e-5),
        "{name}: direction {d0:?} -> {d1:?}"
    );
    let (x0, x1, y0, y1) = hit_box(&accel(scene));
    let margin = (1.0 - camera::FIT_FILL) / 2.0;
    let (mx, my) = (margin * w, margin * h);
    // Inside, with the margin (one pixel of slack for the pixel grid).
    assert!(
        x0 as f64 >= mx - 1.0 && x1 as f64 <= w - mx,
        "{name}: x {x0}..{x1} of {w}"
    );
    assert!(
        y0 as f64 >= my - 1.0 && y1 as f64 <= h - my,
        "{name}: y {y0}..{y1} of {h}"
    );
    // Filling it on the axis that limits.
    let fill_x = (x1 - x0 + 1) as f64 / w;
    let fill_y = (y1 - y0 + 1) as f64 / h;
    let want = camera::FIT_FILL - 2.0 / w.min(h);
    assert!(
        fill_x.max(fill_y) >= want,
        "{name}: fills {fill_x:.3} x {fill_y:.3}"
    );
}

#[test]
fn fit_frames_the_geometry_with_the_margin() {
    let dir = scenes_dir().join("examples");
    let helix = load_in(&dir, "path = \"alanine_helix.pdb\"");
    check_fit("helix, perspective", helix.clone());
    let mut tall = helix.clone();
    (tall.camera.width, tall.camera.height) = (40, 120);
    check_fit("helix, portrait", tall);
    let mut ortho = helix.clone();
    ortho.camera.projection = Projection::Orthographic { view_height: 1.0 };
    check_fit("helix, orthographic", ortho);
    // A scene far from the origin and seen from above: still framed.
    let mut far = helix;
    for x in &mut far.spheres.cx {
        *x += 1e4;
    }
    far.camera.position = [1e4, 100.0, 1.0];
    far.camera.look_at = [1e4, 0.0, 0.0];
    check_fit("helix at x = 1e4, from above", far);
    // Planes do not count; no finite geometry is an error.
    let mut planes_only = crate::equivalence::random_scene_500();
    planes_only.spheres = Default::default();
    let e = camera::fit(&mut planes_only).unwrap_err();
    assert!(e.contains("no spheres or triangles"), "{e}");
}

/// Hard case: a field of view near 180°. The fitted eye closes on the sphere that bounds the
/// frame (a gap of 1/(2·t²), t = FIT_FILL·tan(vfov/2), for one unit sphere), and at 179.9° it
/// would sit about four units of f32 rounding from its surface, where the f32 image and the f64
/// reference's disagree on 60 of 2,304 primary rays: refused. At 179.5° the gap is 1.2e-5 and
/// the fit is kept, the eye outside the sphere.
#[test]
fn fit_refuses_an_eye_within_rounding_of_a_surface() {
    let camera = |vfov: &str| {
        format!(
            "[camera]\nposition = [0.0, 2.0, -10.0]\nlook_at = [0.0, 0.0, 0.0]\nvfov = {vfov}\n\
             width = 64\nheight = 36\n\n[[materials]]\nkind = \"diffuse\"\n\
             color = [0.5, 0.5, 0.5]\n\n"
        )
    };
    let text = |vfov: &str| {
        format!(
            "{}[[spheres]]\ncenter = [0.0, 0.0, 0.0]\nradius = 1.0\nmaterial = 0\n",
            camera(vfov)
        )
    };
    let fitted = |vfov: &str| {
        let mut sc = scene::load_str(&text(vfov), "t.toml", Path::new("/nonexistent")).unwrap();
        camera::fit(&mut sc).map(|()| sc.camera.position)
    };
    for vfov in ["179.9", "179.99999"] {
        let e = fitted(vfov).unwrap_err();
        assert!(
            e.contains("from the surface of a sphere at [0, 0, 0] (radius 1), within f32 rounding"),
            "{e}"
        );
        assert!(e.contains("is too wide to fit this scene"), "{e}");
    }
    let p = fitted("179.5").unwrap();
    let d = p.iter().map(|&x| (x as f64).powi(2)).sum::<f64>().sqrt();
    assert!(
        d > 1.0 + 4e-6 && d < 1.0 + 2e-5,
        "eye at {d} from the centre"
    );
    // A square facing the camera: its face, not its vertices (about 1.4 away), comes within
    // rounding of the eye, at 5e-7 for 179.9999°.
    let dir = TempDir::new("fit-quad");
    std::fs::write(
        dir.path("q.obj"),
        "v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nf 1 2 3\nf 1 3 4\n",
    )
    .unwrap();
    let quad = |vfov: &str| {
        let text = format!(
            "{}[[meshes]]\nobj = \"q.obj\"\nmaterial = 0\n",
            camera(vfov).replace(
                "position = [0.0, 2.0, -10.0]",
                "position = [0.0, 0.0, -10.0]"
            )
        );
        let mut sc = scene::load_str(&text, "t.toml", &dir.path("")).unwrap();
        camera::fit(&mut sc).map(|()| sc.camera.position)
    };
    let e = quad("179.9999").unwrap_err();
    assert!(
        e.contains("from a triangle with a vertex at [-1, -1, 0], within f32 rounding"),
        "{e}"
    );
    let p = quad("170").unwrap();
    assert!(p[2] < -0.05, "eye at {p:?}");
}

#[test]
fn fit_flag_on_the_command_line_reframes() {
    // whitted.toml's camera sees its spheres small; --fit makes them fill the frame.
    let dir = TempDir::new("fit-cli");
    let out = dir.path("o.png");
    let scene = scenes_dir().join("whitted.toml");
    let o = wavetrace(&["info", s(&scene), "--fit"]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let plain = wavetrace(&["info", s(&scene)]);
    let camera_line = |o: &Output| {
        String::from_utf8_lossy(&o.stdout)
            .lines()
            .find(|l| l.starts_with("camera:"))
            .unwrap()
            .to_string()
    };
    assert_ne!(camera_line(&o), camera_line(&plain));
    let r = wavetrace(&[
        "render",
        s(&scene),
        "--fit",
        "--width",
        "40",
        "--height",
        "30",
        "-o",
        s(&out),
        "-q",
    ]);
    assert_eq!(
        r.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
}

#[test]
fn exr_reads_back_to_the_pfm_floats() {
    let dir = TempDir::new("exr");
    let scene = scenes_dir().join("examples/alanine_helix.toml");
    let (pfm, exr) = (dir.path("o.pfm"), dir.path("o.exr"));
    for out in [&pfm, &exr] {
        let o = wavetrace(&[
            "render",
            s(&scene),
            "--width",
            "64",
            "--height",
            "36",
            "-q",
            "-o",
            s(out),
        ]);
        assert_eq!(
            o.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
    let want = wavetrace::output::image::decode_pfm(&std::fs::read(&pfm).unwrap()).unwrap();
    let got = image::open(&exr)
        .expect("the image crate reads our EXR")
        .to_rgb32f();
    assert_eq!((got.width(), got.height()), (want.width, want.height));
    let mut lit = 0;
    for (k, p) in got.pixels().enumerate() {
        let w = want.pixels[k];
        assert!(
            (0..3).all(|c| p.0[c].to_bits() == w[c].to_bits()),
            "pixel {k}: exr {:?}, pfm {w:?}",
            p.0
        );
        lit += (w[0] > 0.1) as usize;
    }
    assert!(lit > 100, "the image is nearly black");
}

#[test]
fn light_level_warning_names_the_light_and_a_fix() {
    let dir = TempDir::new("light-level");
    // The helix (Å scale) lit by the README's old `intensity = 100` from 50 Å: near-black.
    let text = scene_text(&format!("path = \"{}\"", s(&scenes_dir().join(HELIX))))
        .replace("intensity = 2000.0", "intensity = 100.0");
    let scene = dir.write("dark.toml", &text);
    for args in [
        vec!["info", s(&scene)],
        vec!["render", s(&scene), "-o", s(&dir.path("d.png"))],
    ] {
        let o = wavetrace(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(0), "{err}");
        assert!(
            err.contains("warning: lights[0]:") && err.contains("almost black"),
            "{err}"
        );
        assert!(err.contains("intensity = "), "{err}");
    }
    // The shipped example is lit well: no warning.
    let ok = wavetrace(&["info", s(&scenes_dir().join("examples/alanine_helix.toml"))]);
    assert!(!String::from_utf8_lossy(&ok.stderr).contains("warning"));
}

#[test]
fn samples_and_projection_values_are_checked() {
    let dir = TempDir::new("samples");
    let base = scene_text(&format!("path = \"{}\"", s(&scenes_dir().join(HELIX))));
    let cases = [
        (
            "fit = true",
            "fit = true\n[render]\nsamples = 0",
            "render: samples must be in 1..=256, got 0",
        ),
        (
            "fit = true",
            "projection = \"orthographic\"",
            "an orthographic camera needs view_height",
        ),
        (
            "fit = true",
            "fit = true\nprojection = \"orthographic\"\nview_height = -1",
            "view_height must be positive",
        ),
        (
            "fit = true",
            "fit = true\nview_height = 3",
            "view_height applies to projection = \"orthographic\" only",
        ),
        ("vfov = 35\n", "", "missing field `vfov`"),
    ];
    for (from, to, want) in cases {
        let text = base.replacen(from, to, 1);
        let e = scene::load_str(&text, "p.toml", &dir.0)
            .expect_err(want)
            .to_string();
        assert!(e.contains(want), "want {want:?} in {e}");
    }
    let o = wavetrace(&[
        "info",
        s(&scenes_dir().join("whitted.toml")),
        "--samples",
        "257",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--samples must be in 1..=256, got 257"));
    // An orthographic camera with fit needs no view_height, and renders.
    let text = base.replacen("fit = true", "fit = true\nprojection = \"orthographic\"", 1);
    let mut s = scene::load_str(&text, "p.toml", &dir.0).unwrap();
    camera::fit(&mut s).unwrap();
    let (fb, _) = render::render(&accel(s), Mode::Packet, &|| {});
    assert!(fb.pixels.iter().any(|p| p[0] > 0.1));
}
