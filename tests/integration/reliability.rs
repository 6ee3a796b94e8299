//! Reliability under bad input and hostile conditions: the fuzz regression corpus, memory limits,
//! unwritable outputs, Ctrl-C, and bit-identical results whatever the thread count.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use wavetrace::render::{self, Framebuffer, Mode, Stats};
use wavetrace::scene::{self, Spheres};

use crate::common::{TempDir, accel, scenes_dir, shipped_scene};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_wavetrace"))
}

fn million() -> String {
    scenes_dir()
        .join("million_spheres.toml")
        .display()
        .to_string()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

// ---------------------------------------------------------------------------------------------
// Fuzz regressions.

fn regression_inputs(target: &str) -> Vec<(PathBuf, Vec<u8>)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fuzz_regressions")
        .join(target);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    assert!(!files.is_empty(), "{}: no regression inputs", dir.display());
    files
        .into_iter()
        .map(|p| {
            let bytes = std::fs::read(&p).unwrap();
            (p, bytes)
        })
        .collect()
}

/// Runs `f` on every input, collecting the names of those that panic, so one run names them all.
fn assert_no_panics(target: &str, f: impl Fn(&[u8])) {
    let mut panicked = Vec::new();
    for (path, bytes) in regression_inputs(target) {
        if std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| f(&bytes))).is_err() {
            panicked.push(path.display().to_string());
        }
    }
    assert!(panicked.is_empty(), "inputs that panic: {panicked:#?}");
}

/// Each file is an input the `scene_toml` fuzz target found (or a hand-written hard case), fed
/// the way the target feeds it: the loader returns Ok or Err, never panics.
#[test]
fn fuzz_regressions_scene_toml_return_without_panic() {
    assert_no_panics("scene_toml", |bytes| {
        let Ok(text) = std::str::from_utf8(bytes) else {
            return;
        };
        if wavetrace::scene::load::fuzz_input_is_bounded(text) {
            let _ = scene::load_str(text, "fuzz.toml", Path::new("/nonexistent-fuzz-base"));
        }
    });
}

/// As above for `sphere_list`: the first byte picks the material count (0..=7).
#[test]
fn fuzz_regressions_sphere_list_return_without_panic() {
    assert_no_panics("sphere_list", |bytes| {
        let Some((&first, rest)) = bytes.split_first() else {
            return;
        };
        let Ok(text) = std::str::from_utf8(rest) else {
            return;
        };
        let mut out = Spheres::default();
        let _ =
            scene::sphere_list::parse_sphere_list(text, "fuzz.txt", (first & 7) as usize, &mut out);
    });
}

/// As above for `obj`: the OBJ parser returns a mesh whose faces index its vertices, or an error.
/// `index_out_of_range.obj` must be an error.
#[test]
fn fuzz_regressions_obj_return_without_panic() {
    assert_no_panics("obj", |bytes| {
        if let Ok(mesh) = scene::mesh::parse_obj(bytes, "fuzz.obj") {
            let n = mesh.positions.len();
            assert!(
                mesh.faces
                    .iter()
                    .all(|f| f.iter().all(|&v| (v as usize) < n))
            );
        }
    });
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fuzz_regressions/obj");
    let bad = "index_out_of_range.obj";
    let bytes = std::fs::read(dir.join(bad)).unwrap();
    assert!(
        scene::mesh::parse_obj(&bytes, bad).is_err(),
        "{bad} must be refused"
    );
    let ok = std::fs::read(dir.join("triangle.obj")).unwrap();
    assert_eq!(
        scene::mesh::parse_obj(&ok, "triangle.obj")
            .unwrap()
            .faces
            .len(),
        1
    );
}

/// As above for `scene_render`: a scene that loads builds a valid BVH and renders an 8×8 image
/// in both paths without a panic.
#[test]
fn fuzz_regressions_scene_render_return_without_panic() {
    assert_no_panics("scene_render", |bytes| {
        let Ok(text) = std::str::from_utf8(bytes) else {
            return;
        };
        if !wavetrace::scene::load::fuzz_input_is_bounded(text) {
            return;
        }
        let Ok(mut s) = scene::load_str(text, "fuzz.toml", Path::new("/nonexistent-fuzz-base"))
        else {
            return;
        };
        if s.spheres.len() > 2000 {
            return;
        }
        s.camera.width = s.camera.width.min(8);
        s.camera.height = s.camera.height.min(8);
        s.settings.max_depth = s.settings.max_depth.min(4);
        let a = accel(s);
        if let Some(bvh) = &a.sphere_bvh {
            bvh.validate(&wavetrace::accel::sphere_bounds(&a.scene))
                .expect("BVH invariants");
        }
        for mode in [Mode::Packet, Mode::Reference] {
            let _ = render::render(&a, mode, &|| {});
        }
    });
}

// ---------------------------------------------------------------------------------------------
// Limits and failures.

/// `--max-memory` below the million-sphere scene's estimate refuses it at once, before the
/// generator allocates, naming both numbers, with exit code 2 and no output file.
#[test]
fn max_memory_below_estimate_is_refused_before_loading() {
    let dir = TempDir::new("max-memory");
    let out = dir.0.join("x.png");
    let start = Instant::now();
    let o = bin()
        .args(["render", &million(), "-o", out.to_str().unwrap()])
        .args(["--max-memory", "64M"])
        .output()
        .unwrap();
    let elapsed = start.elapsed();
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(e.contains("would need about 199.5 MiB"), "{e}");
    assert!(e.contains("--max-memory is 64.0 MiB"), "{e}");
    assert!(e.contains("1000000 spheres × 176 B"), "{e}");
    // Generating a million spheres alone takes longer than this on two cores.
    assert!(elapsed < Duration::from_millis(500), "took {elapsed:?}");
    assert!(dir.entries().is_empty(), "{:?}", dir.entries());
}

/// A bad `--max-memory` value is a usage error naming the accepted forms.
#[test]
fn max_memory_value_must_be_a_size() {
    let o = bin()
        .args(["info", &million(), "--max-memory", "lots"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("expected a size in bytes, such as 1000000, 512M or 2G"));
}

/// An output whose directory does not exist, or whose parent is a file, fails before the scene
/// is even loaded: far sooner than the million-sphere load, BVH and render would take.
#[test]
fn unwritable_output_fails_before_the_render_starts() {
    let dir = TempDir::new("unwritable");
    std::fs::write(dir.0.join("file"), b"").unwrap();
    std::fs::create_dir(dir.0.join("d.png")).unwrap();
    for out in [
        dir.0.join("missing/x.png"),
        dir.0.join("file/x.png"),
        dir.0.join("d.png"),
    ] {
        let start = Instant::now();
        let o = bin()
            .args(["render", &million(), "-o", out.to_str().unwrap()])
            .output()
            .unwrap();
        let elapsed = start.elapsed();
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{e}");
        assert!(
            e.contains("cannot write output") || e.contains("is a directory"),
            "{e}"
        );
        assert!(elapsed < Duration::from_millis(300), "took {elapsed:?}");
    }
    assert_eq!(dir.entries(), ["d.png", "file"]);
}

/// SIGINT during a long render (the million-sphere scene at 4096×4096, several seconds on two
/// cores): the process exits promptly with code 130, says so, and leaves neither the output nor a
/// temporary file. The signal goes 0.5 s after the scene has loaded (the `resolution:` line), so
/// it lands in the BVH build or the render however loaded the machine is.
#[test]
fn ctrl_c_during_render_leaves_no_output_file() {
    use std::io::{BufRead, BufReader};
    let dir = TempDir::new("ctrl-c");
    let out = dir.0.join("x.png");
    let mut child = bin()
        .args(["render", &million(), "-o", out.to_str().unwrap()])
        .args(["--width", "4096", "--height", "4096"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let loaded = lines
        .by_ref()
        .map_while(|l| l.ok())
        .any(|l| l.starts_with("resolution:"));
    assert!(loaded, "the render never started");
    std::thread::sleep(Duration::from_millis(500));
    let sent = Instant::now();
    let kill = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if sent.elapsed() > Duration::from_secs(5) {
            let _ = child.kill();
            panic!("still running 5 s after SIGINT");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let e = {
        use std::io::Read;
        let mut s = String::new();
        child.stderr.take().unwrap().read_to_string(&mut s).unwrap();
        s
    };
    assert_eq!(status.code(), Some(130), "{status:?}: {e}");
    assert!(
        e.contains("error: interrupted;") && e.contains("was not written"),
        "{e}"
    );
    assert!(dir.entries().is_empty(), "left behind: {:?}", dir.entries());
}

// ---------------------------------------------------------------------------------------------
// Determinism.

fn render_on(threads: usize, mode: Mode, a: &wavetrace::accel::Accel) -> (Framebuffer, Stats) {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(|| render::render(a, mode, &|| {}))
}

fn pixel_bits(fb: &Framebuffer) -> Vec<[u32; 3]> {
    fb.pixels.iter().map(|p| p.map(f32::to_bits)).collect()
}

/// The framebuffer bits and every ray and packet counter are identical on 1, 2 and 7 threads and
/// on a repeated run, for the packet path and both references. 7 threads do not divide the 5
/// bands of a 72-row image evenly, so the work is split differently on each pool.
#[test]
fn images_and_ray_counts_are_identical_across_thread_counts_and_runs() {
    for name in ["whitted.toml", "hundred_spheres.toml"] {
        let a = accel(shipped_scene(name, 96, 72));
        for mode in [Mode::Packet, Mode::Reference, Mode::Reference64] {
            let (fb0, s0) = render_on(1, mode, &a);
            assert!(s0.total_rays() > 0);
            for threads in [1, 2, 7, 7] {
                let (fb, s) = render_on(threads, mode, &a);
                let what = format!("{name} {} on {threads} threads", mode.name());
                assert!(pixel_bits(&fb) == pixel_bits(&fb0), "{what}: image differs");
                assert_eq!(s.rays, s0.rays, "{what}: rays");
                assert_eq!(s.shadow_rays, s0.shadow_rays, "{what}: shadow rays");
                assert_eq!(s.packets, s0.packets, "{what}: packets");
                assert_eq!(
                    s.shadow_packets, s0.shadow_packets,
                    "{what}: shadow packets"
                );
                assert_eq!(s.queries, s0.queries, "{what}: query counters");
            }
        }
    }
}
