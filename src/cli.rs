//! The command line: arguments and dispatch of `render`, `info`, `compare`, `bench`,
//! `accuracy` and `view`; each command's body lives with what it produces (`output`, `report`).
//!
//! `main` is thin: it parses, runs, prints the error and maps it to an exit code (0 success, 1 a
//! failed check such as `compare --max-error`, 2 bad input; clap's own usage errors are 2 too).

use std::process::ExitCode;

use clap::{Parser, Subcommand};

use crate::error::Result;
use crate::render::with_threads;
use crate::{output, report};

#[derive(Parser, Debug)]
#[command(
    name = "wavetrace",
    version,
    about = "A data-oriented SIMD packet Whitted ray tracer"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Render a scene to a PNG (8-bit sRGB), PFM or EXR (linear float) file.
    Render(output::render_file::RenderArgs),
    /// Describe a scene: primitive and material counts, lights, camera, memory.
    Info(report::info::InfoArgs),
    /// Render with the packet path and a reference, and report how far apart they are.
    Compare(report::compare::CompareArgs),
    /// Time frames of a scene (or, with --scaling, the field generator at several sizes).
    Bench(report::bench::BenchArgs),
    /// Measure speed against error for each speed/accuracy knob, against the f64 reference.
    Accuracy(report::accuracy::AccuracyArgs),
    /// Open an interactive window that renders the scene continuously (packet path).
    View(crate::view::ViewArgs),
}

/// Parses the command line, runs it, and maps the outcome to an exit code.
pub fn main() -> ExitCode {
    restore_default_sigpipe();
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            errln!("error: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}

/// Rust starts programs with SIGPIPE ignored, so a write to a closed pipe fails with EPIPE and
/// `println!` panics (exit 101 and a backtrace for `wavetrace info S | head -1`). Every command
/// prints its report to stdout, so the Unix default is restored once here rather than at each
/// print site: a closed stdout ends the process quietly, as it ends `cat` or `ripgrep`. Output
/// files are regular files, never pipes, so an atomic write cannot be cut by SIGPIPE.
fn restore_default_sigpipe() {
    #[cfg(unix)]
    // SAFETY: called first in `main`, before any thread exists; it only changes the disposition
    // of one signal to the system default.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Render(a) => with_threads(a.threads, || output::render_file::run(&a)),
        Command::Info(a) => report::info::run(&a),
        Command::Compare(a) => with_threads(a.threads, || report::compare::run(&a)),
        Command::Bench(a) if a.scaling => report::scaling::run(&a),
        Command::Bench(a) => report::bench::run(&a),
        Command::Accuracy(a) => report::accuracy::run(&a),
        Command::View(a) => crate::view::run(&a),
    }
}
