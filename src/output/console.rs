//! Writing to stdout and stderr without panicking: `println!` panics when its stream cannot be
//! written (exit 101 and a backtrace for `wavetrace info S > /dev/full`, or a stdout redirected
//! to a log on a full disk). The crate's `outln!`, `out!` and `errln!` (defined in `lib.rs`) come
//! here instead.
//!
//! A closed pipe never reaches these: the default SIGPIPE ends the process first (see
//! `cli::restore_default_sigpipe`).

use std::fmt;
use std::io::Write;

/// Writes `args` to stdout and flushes it. When stdout cannot be written, says so on stderr and
/// exits with code 2, as an output file that cannot be written does (the files a command writes
/// are complete before it prints: they are written atomically, before the report).
pub fn stdout(args: fmt::Arguments) {
    let mut out = std::io::stdout().lock();
    if let Err(e) = out.write_fmt(args).and_then(|()| out.flush()) {
        stderr(format_args!("error: cannot write to stdout: {e}\n"));
        std::process::exit(2);
    }
}

/// Writes `args` to stderr; when stderr cannot be written, there is nowhere to say so, and the
/// message is dropped (the exit code still tells).
pub fn stderr(args: fmt::Arguments) {
    let _ = std::io::stderr().lock().write_fmt(args);
}
