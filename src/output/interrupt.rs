//! Ctrl-C (SIGINT), SIGTERM and SIGHUP: the process prints that it was interrupted and exits with
//! code 130, leaving no output file, partial or otherwise, except one whose atomic write had
//! already finished. (`ctrlc`'s `termination` feature routes all three to one handler, which is
//! not told which signal came, so all three exit 130.)
//!
//! Outputs are written to a temporary file and renamed (`output::image::write_atomic`). The handler
//! and [`write_guarded`] share one lock: a Ctrl-C during a write waits for the write to finish
//! (or fail and remove its temporary file), and a write cannot start once the handler holds the
//! lock, so the handler's `exit` never strands a temporary file.

use std::path::{Path, PathBuf};
use std::sync::{Mutex, Once};

/// The exit code of a process ended by SIGINT, as shells report it (128 + 2).
pub const EXIT_INTERRUPTED: i32 = 130;

/// The output the current command writes, and whether it has been written.
struct State {
    output: Option<PathBuf>,
    written: bool,
    /// `--quiet`: no progress bar can be half drawn, so the message needs no fresh line.
    quiet: bool,
}

static STATE: Mutex<State> = Mutex::new(State {
    output: None,
    written: false,
    quiet: false,
});
static INSTALL: Once = Once::new();

fn lock() -> std::sync::MutexGuard<'static, State> {
    // A panic while holding the lock leaves it poisoned; the state is still meaningful.
    STATE.lock().unwrap_or_else(|e| e.into_inner())
}

fn on_interrupt() {
    let state = lock();
    let what = match (&state.output, state.written) {
        (Some(out), false) => format!("; {} was not written", out.display()),
        (Some(out), true) => format!("; {} had already been written", out.display()),
        (None, _) => String::new(),
    };
    // Start on a fresh line when a progress bar may be half drawn: indicatif draws one only on a
    // terminal, and never under `--quiet`.
    use std::io::IsTerminal;
    let fresh_line = if !state.quiet && std::io::stderr().is_terminal() {
        "\n"
    } else {
        ""
    };
    errln!("{fresh_line}error: interrupted{what}");
    // Exit with the lock held, so no write can start.
    std::process::exit(EXIT_INTERRUPTED);
}

/// Installs the SIGINT/SIGTERM/SIGHUP handler (once per process) and records `output` as the file
/// the command will write, and whether it runs `quiet`. A platform where the handler cannot be installed keeps the default behaviour,
/// which also leaves no partial file, since nothing is written before the render ends.
pub fn install(output: Option<&Path>, quiet: bool) {
    {
        let mut s = lock();
        s.output = output.map(Path::to_path_buf);
        s.written = false;
        s.quiet = quiet;
    }
    INSTALL.call_once(|| {
        let _ = ctrlc::set_handler(on_interrupt);
    });
}

/// Runs the write `f` so that a Ctrl-C cannot end the process in the middle of it.
pub fn write_guarded<T>(f: impl FnOnce() -> T) -> T {
    let mut s = lock();
    let r = f();
    s.written = true;
    r
}
