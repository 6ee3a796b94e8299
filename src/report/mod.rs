//! Measurement reports built on the library's API: `bench` (frame and per-class timing), the
//! generator-size scaling sweep, the speed-against-error `accuracy` report, and the table, timing
//! and plot helpers they share.

pub mod accuracy;
pub mod bench;
pub mod compare;
pub mod info;
pub mod plot;
pub mod scaling;
pub mod table;
pub mod timing;

use std::path::Path;

use crate::error::{Error, Result};

/// Creates `dir` and proves a file can be created in it, before minutes of measuring.
pub fn prepare_out_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| {
        Error::input(format!(
            "{}: cannot create output directory: {e}",
            dir.display()
        ))
    })?;
    let probe = dir.join(format!(".wavetrace-probe.{}", std::process::id()));
    std::fs::File::create(&probe)
        .map_err(|e| Error::input(format!("{}: cannot write output: {e}", dir.display())))?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

/// "Intel(R) Xeon(R) ... (2 cores)" from /proc/cpuinfo, or what little the platform tells.
pub fn machine_name() -> String {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let model = std::fs::read_to_string("/proc/cpuinfo").ok().and_then(|s| {
        s.lines()
            .find(|l| l.starts_with("model name"))
            .and_then(|l| l.split_once(':'))
            .map(|(_, v)| v.trim().to_string())
    });
    format!(
        "{} ({cores} cores)",
        model.unwrap_or_else(|| std::env::consts::ARCH.to_string())
    )
}

/// Prints a report as pretty JSON (`--json`) or through its text printer.
pub fn print_report<R: serde::Serialize>(json: bool, report: &R, text: impl FnOnce(&R)) {
    if json {
        outln!(
            "{}",
            serde_json::to_string_pretty(report).expect("report serializes")
        );
    } else {
        text(report);
    }
}
