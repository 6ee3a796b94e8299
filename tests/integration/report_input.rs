//! Bad input to `accuracy`: refused with exit
//! code 2 and a message that names what was wrong and where, before anything is timed or written,
//! never read forever or waited on.

use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use crate::common::TempDir;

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
