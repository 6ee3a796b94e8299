//! Ctrl-C (SIGINT): the process prints that it was interrupted and exits with code 130, leaving
//! no output file, partial or otherwise, except one whose atomic write had already finished.
//!
//! Outputs are written to a temporary file and renamed (`image_io::write_atomic`). The handler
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
}

static STATE: Mutex<State> = Mutex::new(State {
    output: None,
    written: false,
});
static INSTALL: Once = Once::new();

fn lock() -> std::sync::MutexGuard<'static, State> {
    // A panic while holding the lock leaves it poisoned; the state is still meaningful.
    STATE.lock().unwrap_or_else(|e| e.into_inner())
}

fn on_interrupt() {
    let state = lock();
    // Start on a fresh line: a progress bar may be half drawn.
    let what = match (&state.output, state.written) {
        (Some(out), false) => format!("; {} was not written", out.display()),
        (Some(out), true) => format!("; {} had already been written", out.display()),
        (None, _) => String::new(),
    };
    eprintln!("\nerror: interrupted{what}");
    // Exit with the lock held, so no write can start.
    std::process::exit(EXIT_INTERRUPTED);
}

/// Installs the SIGINT handler (once per process) and records `output` as the file the command
/// will write. A platform where the handler cannot be installed keeps the default behaviour,
/// which also leaves no partial file, since nothing is written before the render ends.
pub fn install(output: Option<&Path>) {
    {
        let mut s = lock();
        s.output = output.map(Path::to_path_buf);
        s.written = false;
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
