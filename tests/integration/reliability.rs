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

/// `wavetrace info SCENE ARGS…`, which must be refused (exit 2): its stderr.
fn info_refused(scene: &Path, args: &[&str]) -> String {
    let o = bin().arg("info").arg(scene).args(args).output().unwrap();
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    e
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

/// A termination signal (`kill -SIG`) during a long render (the million-sphere scene at
/// 4096×4096, several seconds on two cores): the process exits promptly with code 130, says so on
/// a line of its own (no empty line first: stderr is a pipe, so no progress bar was drawn), and
/// leaves neither the output nor a temporary file. The signal goes 0.5 s after the scene has
/// loaded (the `resolution:` line), so it lands in the BVH build or the render however loaded the
/// machine is.
fn signal_during_render_leaves_no_output_file(signal: &str) {
    use std::io::{BufRead, BufReader};
    let dir = TempDir::new(&format!("signal-{signal}"));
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
        .args([&format!("-{signal}"), &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if sent.elapsed() > Duration::from_secs(5) {
            let _ = child.kill();
            panic!("still running 5 s after SIG{signal}");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let e = {
        use std::io::Read;
        let mut s = String::new();
        child.stderr.take().unwrap().read_to_string(&mut s).unwrap();
        s
    };
    assert_eq!(status.code(), Some(130), "SIG{signal}: {status:?}: {e}");
    assert!(
        e.starts_with("error: interrupted;") && e.contains("was not written"),
        "SIG{signal}: {e:?}"
    );
    assert!(dir.entries().is_empty(), "left behind: {:?}", dir.entries());
}

#[test]
fn ctrl_c_during_render_leaves_no_output_file() {
    signal_during_render_leaves_no_output_file("INT");
}

/// Issue 13 item 2: SIGTERM (exit 143) and SIGHUP (exit 129) used to end the process without the
/// handler, so a signal during the write stranded `.x.png.PID.tmp`.
#[test]
fn sigterm_during_render_is_handled_like_ctrl_c() {
    signal_during_render_leaves_no_output_file("TERM");
}

#[test]
fn sighup_during_render_is_handled_like_ctrl_c() {
    signal_during_render_leaves_no_output_file("HUP");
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

// ---------------------------------------------------------------------------------------------
// Issue 13: twelve promises broken by adversarial input, one regression test each (the item
// number is in the test's comment).

/// A small valid scene for the library-level tests: one diffuse sphere, one light.
fn tiny_scene(camera_extra: &str, body: &str) -> String {
    format!(
        "[camera]\nposition = [0, 1, -6]\nlook_at = [0, 0.5, 0]\nvfov = 40\nwidth = 24\nheight = 16\n\
         {camera_extra}\n\
         [[materials]]\nkind = \"diffuse\"\ncolor = [0.8, 0.2, 0.2]\n\
         [[lights]]\nposition = [4, 6, -4]\nintensity = 60\n\
         [[spheres]]\ncenter = [0, 0.5, 0]\nradius = 0.5\nmaterial = 0\n{body}"
    )
}

fn load_err(text: &str) -> String {
    match scene::load_str(text, "t.toml", Path::new("/nonexistent")) {
        Ok(_) => panic!("accepted:\n{text}"),
        Err(e) => e.to_string(),
    }
}

/// Item 1: parsing takes about 41 B per byte of TOML, so a scene file is refused from its size
/// before it is read: a 2 MB file of inline spheres under `--max-memory 40M` (82 MB to parse).
/// Its spheres alone (35 k × 176 B) fit, so the old check after parsing accepted it.
#[test]
fn large_scene_toml_is_refused_from_its_size_before_parsing() {
    let dir = TempDir::new("big-toml");
    let mut text = tiny_scene("", "");
    while text.len() < 2_000_000 {
        text += "[[spheres]]\ncenter = [1.5, 0.5, 2.25]\nradius = 0.25\nmaterial = 0\n";
    }
    let path = dir.0.join("big.toml");
    std::fs::write(&path, &text).unwrap();
    let o = bin()
        .args(["info", path.to_str().unwrap(), "--max-memory", "40M"])
        .output()
        .unwrap();
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(e.contains("of scene TOML × 41 B to parse"), "{e}");
    assert!(e.contains("--max-memory is 40.0 MiB"), "{e}");
    assert!(e.contains("sphere list ([[sphere_lists]]"), "{e}");
    // Under `ulimit -v` (here 97.6 MiB, below the 123 MB a 3 MB file takes to parse) the same
    // check uses the address-space limit; it used to abort with exit 134.
    while text.len() < 3_000_000 {
        text += "[[spheres]]\ncenter = [1.5, 0.5, 2.25]\nradius = 0.25\nmaterial = 0\n";
    }
    let big = dir.0.join("bigger.toml");
    std::fs::write(&big, &text).unwrap();
    let o = Command::new("sh")
        .arg("-c")
        .arg(format!(
            "ulimit -v 100000 && exec '{}' info '{}'",
            env!("CARGO_BIN_EXE_wavetrace"),
            big.display()
        ))
        .output()
        .unwrap();
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(
        e.contains("the address-space limit (ulimit -v) is 97.7 MiB"),
        "{e}"
    );
    // Control: with room to parse, the same file loads.
    let o = bin()
        .args(["info", path.to_str().unwrap(), "--max-memory", "200M"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
}

/// Item 3: `render s.pfm -o s.pfm` destroyed the scene. An output that is the scene file, or
/// (through a hard link, so compared by device and inode) a sphere list the scene reads, is
/// refused, and the input is left as it was.
#[test]
fn output_that_is_an_input_file_is_refused_and_the_input_kept() {
    let dir = TempDir::new("out-is-input");
    let scene_path = dir.0.join("s.pfm");
    std::fs::write(&scene_path, tiny_scene("", "")).unwrap();
    let before = std::fs::read(&scene_path).unwrap();
    let p = scene_path.to_str().unwrap();
    let o = bin().args(["render", p, "-o", p]).output().unwrap();
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(e.contains("the output is the scene file"), "{e}");
    assert_eq!(std::fs::read(&scene_path).unwrap(), before);

    let list = dir.0.join("list.txt");
    std::fs::write(&list, "1 0.5 1 0.25 0\n").unwrap();
    let linked = dir.0.join("linked.png");
    std::fs::hard_link(&list, &linked).unwrap();
    let scene2 = dir.0.join("s.toml");
    std::fs::write(
        &scene2,
        tiny_scene("", "[[sphere_lists]]\npath = \"list.txt\"\n"),
    )
    .unwrap();
    let o = bin()
        .args(["render", scene2.to_str().unwrap(), "-o"])
        .arg(&linked)
        .output()
        .unwrap();
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(
        e.contains("the output is a sphere list the scene reads"),
        "{e}"
    );
    assert_eq!(std::fs::read(&list).unwrap(), b"1 0.5 1 0.25 0\n");
    // Control: a different output name renders.
    let o = bin()
        .args(["render", scene2.to_str().unwrap(), "--quiet", "-o"])
        .arg(dir.0.join("fine.png"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
}

/// The report commands write fixed names into `--out` (`accuracy.md`, `.csv`, `.png`;
/// `scaling.*`), which a scene or its sphere list may bear: `accuracy` replaced a sphere list
/// named `accuracy.csv` with its report, and the scene no longer loaded. They are refused as
/// `render -o` is, before any rendering, and the inputs are left as they were.
#[test]
fn report_outputs_that_are_input_files_are_refused_and_the_inputs_kept() {
    let dir = TempDir::new("report-out-is-input");
    let list = dir.0.join("accuracy.csv");
    std::fs::write(&list, "1 0.5 1 0.25 0\n").unwrap();
    let scene = dir.0.join("s.toml");
    let text = tiny_scene("", "[[sphere_lists]]\npath = \"accuracy.csv\"\n");
    std::fs::write(&scene, &text).unwrap();
    let accuracy = |scene: &Path| {
        bin()
            .args([
                "accuracy",
                scene.to_str().unwrap(),
                "--frames",
                "1",
                "--out",
            ])
            .arg(&dir.0)
            .output()
            .unwrap()
    };
    let o = accuracy(&scene);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(
        e.contains("the output is a sphere list the scene reads"),
        "{e}"
    );
    assert_eq!(std::fs::read(&list).unwrap(), b"1 0.5 1 0.25 0\n");
    // The scene file itself, named as one of the report's files.
    let md = dir.0.join("accuracy.md");
    std::fs::write(&md, tiny_scene("", "")).unwrap();
    let o = accuracy(&md);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(e.contains("the output is the scene file"), "{e}");
    assert_eq!(std::fs::read_to_string(&md).unwrap(), tiny_scene("", ""));
    // bench --scaling, with a field scene named as its markdown report.
    let field = std::fs::read_to_string(scenes_dir().join("dense_field_100k.toml")).unwrap();
    let study = dir.0.join("scaling.md");
    std::fs::write(&study, &field).unwrap();
    let o = bin()
        .args(["bench", "--scaling", study.to_str().unwrap(), "--out"])
        .arg(&dir.0)
        .output()
        .unwrap();
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(e.contains("the output is the scene file"), "{e}");
    assert_eq!(std::fs::read_to_string(&study).unwrap(), field);
    // Control: another --out directory runs.
    let o = bin()
        .args([
            "accuracy",
            scene.to_str().unwrap(),
            "--frames",
            "1",
            "--out",
        ])
        .arg(dir.0.join("elsewhere"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
}

/// Hard case: a stdout or stderr that cannot be written (a log on a full disk; `/dev/full`
/// here). `println!` panicked there, exit 101 with a backtrace; now the message says so and the
/// exit code is 2, and with stderr gone too the exit code still tells.
#[cfg(target_os = "linux")]
#[test]
fn an_unwritable_stdout_or_stderr_is_an_error_not_a_panic() {
    let dir = TempDir::new("dev-full");
    let scene = dir.0.join("s.toml");
    std::fs::write(&scene, tiny_scene("", "")).unwrap();
    let full = || {
        std::fs::OpenOptions::new()
            .write(true)
            .open("/dev/full")
            .unwrap()
    };
    for args in [
        vec!["info", scene.to_str().unwrap()],
        vec!["bench", scene.to_str().unwrap(), "--frames", "1", "--json"],
    ] {
        let o = bin().args(&args).stdout(full()).output().unwrap();
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {e}");
        assert!(
            e.contains("error: cannot write to stdout: No space left"),
            "{e}"
        );
        assert!(!e.contains("panicked"), "{e}");
    }
    let o = bin()
        .args(["info", "missing.toml"])
        .stderr(full())
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
}

/// Hard case for the memory budget: a CA-only trace, one atom per residue, for which `pdbtbx`
/// holds a residue per atom. 100,000 such records (7.9 MB) peak at about 130 MB in `info`
/// (1,284 B an atom, measured at 300,000), which the old 400 B an atom put at 92 MB: accepted
/// under `--max-memory 110M`, and under a `ulimit -v` of that size the load ended in an
/// allocation failure (exit 134) instead of this refusal.
#[test]
fn a_trace_of_one_atom_per_residue_is_held_to_the_memory_budget() {
    let dir = TempDir::new("ca-trace");
    let mut pdb = String::new();
    for i in 0..100_000u32 {
        let (x, y, z) = (
            (i % 100) as f32 * 3.0,
            (i / 100 % 100) as f32 * 3.0,
            (i / 10_000) as f32,
        );
        pdb += &format!(
            "ATOM  {:5}  CA  ALA {}{:4}    {x:8.3}{y:8.3}{z:8.3}  1.00 10.00           C\n",
            i % 99_999 + 1,
            (b'A' + (i / 9999 % 26) as u8) as char,
            i % 9999 + 1,
        );
    }
    dir.write("ca.pdb", &pdb);
    let scene = dir.write(
        "s.toml",
        &tiny_scene("fit = true", "[[particles]]\npath = \"ca.pdb\"\n"),
    );
    let e = info_refused(&scene, &["--max-memory", "110M"]);
    assert!(e.contains("to read sphere lists or particle files"), "{e}");
    assert!(e.contains("--max-memory is 110.0 MiB"), "{e}");
    let o = bin()
        .arg("info")
        .arg(&scene)
        .args(["--max-memory", "400M"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
}

/// Hard case: a regular file whose size is not its content, as in /proc (its size reads as 0,
/// and `/proc/self/pagemap` holds about 256 GB). The budget was checked against that size and
/// the read went on past it; now a file is read up to its size and refused if it holds more.
#[cfg(target_os = "linux")]
#[test]
fn an_input_larger_than_its_size_is_refused_not_read_on() {
    let dir = TempDir::new("proc-input");
    let scene = dir.write(
        "s.toml",
        &tiny_scene("", "[[sphere_lists]]\npath = \"/proc/cpuinfo\"\n"),
    );
    let e = info_refused(&scene, &[]);
    assert!(
        e.contains(
            "cannot read sphere list /proc/cpuinfo: it holds more than the 0 bytes its size says"
        ),
        "{e}"
    );
    let mesh = tiny_scene("", "[[meshes]]\nobj = \"/proc/cpuinfo\"\nmaterial = 0\n");
    let e = info_refused(&dir.write("m.toml", &mesh), &[]);
    assert!(
        e.contains("cannot read OBJ file /proc/cpuinfo: it holds more than"),
        "{e}"
    );
}

/// Hard case for the memory budget: an OBJ of long polygon faces (`f 1 2 3 1 2 3 …`), one
/// triangle per 2 bytes where the estimate before reading takes one per 16. Its triangles are
/// counted from the face lines before `tobj` holds them: a 100 MB file of 49.8 M had reached
/// 1.9 GB, or an allocation failure under `ulimit -v`, before the check after the build.
#[test]
fn an_obj_of_long_faces_is_held_to_the_memory_budget_before_it_is_parsed() {
    let dir = TempDir::new("obj-fan");
    let face = format!("f {}\n", "1 2 3 ".repeat(333));
    dir.write(
        "fan.obj",
        &format!("v 0 0 0\nv 1 0 0\nv 0 1 0\n{}", face.repeat(600)),
    );
    let scene = dir.write(
        "s.toml",
        &tiny_scene("", "[[meshes]]\nobj = \"fan.obj\"\nmaterial = 0\n"),
    );
    let e = info_refused(&scene, &["--max-memory", "100M"]);
    assert!(e.contains("meshes[0]: OBJ file"), "{e}");
    assert!(
        e.contains("fan.obj: its 598200 triangles would need about"),
        "{e}"
    );
    assert!(e.contains("but --max-memory is 100.0 MiB"), "{e}");
}

/// A scene file that is not UTF-8 (a Latin-1 comment) is refused with the line of its first
/// such byte (the message had named no line).
#[test]
fn a_scene_file_not_in_utf8_names_the_line() {
    let dir = TempDir::new("latin1");
    let mut text = tiny_scene("", "").into_bytes();
    let at = text
        .windows(13)
        .position(|w| w == b"[[materials]]")
        .unwrap();
    text.splice(at..at, b"# M\xfcller's scene\n".iter().copied());
    let scene = dir.0.join("s.toml");
    std::fs::write(&scene, &text).unwrap();
    let e = info_refused(&scene, &[]);
    assert!(
        e.contains("s.toml:8: the scene file is not UTF-8 text (a byte 0xFC here)"),
        "{e}"
    );
}

/// Item 4: the temporary name added about 11 bytes, so a valid 250-byte output name failed with
/// "File name too long".
#[test]
fn output_name_near_name_max_is_written() {
    let dir = TempDir::new("long-name");
    let scene_path = dir.0.join("s.toml");
    std::fs::write(&scene_path, tiny_scene("", "")).unwrap();
    for len in [245, 251] {
        let name = format!("{}.png", "a".repeat(len - 4));
        let o = bin()
            .args(["render", scene_path.to_str().unwrap(), "--quiet", "-o"])
            .arg(dir.0.join(&name))
            .output()
            .unwrap();
        assert!(o.status.success(), "{len}: {}", stderr(&o));
        assert!(dir.0.join(&name).is_file());
    }
    assert_eq!(dir.entries().len(), 3, "{:?}", dir.entries());
}

/// Item 6: derived values are checked, not only inputs: a grid whose last centre overflows f32
/// (spacing 3e38 × 2) used to hide the valid sphere at the origin, and a radius of 3e38 (r² = inf)
/// was an invisible sphere. Both are refused; a field reaching past f32 too.
#[test]
fn derived_values_that_overflow_f32_are_refused() {
    let grid = "[[generators]]\nkind = \"grid\"\ncounts = [3, 1, 1]\nspacing = 3e38\nradius = 1\nmaterials = [0]\n";
    let e = load_err(&tiny_scene("", grid));
    assert!(
        e.contains("a sphere reaches 6e38 on axis 0") && e.contains("within 1e18 of the origin"),
        "{e}"
    );
    let big = tiny_scene("", "").replace("radius = 0.5", "radius = 3e38");
    let e = load_err(&big);
    assert!(e.contains("radius = 3e38 is too large"), "{e}");
    let field = "[[generators]]\nkind = \"field\"\ncount = 100\nspacing = 1e38\nmirror_fraction = 0\ndiffuse_materials = [0]\n";
    let e = load_err(&tiny_scene("", field));
    assert!(
        e.contains("within 1e18 of the origin") || e.contains("too large"),
        "{e}"
    );
    // Control: the same grid at a sane spacing loads, every centre finite.
    let ok = scene::load_str(
        &tiny_scene("", &grid.replace("3e38", "3")),
        "t.toml",
        Path::new("/nonexistent"),
    )
    .unwrap();
    assert_eq!(ok.spheres.len(), 4);
}

/// Item 7: the length of `up` changed the image (f32 cross product of the raw vector): 1e20 changed
/// every pixel and 1e-30 gave a blank frame. Normalized in f64 on load, all three render the
/// same bits.
#[test]
fn camera_up_length_does_not_change_the_image() {
    let bits = |up: &str| {
        let s = scene::load_str(
            &tiny_scene(&format!("up = {up}"), ""),
            "t.toml",
            Path::new("/nonexistent"),
        )
        .unwrap();
        let (fb, _) = render::render(&accel(s), Mode::Packet, &|| {});
        pixel_bits(&fb)
    };
    let unit = bits("[0, 1, 0]");
    assert!(unit.iter().any(|p| p[0] != 0), "the control image is black");
    assert!(bits("[0, 1e20, 0]") == unit, "up = 1e20 changed the image");
    assert!(
        bits("[0, 1e-30, 0]") == unit,
        "up = 1e-30 changed the image"
    );
}

/// Item 9: a count above 2^63 − 1 was told to "keep radius_max at or below -1447.65" (the rounding
/// margin of an absurd field); it now gets the memory / primitive-id message.
#[test]
fn count_above_i64_max_gets_the_memory_message() {
    let field = "[[generators]]\nkind = \"field\"\ncount = 10000000000000000000\nmirror_fraction = 0\ndiffuse_materials = [0]\n";
    let e = load_err(&tiny_scene("", field));
    assert!(
        e.contains("would need about") || e.contains("a primitive id can name"),
        "{e}"
    );
    assert!(!e.contains("at or below -"), "{e}");
}

/// Item 10: `--max-memory 1` on whitted.toml said "0 spheres × 176 B + 2.0 KiB of sphere-list
/// text + 0 pixels": the scene file's size was reported as a sphere list. Before parsing, the
/// message names the scene text; after it, the scene's real counts (7 spheres, 640×360).
#[test]
fn memory_message_describes_the_scene_it_refuses() {
    let whitted = scenes_dir().join("whitted.toml");
    let run = |cap: &str| {
        let o = bin()
            .args(["info", whitted.to_str().unwrap(), "--max-memory", cap])
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        stderr(&o)
    };
    let e = run("1");
    assert!(e.contains("of scene TOML × 41 B to parse"), "{e}");
    assert!(
        !e.contains("0 spheres") && !e.contains("sphere-list"),
        "{e}"
    );
    let e = run("1M");
    assert!(e.contains("7 spheres × 176 B"), "{e}");
    assert!(e.contains("230400 pixels × 36 B"), "{e}");
    assert!(
        !e.contains("sphere-list") && !e.contains("scene TOML"),
        "{e}"
    );
}

/// Item 11: a UTF-8 byte-order mark before the first line gave "cannot parse `0` as a number".
#[test]
fn sphere_list_with_a_byte_order_mark_loads() {
    let mut out = Spheres::default();
    scene::sphere_list::parse_sphere_list(
        "\u{feff}0 0.5 0 0.5 0\n1 2 3 4 0\n",
        "bom.txt",
        1,
        &mut out,
    )
    .unwrap();
    assert_eq!(out.len(), 2);
    assert_eq!(out.cx[0], 0.0);
    // Only a leading one: elsewhere it is still a bad character, named with its line.
    let e = scene::sphere_list::parse_sphere_list(
        "0 0 0 1 0\n\u{feff}1 2 3 4 0\n",
        "bom.txt",
        1,
        &mut out,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("bom.txt:2"), "{e}");
}

/// Item 12: `wavetrace info SCENE | head -1` panicked ("failed printing to stdout: Broken pipe",
/// exit 101, a backtrace). Here the reader closes the pipe before `info` prints anything (the
/// million-sphere scene takes far longer to load than the close); the process must end by
/// SIGPIPE, as `cat` does, with nothing on stderr.
#[test]
fn info_into_a_closed_pipe_ends_quietly() {
    let mut child = bin()
        .args(["info", &million()])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    let e = stderr(&o);
    assert!(!e.contains("panicked") && !e.contains("Broken pipe"), "{e}");
    assert_ne!(o.status.code(), Some(101), "{e}");
    #[cfg(unix)]
    {
        use std::os::unix::process::ExitStatusExt;
        assert_eq!(
            o.status.signal(),
            Some(13),
            "want SIGPIPE: {:?}: {e}",
            o.status
        );
    }
}

/// Smaller item: an error snippet echoed the whole source line, megabytes for a generated file.
/// The echo is cut around the column, which stays marked.
#[test]
fn error_snippet_of_a_megabyte_line_is_short() {
    let mut text = tiny_scene("", "");
    text += "[[planes]]\nnormal = [0, 1, 0]\nmaterial = 0\nx = [";
    text += &"1, ".repeat(300_000);
    text += "]\n";
    let e = load_err(&text);
    assert!(e.len() < 1000, "{} bytes of message", e.len());
    assert!(e.contains("t.toml:") && e.contains('^'), "{e}");
}

/// The check of the `generators` fuzz target: a scene the loader accepts has finite centres, radii
/// and r², and renders finite pixels in the packet path and the f32 reference. Returns what broke.
fn generator_scene_violation(data: &[u8]) -> Option<String> {
    let text = scene::load::fuzz_generator_text(data);
    let s = scene::load_str(&text, "fuzz.toml", Path::new("/nonexistent")).ok()?;
    let sp = &s.spheres;
    for i in 0..sp.len() {
        let (c, r) = (sp.center(i), sp.r[i]);
        if !c.iter().all(|v| v.is_finite()) || !(r * r).is_finite() {
            return Some(format!("sphere {i}: centre {c:?}, radius {r}\n{text}"));
        }
    }
    let a = accel(s);
    for mode in [Mode::Packet, Mode::Reference] {
        let (fb, _) = render::render(&a, mode, &|| {});
        if !fb.pixels.iter().flatten().all(|v| v.is_finite()) {
            return Some(format!("{}: a non-finite pixel\n{text}", mode.name()));
        }
    }
    None
}

/// Issue 13 fuzz target `generators`, run deterministically: the regression corpus (grid and
/// field parameters at and beyond the f32 limits, the hard cases of item 6) and 400 seeded
/// random inputs. No NaN or inf reaches a centre, a radius or the framebuffer.
#[test]
fn fuzz_regressions_generators_keep_every_value_finite() {
    let mut bad: Vec<String> = regression_inputs("generators")
        .iter()
        .filter_map(|(p, bytes)| {
            generator_scene_violation(bytes).map(|v| format!("{}: {v}", p.display()))
        })
        .collect();
    let mut rng = crate::common::Rng::new(13);
    for k in 0..400 {
        let bytes: Vec<u8> = (0..8).map(|_| rng.next_u32() as u8).collect();
        if let Some(v) = generator_scene_violation(&bytes) {
            bad.push(format!("random input {k} {bytes:?}: {v}"));
        }
    }
    assert!(bad.is_empty(), "{bad:#?}");
    // The corpus exercises both outcomes: the overflowing cases are refused, the far field loads.
    let loads = |name: &str| {
        let bytes = std::fs::read(
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("tests/fuzz_regressions/generators")
                .join(name),
        )
        .unwrap();
        let text = scene::load::fuzz_generator_text(&bytes);
        scene::load_str(&text, "fuzz.toml", Path::new("/nonexistent")).is_ok()
    };
    assert!(!loads("grid_spacing_3e38.bin"));
    assert!(!loads("grid_radius_3e38.bin"));
    assert!(loads("field_spacing_1e18_loads.bin"));
}

// ---------------------------------------------------------------------------------------------
// The input audit of 2026-12-24: one regression test per defect it found.

/// A unit slip: a lattice of 100,000 spheres of radius 0.5 at a spacing of 1e-9 (all of them
/// within 1e-7 of one another). Their grid is declined at once (see `the_grid_is_built_where_
/// it_suits_and_walked_there`); the BVH cannot separate them either, and `info` and `render` say
/// so: the SAH cost, and that frames will be slow. sphere_cube, the shipped scene of the highest
/// SAH cost (463), gets no such warning.
#[test]
fn heavily_overlapping_spheres_are_warned_of() {
    let dir = TempDir::new("overlap");
    let scene = dir.write(
        "s.toml",
        "[camera]\nposition = [0, 2, -10]\nlook_at = [0, 0, 0]\nvfov = 40\nwidth = 8\n\
         height = 8\n[[materials]]\nkind = \"diffuse\"\ncolor = [0.8, 0.8, 0.8]\n\
         [[lights]]\nposition = [5, 10, -5]\nintensity = 100\n\
         [[generators]]\nkind = \"grid\"\ncounts = [50, 40, 50]\nspacing = 1e-9\n\
         radius = 0.5\norigin = [0, 0, 0]\nmaterials = [0]\n",
    );
    let warned = |path: &str| {
        let o = bin().args(["info", path]).output().unwrap();
        assert_eq!(o.status.code(), Some(0), "{path}: {}", stderr(&o));
        stderr(&o).contains("warning: the sphere BVH's SAH cost is")
    };
    assert!(
        warned(scene.to_str().unwrap()),
        "no warning for the overlapping lattice"
    );
    let cube = scenes_dir().join("sphere_cube.toml");
    assert!(!warned(cube.to_str().unwrap()), "sphere_cube warned of");
}

/// The same for triangles: 400,000 copies of one triangle (a mesh written out once per
/// instance, say) cannot be separated by the triangle BVH, whose SAH cost is then 9.2·10⁵, and
/// `info` says so (1,000,000 copies beside meshes.toml's meshes, SAH cost 2.5·10⁵, took 5.8 s a
/// frame at 128×72, and had no warning). The shipped mesh scene (SAH cost 64) gets none.
#[test]
fn heavily_overlapping_triangles_are_warned_of() {
    let dir = TempDir::new("overlap-tri");
    let mut obj = String::from("v 0 0 0\nv 1 0 0\nv 0 1 0\n");
    obj.push_str(&"f 1 2 3\n".repeat(400_000));
    dir.write("copies.obj", &obj);
    let scene = dir.write(
        "s.toml",
        "[camera]\nposition = [0, 2, -10]\nlook_at = [0, 0, 0]\nvfov = 40\nwidth = 8\n\
         height = 8\n[[materials]]\nkind = \"diffuse\"\ncolor = [0.8, 0.8, 0.8]\n\
         [[lights]]\nposition = [5, 10, -5]\nintensity = 100\n\
         [[meshes]]\nobj = \"copies.obj\"\nmaterial = 0\n",
    );
    let warned = |path: &str| {
        let o = bin().args(["info", path]).output().unwrap();
        assert_eq!(o.status.code(), Some(0), "{path}: {}", stderr(&o));
        stderr(&o).contains("warning: the triangle BVH's SAH cost is")
    };
    assert!(warned(scene.to_str().unwrap()), "no warning for the copies");
    let meshes = scenes_dir().join("meshes.toml");
    assert!(!warned(meshes.to_str().unwrap()), "meshes.toml warned of");
}

/// Points beyond `MAX_COORDINATE` (1e18) are refused wherever they come from: beyond it the
/// tracer's f32 squares overflow. Before, a camera 2e19 from its scene rendered a blank image
/// (the view direction's squared length inf), and a sphere of radius 1e30 from a sphere list, or
/// a triangle with vertices at 3e38, vanished from the packet path while the f64 reference drew
/// them. Controls: the same values at 1e17 load.
#[test]
fn points_beyond_1e18_are_refused_from_every_source() {
    let refused = |text: &str, want: &str| {
        let e = load_err(text);
        assert!(e.contains(want), "expected {want:?} in: {e}");
    };
    let camera = |p: &str| tiny_scene("", "").replace("position = [0, 1, -6]", p);
    refused(
        &camera("position = [2e19, 1, -6]"),
        "camera: position[0] = 2e19 is too far from the origin",
    );
    scene::load_str(
        &camera("position = [1e17, 1, -6]"),
        "t.toml",
        Path::new("/"),
    )
    .unwrap();
    refused(
        &tiny_scene("", "").replace("look_at = [0, 0.5, 0]", "look_at = [0, -3e18, 0]"),
        "look_at[1] = -3e18 is too far",
    );
    refused(
        &tiny_scene("", "").replace("position = [4, 6, -4]", "position = [4, 6e18, -4]"),
        "lights[0]: position[1] = 6e18 is too far",
    );
    refused(
        &tiny_scene(
            "",
            "[[planes]]\nnormal = [0, 1, 0]\noffset = 2e18\nmaterial = 0\n",
        ),
        "offset = 2e18 with a normal of length 1 puts the plane 2e18 from the origin",
    );
    refused(
        &tiny_scene("", "").replace("center = [0, 0.5, 0]", "center = [0, 0.5, 2e18]"),
        "a sphere reaches 2e18 on axis 2",
    );

    let dir = TempDir::new("far-points");
    let with = |name: &str, extra: &str| {
        let p = dir.write(name, &tiny_scene("", extra));
        scene::load(&p).map(|_| ()).map_err(|e| e.to_string())
    };
    for (line, want) in [
        ("0 1 0 1e30 0", "list.txt:1: radius = 1e30 is too large"),
        (
            "3e38 1 0 1 0",
            "list.txt:1: the sphere: a sphere reaches 3e38 on axis 0",
        ),
    ] {
        dir.write("list.txt", &format!("{line}\n"));
        let e = with("l.toml", "[[sphere_lists]]\npath = \"list.txt\"\n").unwrap_err();
        assert!(e.contains(want), "{line}: {e}");
    }
    dir.write("list.txt", "1e17 1 0 1 0\n");
    with("l.toml", "[[sphere_lists]]\npath = \"list.txt\"\n").unwrap();

    let mesh = "[[meshes]]\nobj = \"m.obj\"\nmaterial = 0\n";
    dir.write("m.obj", "v 3e38 0 0\nv -3e38 0 0\nv 0 3e38 0\nf 1 2 3\n");
    let e = with("m.toml", mesh).unwrap_err();
    assert!(
        e.contains("vertex 0 reaches 3e38 after the transform"),
        "{e}"
    );
    let scaled = "[[meshes]]\nobj = \"m.obj\"\nmaterial = 0\nscale = 3e38\n";
    dir.write("m.obj", "v 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\n");
    let e = with("m.toml", scaled).unwrap_err();
    assert!(e.contains("after the transform"), "{e}");
    with("m.toml", mesh).unwrap();
}

/// A light's `color × intensity`, or the background, above 1e30 in a channel is refused: a
/// light of colour 1e38 and intensity 100 made 465 inf pixels of a 32×24 frame, and a
/// background of 3e38 summed over 4 samples overflowed too. Control: 1e29 loads.
#[test]
fn radiance_that_would_overflow_the_pixels_is_refused() {
    let light = |c: &str| {
        tiny_scene("", "").replace(
            "intensity = 60",
            &format!("intensity = 100\ncolor = [{c}, 1, 1]"),
        )
    };
    let e = load_err(&light("1e38"));
    assert!(
        e.contains("lights[0]: color × intensity is 1e40 in channel 0"),
        "{e}"
    );
    scene::load_str(&light("1e27"), "t.toml", Path::new("/")).unwrap();
    let bg = |b: &str| {
        tiny_scene(
            "",
            &format!("[render]\nbackground = [{b}, 0, 0]\nsamples = 4\n"),
        )
    };
    let e = load_err(&bg("3e38"));
    assert!(e.contains("background is 3e38 in channel 0"), "{e}");
    scene::load_str(&bg("1e29"), "t.toml", Path::new("/")).unwrap();
}

/// A look-at point 1e-25 from the camera: the view direction's f32 square underflowed to 0 and
/// its normalisation gave NaN, a blank frame; it is normalized in f64 there now. The frame must
/// be the one the same camera gives with its look-at point a unit ahead (the two directions are
/// both exactly +z, so bit for bit), and that frame shows the sphere.
#[test]
fn a_look_at_point_very_near_the_camera_still_gives_the_view() {
    let frame = |look_at: &str| {
        let text = tiny_scene("", "")
            .replace("position = [0, 1, -6]", "position = [0, 0, 0]")
            .replace("look_at = [0, 0.5, 0]", look_at)
            .replace("center = [0, 0.5, 0]", "center = [0, 0, 6]");
        let s = scene::load_str(&text, "t.toml", Path::new("/")).unwrap();
        render::render(&accel(s), Mode::Packet, &|| {}).0
    };
    let (tiny, unit) = (
        frame("look_at = [0, 0, 1e-25]"),
        frame("look_at = [0, 0, 1]"),
    );
    assert_eq!(
        tiny.pixels, unit.pixels,
        "look_at 1e-25 ahead differs from 1 ahead"
    );
    let corner = unit.pixels[0];
    assert!(
        unit.pixels.iter().any(|&p| p != corner),
        "the control frame is uniform: the sphere is not in view"
    );
}

/// Messages show numbers as a user can read them: the values once printed with every digit
/// (`position = [1e300, …]` as 301 digits, `radius = 1e-300` as "0.000…"), and a vfov that
/// rounds to 180 in f32 said so nowhere.
#[test]
fn messages_show_numbers_briefly_and_say_what_rounding_did() {
    let base = tiny_scene("", "");
    let e = load_err(&base.replace("position = [0, 1, -6]", "position = [1e300, 1, -6]"));
    assert!(
        e.contains("position[0] = 1e300 is too large for f32"),
        "{e}"
    );
    let e = load_err(&base.replace("radius = 0.5", "radius = 1e-300"));
    assert!(
        e.contains("radius = 1e-300 rounds to 0 in f32 (below 1.4e-45): it must be positive"),
        "{e}"
    );
    let e = load_err(&base.replace("vfov = 40", "vfov = 179.999999"));
    assert!(e.contains("got 179.999999, which is 180 in f32"), "{e}");
    let e = load_err(&base.replace("radius = 0.5", "radius = -2.5"));
    assert!(e.contains("radius must be positive, got -2.5"), "{e}");
}

/// An OBJ face line with fewer than three vertices (`f 1 2`) is refused with its line: `tobj`
/// made it a triangle with a repeated vertex, which renders as nothing.
#[test]
fn obj_faces_need_three_vertices() {
    let dir = TempDir::new("obj-face");
    dir.write(
        "m.obj",
        "v 0 0 0\nv 1 0 0\nv 0 1 0\n# a comment\nf 1 2 3\nf 1 2 # short\n",
    );
    let p = dir.write(
        "m.toml",
        &tiny_scene("", "[[meshes]]\nobj = \"m.obj\"\nmaterial = 0\n"),
    );
    let e = scene::load(&p).map(|_| ()).unwrap_err().to_string();
    assert!(
        e.contains("m.obj:6: a face needs at least 3 vertices, found 2"),
        "{e}"
    );
    dir.write("m.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3 4\n");
    scene::load(&p).unwrap();
    // Comments after a line's values are comments, not values (`tobj` had refused them: "face
    // parse error", and "color parse error" on a vertex line); the same mesh as without them.
    let plain = scene::load(&p).unwrap().triangles;
    dir.write(
        "m.obj",
        "# a quad\nv 0 0 0 # origin\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3 4 # one face\n",
    );
    assert_eq!(scene::load(&p).unwrap().triangles, plain);
}
