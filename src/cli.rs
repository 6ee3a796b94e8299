//! The command line: arguments and dispatch of `render`, `info`, `compare`, `bench` and
//! `accuracy`; each command's body lives with what it produces (`output`, `report`).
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
}

/// Parses the command line, runs it, and maps the outcome to an exit code.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(e.exit_code())
        }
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
    }
}
