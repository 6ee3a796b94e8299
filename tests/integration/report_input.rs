//! Bad input to `bench --scaling` and `accuracy`, and the help of `render`: refused with exit
//! code 2 and a message that names what was wrong and where, before anything is timed or written,
//! never read forever or waited on.

use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use crate::common::{TempDir, gzip_with_a_lying_trailer, scenes_dir};

/// Runs the binary with `args` under a 4 GiB address-space limit (so that a run that reads
/// without end fails fast instead of filling the machine's memory), killed after `secs`.
fn wavetrace_within(secs: u64, args: &[&str]) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_wavetrace"));
    cmd.args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    #[cfg(unix)]
    {
        use std::os::unix::process::CommandExt;
        // SAFETY: `setrlimit` is async-signal-safe and touches only the child's limits.
        unsafe {
            cmd.pre_exec(|| {
                let limit = libc::rlimit {
                    rlim_cur: 4 << 30,
                    rlim_max: 4 << 30,
                };
                libc::setrlimit(libc::RLIMIT_AS, &limit);
                Ok(())
            });
        }
    }
    let mut child = cmd.spawn().expect("the wavetrace binary runs");
    let start = Instant::now();
    while child.try_wait().expect("wait").is_none() {
        if start.elapsed() > Duration::from_secs(secs) {
            let _ = child.kill();
            let o = child.wait_with_output().expect("output");
            panic!(
                "wavetrace {args:?} still running after {secs} s; stderr:\n{}",
                stderr(&o)
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.wait_with_output().expect("output")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// `bench --scaling SCENE [EXTRA...] --out OUT`, as `wavetrace_within` runs it (60 s).
fn scaling(scene: &Path, out: &Path, extra: &[&str]) -> Output {
    let mut args = vec!["bench", "--scaling", s(scene)];
    args.extend_from_slice(extra);
    args.extend(["--out", s(out)]);
    wavetrace_within(60, &args)
}

/// Exit code 2 and every `needle` in stderr.
fn assert_refused(o: &Output, needles: &[&str]) {
    let err = stderr(o);
    assert_eq!(
        o.status.code(),
        Some(2),
        "want exit 2; stderr:\n{err}\nstdout:\n{}",
        String::from_utf8_lossy(&o.stdout)
    );
    for n in needles {
        assert!(err.contains(n), "stderr lacks {n:?}:\n{err}");
    }
}

/// A field scene in which `[[generators]]` opens line 13 and `[[lights]]` line 21, below
/// comments the re-serialized copy of the old loader dropped.
const FIELD: &str = r#"# A small field for bench --scaling.
[camera]
position = [0.0, 8.0, -505.0]
look_at = [0.0, 0.0, -470.0]
vfov = 40.0
width = 32
height = 18

[[materials]]
kind = "diffuse"
color = [0.5, 0.5, 0.5]

[[generators]]
kind = "field"
count = 1000
spacing = 1.0
mirror_fraction = 0.0
diffuse_materials = [0]

# High above the field.
[[lights]]
position = [0.0, 50.0, -470.0]
intensity = 2500.0
"#;

fn field_with(from: &str, to: &str) -> String {
    assert_eq!(FIELD.matches(from).count(), 1, "{from:?} must be unique");
    FIELD.replace(from, to)
}

#[test]
fn scaling_refuses_a_device_and_a_fifo_instead_of_reading_them() {
    let dir = TempDir::new("scaling-devices");
    let out = dir.path("out");
    let o = scaling(Path::new("/dev/zero"), &out, &[]);
    assert_refused(
        &o,
        &["cannot read scene file /dev/zero", "not a regular file"],
    );
    #[cfg(unix)]
    {
        let fifo = dir.path("fifo.toml");
        let c = std::ffi::CString::new(s(&fifo)).unwrap();
        // SAFETY: a valid NUL-terminated path.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
        let o = scaling(&fifo, &out, &[]);
        assert_refused(&o, &[s(&fifo), "not a regular file"]);
    }
    assert!(!out.exists(), "--out was created");
}

#[test]
fn scaling_names_a_first_generator_that_is_not_a_field_at_the_users_line() {
    let dir = TempDir::new("scaling-grid");
    let grid = field_with(
        "kind = \"field\"\ncount = 1000\nspacing = 1.0\nmirror_fraction = 0.0\n\
         diffuse_materials = [0]",
        "kind = \"grid\"\ncounts = [4, 4, 4]\nradius = 0.3\nmaterials = [0]",
    );
    let scene = dir.write("m.toml", &grid);
    let out = dir.path("out");
    let o = scaling(&scene, &out, &[]);
    let name = s(&scene);
    assert_refused(
        &o,
        &[
            &format!("{name}:13:1: "),
            "bench --scaling needs a scene whose first generator is a field",
            &format!("{name}'s first generator is a grid"),
        ],
    );
    assert!(!stderr(&o).contains("center"), "{}", stderr(&o));
    // A grid with a field's keys is refused for being a grid, not for its keys.
    let scene = dir.write(
        "k.toml",
        &FIELD.replace("kind = \"field\"", "kind = \"grid\""),
    );
    let o = scaling(&scene, &out, &[]);
    let name = s(&scene);
    assert_refused(
        &o,
        &[&format!(
            "{name}:13:1: bench --scaling needs a scene whose first generator is a field; {name}'s first generator is a grid"
        )],
    );
    // No generator at all.
    let none = field_with(
        "[[generators]]\nkind = \"field\"\ncount = 1000\nspacing = 1.0\n\
         mirror_fraction = 0.0\ndiffuse_materials = [0]\n",
        "",
    );
    let scene = dir.write("none.toml", &none);
    let o = scaling(&scene, &out, &[]);
    assert_refused(&o, &[&format!("{} has no [[generators]]", s(&scene))]);
    assert!(!out.exists(), "--out was created");
}

/// `--max-memory` reaches the particle files of a scaling scene: a `.gz` file whose trailer
/// records only its last, small member (so the estimate before reading believes it) stops
/// inflating where an 8 MiB budget would have refused its text, before anything is timed. The
/// scene's builds once read the particles without the flag, inflating up to the memory
/// available, and went on to time the study.
#[test]
fn scaling_inflates_particle_files_within_max_memory() {
    let dir = TempDir::new("scaling-gzip");
    let bytes = gzip_with_a_lying_trailer();
    std::fs::write(dir.path("big.pdb.gz"), &bytes).unwrap();
    let scene = dir.write(
        "m.toml",
        &format!("{FIELD}\n[[particles]]\npath = \"big.pdb.gz\"\n"),
    );
    let out = dir.path("out");
    let o = scaling(&scene, &out, &["--max-memory", "8M"]);
    assert_refused(
        &o,
        &[
            "big.pdb.gz: inflates to more than",
            "(--max-memory is 8.0 MiB",
        ],
    );
    assert!(!out.exists(), "--out was created");
}

#[test]
fn scaling_errors_name_the_users_lines() {
    let dir = TempDir::new("scaling-lines");
    let out = dir.path("out");
    for (from, to, needle) in [
        // In the generator, at its header.
        (
            "mirror_fraction = 0.0",
            "mirror_fraction = 2.0",
            ":13:1: generators[0] (field)",
        ),
        // An unknown key of the user's, at the generator.
        (
            "spacing = 1.0",
            "spacing = 1.0\nspace = 2.0",
            ":13:1: unknown field `space`",
        ),
        // After the generator, at the light's header.
        ("intensity = 2500.0", "intensity = -1.0", ":21:1: lights[0]"),
    ] {
        let scene = dir.write("s.toml", &field_with(from, to));
        let o = scaling(&scene, &out, &[]);
        assert_refused(&o, &[&format!("{}{needle}", s(&scene))]);
        assert!(!out.exists(), "--out was created");
    }
}

#[test]
fn scaling_refuses_a_study_over_max_memory_before_timing() {
    // The default field at 1e6 spheres needs about 170 MiB at 176 B per sphere; 1e5 fit.
    let dir = TempDir::new("scaling-max-memory");
    let out = dir.path("out");
    let scene = scenes_dir().join("million_spheres.toml");
    let o = scaling(&scene, &out, &["--max-memory", "100M"]);
    assert_refused(
        &o,
        &["1000000 spheres × 176 B", "--max-memory is 100.0 MiB"],
    );
    // Refused before the smaller sizes were timed.
    assert!(!stderr(&o).contains("N = "), "{}", stderr(&o));
    assert!(!out.exists(), "--out was created");
    // A scene file too large to parse within the limit is refused before it is read.
    let big = format!(
        "{FIELD}{}",
        "# padding padding padding padding padding padding\n".repeat(20_000)
    );
    let scene = dir.write("big.toml", &big);
    let o = scaling(&scene, &out, &["--max-memory", "10M"]);
    assert_refused(
        &o,
        &[s(&scene), "of scene TOML", "--max-memory is 10.0 MiB"],
    );
    assert!(!out.exists(), "--out was created");
}

#[test]
fn scaling_refuses_orbit_which_it_does_not_honour() {
    let dir = TempDir::new("scaling-orbit");
    let out = dir.path("out");
    let scene = dir.write("s.toml", FIELD);
    let o = scaling(&scene, &out, &["--orbit", "3"]);
    assert_refused(&o, &["--orbit 3", "bench --scaling", "without --scaling"]);
    assert!(!out.exists(), "--out was created");
}

#[test]
fn accuracy_honours_max_memory_at_the_overridden_size() {
    let dir = TempDir::new("accuracy-max-memory");
    let out = dir.path("out");
    let scene = dir.write("s.toml", FIELD);
    let o = wavetrace_within(
        60,
        &[
            "accuracy",
            s(&scene),
            "--out",
            s(&out),
            "--max-memory",
            "1K",
        ],
    );
    assert_refused(&o, &[s(&scene), "--max-memory is 1.0 KiB"]);
    // The pixels are counted at --width × --height, not at the file's 32×18.
    let o = wavetrace_within(
        60,
        &[
            "accuracy",
            s(&scene),
            "--out",
            s(&out),
            "--max-memory",
            "1G",
            "--width",
            "16384",
            "--height",
            "16384",
        ],
    );
    assert_refused(&o, &["268435456 pixels", "--max-memory is 1.0 GiB"]);
    assert!(!out.exists(), "--out was created");
}

#[test]
fn render_help_names_every_output_format_the_writer_accepts() {
    let o = wavetrace_within(60, &["render", "--help"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let help = String::from_utf8_lossy(&o.stdout).into_owned();
    // The paragraph of `-o`: from its line to the next blank line.
    let start = help.find("--out <OUT>").expect("-o in the help");
    let para = &help[start..];
    let para = &para[..para.find("\n\n").unwrap_or(para.len())];
    // Every extension the writer takes, from its own table.
    for (ext, _) in wavetrace::output::image::EXTENSIONS {
        let file = format!("out.{ext}");
        assert!(
            wavetrace::output::image::format_of(Path::new(&file)).is_ok(),
            "{file} is not written"
        );
        assert!(
            para.contains(&format!(".{ext}")),
            "-o help lacks .{ext}:\n{para}"
        );
    }
}
