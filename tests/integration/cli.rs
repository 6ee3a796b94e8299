//! The `wavetrace` binary as a user runs it: exit codes, messages that name what was wrong and
//! where, no output file after bad input, and the reports of `render`, `info` and `compare`.

use std::collections::BTreeSet;
use std::path::Path;
use std::process::{Command, Output};

use crate::common::{TempDir, scenes_dir};

fn wavetrace(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_wavetrace"))
        .args(args)
        .output()
        .expect("the wavetrace binary runs")
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn shipped(name: &str) -> String {
    scenes_dir().join(name).display().to_string()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Exit code 2, every `needle` in stderr, and the directory holds exactly `files` afterwards (no
/// output, no leftover temporary file).
fn assert_bad_input(o: &Output, needles: &[&str], dir: &TempDir, files: &[&str]) {
    let err = stderr(o);
    assert_eq!(
        o.status.code(),
        Some(2),
        "want exit 2; stderr:\n{err}\nstdout:\n{}",
        stdout(o)
    );
    for n in needles {
        assert!(err.contains(n), "stderr lacks {n:?}:\n{err}");
    }
    let want: BTreeSet<String> = files.iter().map(|f| f.to_string()).collect();
    assert_eq!(dir.listing(), want, "files left in {}", dir.0.display());
}

/// A valid scene; the tests break one line at a time. Line numbers matter: see the comments.
const BASE: &str = r#"[camera]
position = [0.0, 2.0, -10.0]
look_at = [0.0, 1.0, 0.0]
up = [0.0, 1.0, 0.0]
vfov = 40.0
width = 32
height = 18

[[materials]]
kind = "diffuse"
color = [0.8, 0.1, 0.1]

[[lights]]
position = [5.0, 10.0, -5.0]
intensity = 100.0

[[spheres]]
center = [0.0, 1.0, 0.0]
radius = 1.0
material = 0

[[spheres]]
center = [2.0, 1.0, 0.0]
radius = 0.5
material = 0
"#;

/// Line 17 opens `spheres[0]`, line 22 `spheres[1]`, line 13 `lights[0]`; the camera is line 1.
fn replace(from: &str, to: &str) -> String {
    assert_eq!(BASE.matches(from).count(), 1, "{from:?} must be unique");
    BASE.replace(from, to)
}

/// Renders `scene_text` (written as `scene.toml`) to `out.png` and checks it is refused.
fn render_refuses(test: &str, scene_text: &str, needles: &[&str]) {
    let dir = TempDir::new(test);
    let scene = dir.write("scene.toml", scene_text);
    let out = dir.path("out.png");
    let o = wavetrace(&["render", s(&scene), "-o", s(&out)]);
    let scene_name = scene.display().to_string();
    let mut all = vec![scene_name.as_str()];
    all.extend_from_slice(needles);
    assert_bad_input(&o, &all, &dir, &["scene.toml"]);
    assert!(!out.exists());
}

#[test]
fn base_scene_renders() {
    // The control for every `render_refuses` below: the unbroken scene is accepted.
    let dir = TempDir::new("base");
    let scene = dir.write("scene.toml", BASE);
    let out = dir.path("out.png");
    let o = wavetrace(&["render", s(&scene), "-o", s(&out), "--quiet"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(out.exists());
    assert_eq!(
        dir.listing(),
        ["out.png", "scene.toml"].map(String::from).into()
    );
}

#[test]
fn malformed_toml_names_line_and_column() {
    // Line 24, `radius = 0.5 ]`: the stray bracket is column 14.
    render_refuses(
        "syntax",
        &replace("radius = 0.5\n", "radius = 0.5 ]\n"),
        &[":24:14:", "radius = 0.5 ]"],
    );
}

#[test]
fn nan_value_is_rejected() {
    render_refuses(
        "nan",
        &replace("radius = 0.5\n", "radius = nan\n"),
        &[":22:1:", "spheres[1]", "radius must be finite"],
    );
}

#[test]
fn inf_value_is_rejected() {
    render_refuses(
        "inf",
        &replace("intensity = 100.0", "intensity = inf"),
        &[":13:1:", "lights[0]", "intensity must be finite"],
    );
}

#[test]
fn non_positive_radius_is_rejected() {
    for (i, r) in ["0.0", "-0.5"].iter().enumerate() {
        render_refuses(
            &format!("radius{i}"),
            &replace("radius = 0.5\n", &format!("radius = {r}\n")),
            &[":22:1:", "spheres[1]", "radius must be positive"],
        );
    }
}

#[test]
fn unknown_material_index_is_rejected() {
    let text = BASE.replacen("material = 0", "material = 3", 1);
    render_refuses(
        "material",
        &text,
        &[
            ":17:1:",
            "spheres[0]",
            "material 3 does not exist",
            "1 material",
        ],
    );
}

#[test]
fn zero_length_up_is_rejected() {
    render_refuses(
        "up0",
        &replace("up = [0.0, 1.0, 0.0]", "up = [0.0, 0.0, 0.0]"),
        &[":1:1:", "camera", "up must not be zero-length"],
    );
}

#[test]
fn nan_up_is_rejected() {
    render_refuses(
        "upnan",
        &replace("up = [0.0, 1.0, 0.0]", "up = [0.0, nan, 0.0]"),
        &["camera", "up[1] must be finite"],
    );
}

#[test]
fn look_at_equal_to_position_is_rejected() {
    render_refuses(
        "lookat",
        &replace("look_at = [0.0, 1.0, 0.0]", "look_at = [0.0, 2.0, -10.0]"),
        &[
            "camera",
            "look_at equals position",
            "view direction is undefined",
        ],
    );
}

#[test]
fn vfov_0_and_180_are_rejected() {
    for v in ["0", "180"] {
        render_refuses(
            &format!("vfov{v}"),
            &replace("vfov = 40.0", &format!("vfov = {v}")),
            &["camera", "vfov must be in (0, 180)", &format!("got {v}")],
        );
    }
}

#[test]
fn width_0_in_scene_is_rejected() {
    render_refuses(
        "width0",
        &replace("width = 32", "width = 0"),
        &["camera", "width must be in 1..=16384, got 0"],
    );
}

#[test]
fn height_16385_in_scene_is_rejected() {
    render_refuses(
        "height",
        &replace("height = 18", "height = 16385"),
        &["camera", "height must be in 1..=16384, got 16385"],
    );
}

#[test]
fn huge_generator_count_says_how_much_memory_it_needs() {
    // 1e10 spheres at ~100 bytes each is ~1 TB: refused before anything is allocated. Either
    // the loader's per-generator budget (`FILE:27:1: generators[0] (field): count ... would need
    // about ...`) or the CLI's preflight estimate (`FILE: this render would need about ...`)
    // may catch it; both name the file and the memory.
    let generator = "\n[[generators]]\nkind = \"field\"\ncount = 10_000_000_000\n\
                     mirror_fraction = 0.0\ndiffuse_materials = [0]\n";
    let start = std::time::Instant::now();
    render_refuses(
        "generator",
        &format!("{BASE}{generator}"),
        &["would need about", "B", "available"],
    );
    assert!(
        start.elapsed().as_secs() < 30,
        "the refusal was not immediate"
    );
}

#[test]
fn bad_sphere_list_line_names_file_and_line() {
    let cases = [
        (
            "fields.txt",
            "0 0 0 1 0\n1 2 3\n",
            "fields.txt:2:",
            "expected 5 fields",
        ),
        (
            "number.txt",
            "0 0 0 1 0\n\n1 2 x 1 0\n",
            "number.txt:3:",
            "z: cannot parse `x` as a number",
        ),
    ];
    for (list, text, at, what) in cases {
        let dir = TempDir::new("list");
        dir.write(list, text);
        let scene = dir.write(
            "scene.toml",
            &format!("{BASE}\n[[sphere_lists]]\npath = \"{list}\"\n"),
        );
        let out = dir.path("out.png");
        let o = wavetrace(&["render", s(&scene), "-o", s(&out)]);
        assert_bad_input(
            &o,
            &["sphere_lists[0]", at, what],
            &dir,
            &["scene.toml", list],
        );
    }
}

#[test]
fn missing_scene_file_is_named() {
    let dir = TempDir::new("missing");
    let scene = dir.path("absent.toml");
    let out = dir.path("out.png");
    let o = wavetrace(&["render", s(&scene), "-o", s(&out)]);
    assert_bad_input(&o, &["cannot read scene file", s(&scene)], &dir, &[]);
}

#[test]
fn device_as_scene_file_is_refused_not_read_forever() {
    // /dev/zero never ends: reading it would hang and fill memory.
    let dir = TempDir::new("devzero");
    let out = dir.path("out.png");
    let o = wavetrace(&["render", "/dev/zero", "-o", s(&out)]);
    assert_bad_input(&o, &["/dev/zero", "not a regular file"], &dir, &[]);
}

#[test]
fn device_as_sphere_list_is_refused_not_read_forever() {
    let dir = TempDir::new("devzero-list");
    let scene = dir.path("s.toml");
    std::fs::write(
        &scene,
        "[camera]\nposition = [0.0, 0.0, 0.0]\nlook_at = [0.0, 0.0, 1.0]\nvfov = 40.0\n\
         width = 4\nheight = 4\n[[materials]]\nkind = \"diffuse\"\ncolor = [1.0, 1.0, 1.0]\n\
         [[sphere_lists]]\npath = \"/dev/zero\"\n",
    )
    .unwrap();
    let out = dir.path("out.png");
    let o = wavetrace(&["render", s(&scene), "-o", s(&out)]);
    assert_bad_input(
        &o,
        &["sphere_lists[0]", "/dev/zero", "not a regular file"],
        &dir,
        &["s.toml"],
    );
}

#[test]
fn unknown_flag_is_a_usage_error() {
    let dir = TempDir::new("flag");
    let out = dir.path("out.png");
    let o = wavetrace(&["render", &shipped("whitted.toml"), "--bogus", "-o", s(&out)]);
    assert_bad_input(&o, &["--bogus"], &dir, &[]);
}

#[test]
fn width_0_override_is_rejected() {
    let dir = TempDir::new("override");
    let out = dir.path("out.png");
    let o = wavetrace(&[
        "render",
        &shipped("whitted.toml"),
        "--width",
        "0",
        "-o",
        s(&out),
    ]);
    assert_bad_input(&o, &["--width 0", "between 1 and 16384"], &dir, &[]);
    let o = wavetrace(&[
        "render",
        &shipped("whitted.toml"),
        "--height",
        "16385",
        "-o",
        s(&out),
    ]);
    assert_bad_input(&o, &["--height 16385"], &dir, &[]);
}

#[test]
fn unwritable_output_is_refused_before_rendering() {
    let o = wavetrace(&[
        "render",
        &shipped("whitted.toml"),
        "-o",
        "/nonexistent-dir/x.png",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("/nonexistent-dir/x.png") && stderr(&o).contains("cannot write"),
        "{}",
        stderr(&o)
    );
    // Nothing was loaded or rendered: the scene and resolution lines come after the check.
    assert!(stdout(&o).is_empty(), "{}", stdout(&o));
    assert!(!Path::new("/nonexistent-dir").exists());
}

#[test]
fn output_path_that_is_a_directory_is_refused() {
    let dir = TempDir::new("isdir");
    std::fs::create_dir(dir.path("x.png")).unwrap();
    let o = wavetrace(&[
        "render",
        &shipped("whitted.toml"),
        "-o",
        s(&dir.path("x.png")),
    ]);
    assert_bad_input(&o, &["x.png", "directory"], &dir, &["x.png"]);
}

#[test]
fn unsupported_output_extension_is_refused() {
    let dir = TempDir::new("jpg");
    let out = dir.path("out.jpg");
    let o = wavetrace(&["render", &shipped("whitted.toml"), "-o", s(&out)]);
    assert_bad_input(&o, &["out.jpg", "unsupported output format"], &dir, &[]);
}

/// Width and height from a PNG's signature and IHDR chunk.
fn png_size(bytes: &[u8]) -> (u32, u32) {
    assert!(bytes.len() > 33, "too short for a PNG");
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "PNG signature");
    assert_eq!(&bytes[12..16], b"IHDR", "first chunk");
    let be = |i: usize| u32::from_be_bytes(bytes[i..i + 4].try_into().unwrap());
    assert_eq!(be(8), 13, "IHDR length");
    (be(16), be(20))
}

/// The number printed just before `suffix` in `text` (e.g. `"2304 primary"`).
fn number_before(text: &str, suffix: &str) -> f64 {
    let end = text
        .find(suffix)
        .unwrap_or_else(|| panic!("{suffix:?} not in:\n{text}"));
    let head = text[..end].trim_end();
    let start = head
        .rfind(|c: char| !(c.is_ascii_digit() || c == '.' || c == 'e' || c == '-'))
        .map_or(0, |p| p + 1);
    head[start..]
        .parse()
        .unwrap_or_else(|_| panic!("no number before {suffix:?} in:\n{text}"))
}

#[test]
fn render_writes_png_and_reports_counts_times_and_rays() {
    let dir = TempDir::new("render");
    for mode in [None, Some("packet"), Some("reference"), Some("reference64")] {
        let out = dir.path("x.png");
        let mut args = vec![
            "render".to_string(),
            shipped("whitted.toml"),
            "--width".into(),
            "64".into(),
            "--height".into(),
            "36".into(),
            "-o".into(),
            out.display().to_string(),
        ];
        if let Some(m) = mode {
            args.extend(["--mode".into(), m.into()]);
        }
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = wavetrace(&args);
        let text = stdout(&o);
        assert!(o.status.success(), "{mode:?}: {}", stderr(&o));
        assert_eq!(
            png_size(&std::fs::read(&out).unwrap()),
            (64, 36),
            "{mode:?}"
        );
        assert_eq!(dir.listing(), ["x.png".to_string()].into(), "{mode:?}");
        for needle in [
            "64x36",
            "7 spheres",
            "1 planes",
            "6 materials",
            "2 lights",
            "primary:",
            "bounce1:",
            "Mrays/s",
            &format!("mode {}", mode.unwrap_or("packet")),
        ] {
            assert!(text.contains(needle), "{mode:?}: no {needle:?} in:\n{text}");
        }
        // The four phases, in order, each with a time in milliseconds.
        let time = text
            .lines()
            .find(|l| l.starts_with("time:"))
            .expect("a time line");
        let phases: Vec<&str> = time["time:".len()..].split(',').map(str::trim).collect();
        assert_eq!(phases.len(), 4, "{time}");
        for (got, want) in phases.iter().zip(["load", "build", "render", "write"]) {
            let ms = got
                .strip_prefix(want)
                .and_then(|r| r.strip_suffix(" ms"))
                .unwrap_or_else(|| panic!("{want}: {time}"));
            assert!(ms.trim().parse::<f64>().unwrap() >= 0.0, "{time}");
        }
        // Rays per class add up to the total, and one primary ray per pixel.
        let total = number_before(&text, " total");
        let primary = number_before(&text, " primary,");
        let shadow = number_before(&text, " shadow,");
        let reflection = number_before(&text, " reflection)");
        assert_eq!(primary, 64.0 * 36.0, "{text}");
        assert!(shadow > 0.0 && reflection > 0.0, "{text}");
        assert_eq!(total, primary + shadow + reflection, "{text}");
        assert!(number_before(&text, " Mrays/s") > 0.0, "{text}");
        std::fs::remove_file(&out).unwrap();
    }
}

#[test]
fn render_writes_pfm_of_the_right_size() {
    let dir = TempDir::new("pfm");
    let out = dir.path("x.pfm");
    let o = wavetrace(&[
        "render",
        &shipped("whitted.toml"),
        "--width",
        "64",
        "--height",
        "36",
        "--quiet",
        "-o",
        s(&out),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).is_empty(), "--quiet printed:\n{}", stdout(&o));
    let bytes = std::fs::read(&out).unwrap();
    let header = b"PF\n64 36\n-1.0\n";
    assert_eq!(&bytes[..header.len()], header);
    assert_eq!(bytes.len(), header.len() + 64 * 36 * 3 * 4);
    let floats = bytes[header.len()..]
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes(c.try_into().unwrap()));
    assert!(floats.clone().all(|v| v.is_finite() && v >= 0.0));
    assert!(floats.clone().any(|v| v > 0.0));
}

#[test]
fn info_prints_counts_lights_camera_and_memory() {
    let o = wavetrace(&["info", &shipped("whitted.toml")]);
    let text = stdout(&o);
    assert!(o.status.success(), "{}", stderr(&o));
    for needle in [
        "spheres: 7 (3 diffuse, 4 mirror)",
        "planes: 1 (1 diffuse, 0 mirror)",
        "materials: 6",
        "lights: 2",
        "at [5.0, 8.0, -6.0]",
        "camera: at [0.0, 2.5, -10.0]",
        "vfov 40",
        "640x360",
        "max depth 8",
        "bytes per sphere",
    ] {
        assert!(text.contains(needle), "no {needle:?} in:\n{text}");
    }
    // memory: scene S bytes, BVH B bytes (..), total T bytes, P bytes per sphere
    let memory = text
        .lines()
        .find(|l| l.starts_with("memory:"))
        .expect("a memory line");
    let scene = number_before(memory, " bytes, BVH");
    let bvh = number_before(memory, " bytes (");
    let total = number_before(&memory[memory.find("total ").expect("a total")..], " bytes");
    let per_sphere = number_before(memory, " bytes per sphere");
    assert!(scene > 0.0 && bvh > 0.0, "{memory}");
    assert_eq!(total, scene + bvh, "{memory}");
    assert!((per_sphere - total / 7.0).abs() <= 0.05, "{memory}");
}

#[test]
fn compare_reports_speed_error_and_writes_heatmap() {
    let dir = TempDir::new("compare");
    let out = dir.path("diff.png");
    let o = wavetrace(&[
        "compare",
        &shipped("whitted.toml"),
        "--width",
        "64",
        "--height",
        "36",
        "-o",
        s(&out),
    ]);
    let text = stdout(&o);
    assert!(o.status.success(), "{}", stderr(&o));
    for needle in [
        "speedup",
        "max abs error",
        "mean abs error",
        "PSNR",
        "pixels differ",
        "%",
        "by more than 1",
        "primary hits:",
        "mismatches",
        "wrote heatmap",
    ] {
        assert!(text.contains(needle), "no {needle:?} in:\n{text}");
    }
    assert!(number_before(&text, "x\n") > 0.0, "speedup: {text}");
    assert_eq!(png_size(&std::fs::read(&out).unwrap()), (64, 36));
    assert_eq!(dir.listing(), ["diff.png".to_string()].into());
}

#[test]
fn compare_rejects_negative_max_error() {
    let dir = TempDir::new("maxerr");
    let out = dir.path("diff.png");
    // `--max-error=-1` reaches the program's own check.
    let o = wavetrace(&[
        "compare",
        &shipped("whitted.toml"),
        "--max-error=-1",
        "-o",
        s(&out),
    ]);
    assert_bad_input(&o, &["--max-error -1", "must be >= 0"], &dir, &[]);
    // `--max-error -1` is refused as well; clap reads `-1` as a flag.
    let o = wavetrace(&[
        "compare",
        &shipped("whitted.toml"),
        "--max-error",
        "-1",
        "-o",
        s(&out),
    ]);
    assert_bad_input(&o, &["-1"], &dir, &[]);
    let o = wavetrace(&["compare", &shipped("whitted.toml"), "--max-error", "nan"]);
    assert_bad_input(&o, &["must be >= 0"], &dir, &[]);
}

#[test]
fn compare_max_error_0_fails_exactly_when_an_error_is_printed() {
    // whitted.toml differs from the f64 reference in the last bits; a scene with no geometry is
    // the background everywhere in every precision.
    let dir = TempDir::new("check");
    let empty = dir.write(
        "empty.toml",
        "[camera]\nposition = [0.0, 0.0, 0.0]\nlook_at = [0.0, 0.0, 1.0]\nvfov = 40\n\
         width = 16\nheight = 9\n[render]\nbackground = [0.25, 0.5, 0.75]\n",
    );
    let whitted = shipped("whitted.toml");
    let mut codes = Vec::new();
    for scene in [whitted.as_str(), s(&empty)] {
        let o = wavetrace(&[
            "compare",
            scene,
            "--width",
            "64",
            "--height",
            "36",
            "--max-error",
            "0",
            "--against",
            "reference64",
        ]);
        let text = stdout(&o);
        let max = number_before(&text, ", mean abs error");
        let code = o.status.code();
        assert_eq!(
            code,
            Some(if max > 0.0 { 1 } else { 0 }),
            "{scene}: max abs error {max}\n{text}\n{}",
            stderr(&o)
        );
        if max > 0.0 {
            assert!(stderr(&o).contains("exceeds --max-error"), "{}", stderr(&o));
        }
        codes.push(code);
    }
    // Both branches were taken.
    assert_eq!(codes, [Some(1), Some(0)]);
}

/// Issue 13 item 5: an extra element of a 3-vector was silently dropped (a NaN or a string in the
/// fourth place too). Every 3-vector has exactly 3 elements; the error names the line.
#[test]
fn vector_with_extra_elements_is_refused() {
    for (from, to) in [
        ("center = [0.0, 1.0, 0.0]", "center = [0.0, 1.0, 0.0, 99]"),
        ("color = [0.8, 0.1, 0.1]", "color = [0.8, 0.1, 0.1, nan]"),
        ("color = [0.8, 0.1, 0.1]", "color = [0.8, 0.1, 0.1, \"x\"]"),
        ("up = [0.0, 1.0, 0.0]", "up = [0.0, 1.0, 0.0, 0.0]"),
    ] {
        render_refuses(
            "extra-elements",
            &replace(from, to),
            &["invalid length 4, expected an array of exactly 3 numbers"],
        );
    }
    render_refuses(
        "too-few-elements",
        &replace("center = [0.0, 1.0, 0.0]", "center = [0.0, 1.0]"),
        &["invalid length 2, expected an array of exactly 3 numbers"],
    );
}

/// Issue 13 item 8: a material colour of 1e20 made NaN pixels between facing mirrors, and 0–255
/// colours silently clamped to white. A colour is a reflectance in [0, 1]; integers up to 255 get
/// the divide-by-255 hint.
#[test]
fn material_colour_above_1_is_refused_with_a_255_hint() {
    let c = "color = [0.8, 0.1, 0.1]";
    render_refuses(
        "colour-1e20",
        &replace(c, "color = [1e20, 1e20, 1e20]"),
        &["materials[0]: color[0] = 100000000000000000000 is above 1"],
    );
    render_refuses(
        "colour-255",
        &replace(c, "color = [204, 51, 0]"),
        &["is above 1", "divide by 255: [0.800, 0.200, 0.000]"],
    );
    // A light's colour is not a reflectance: above 1 stays accepted.
    let dir = TempDir::new("light-colour");
    let text = replace(
        "intensity = 100.0",
        "intensity = 100.0\ncolor = [2.0, 2.0, 2.0]",
    );
    let scene = dir.write("scene.toml", &text);
    let o = wavetrace(&["info", s(&scene)]);
    assert!(o.status.success(), "{}", stderr(&o));
}

/// Issue 13: `bench --builds 0` silently did one build; it is refused as `--frames 0` is.
#[test]
fn bench_builds_0_is_refused() {
    let o = wavetrace(&["bench", &shipped("whitted.toml"), "--builds", "0"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("--builds 0: must be between 1 and 10000"),
        "{}",
        stderr(&o)
    );
}

/// `bench --json`'s class figures come from as many instrumented frames as `--frames`, at most
/// five (each class's time their median), and every class that traced rays has a time and a
/// throughput that agree with its ray count.
#[test]
fn bench_class_figures_come_from_up_to_five_instrumented_frames() {
    // `bench --json` of whitted.toml at 64×36 with one build, `frames` frames, in `mode`.
    let bench = |frames: &str, mode: &str| {
        let scene = shipped("whitted.toml");
        let args = ["bench", &scene, "--frames", frames, "--builds", "1"];
        let size = ["--width", "64", "--height", "36", "--mode", mode, "--json"];
        let o = wavetrace(&[&args[..], &size[..]].concat());
        assert!(o.status.success(), "{}", stderr(&o));
        serde_json::from_slice::<serde_json::Value>(&o.stdout).expect("JSON on stdout")
    };
    for (frames, expected) in [("2", 2), ("7", 5)] {
        let j = bench(frames, "packet");
        assert_eq!(j["frames"].as_u64(), frames.parse().ok(), "{j}");
        assert_eq!(j["class_frames"], expected, "{j}");
        let classes = j["classes"].as_array().expect("classes");
        assert!(classes.len() >= 2, "{j}");
        for c in classes.iter().filter(|c| c["rays"].as_u64() > Some(0)) {
            let (ms, mrays) = (
                c["ms"].as_f64().unwrap(),
                c["mrays_per_s"].as_f64().unwrap(),
            );
            let rays = c["rays"].as_f64().unwrap();
            assert!(ms > 0.0, "{c}");
            // Mrays/s = rays / (ms · 1000), to the rounding of the two divisions.
            assert!((mrays * ms * 1e3 / rays - 1.0).abs() < 1e-9, "{c}");
        }
    }
    // The reference modes have no instrumented frames and no class times.
    let j = bench("1", "reference");
    assert_eq!(j["class_frames"], 0, "{j}");
    assert!(j["classes"][0]["ms"].is_null(), "{j}");
}

/// `info` names the sphere grid the packet queries walk, and `--no-grid` builds none; where
/// there is no grid it says why.
#[test]
fn info_names_the_sphere_grid_and_no_grid_builds_none() {
    let scene = shipped("dense_field_100k.toml");
    let o = wavetrace(&["info", &scene]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stdout(&o).contains("sphere grid: 142x5x142 cells"),
        "{}",
        stdout(&o)
    );
    let o = wavetrace(&["info", &scene, "--no-grid"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stdout(&o).contains("sphere grid: none (the packet queries walk the BVH): --no-grid")
            && stdout(&o).contains("grid build 0.0 ms"),
        "{}",
        stdout(&o)
    );
    // A declined grid names the rule it failed.
    let o = wavetrace(&["info", &shipped("whitted.toml")]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stdout(&o).contains(
            "sphere grid: none (the packet queries walk the BVH): 7 spheres, fewer than 64"
        ),
        "{}",
        stdout(&o)
    );
}
