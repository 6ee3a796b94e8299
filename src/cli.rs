//! The command line: arguments and dispatch of `render`, `info`, `compare`, `bench`,
//! `accuracy` and `view`; each command's body lives with what it produces (`output`, `report`).
//!
//! `main` is thin: it checks the CPU, parses, runs, prints the error and maps it to an exit code
//! (0 success, 1 a failed check such as `compare --max-error`, 2 bad input or a CPU this build
//! cannot run on; clap's own usage errors are 2 too).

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
    let lacking = cpu_lacks();
    if !lacking.is_empty() {
        refuse_cpu(&lacking);
        return ExitCode::from(2);
    }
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

/// The instruction-set features this binary was compiled to use that the CPU does not have
/// (empty on every CPU it can run on). The build targets x86-64-v3 (`.cargo/config.toml`): run
/// on an older CPU, its first AVX2 instruction would kill it with SIGILL, so `main` asks first.
///
/// Asked of CPUID itself: `std::is_x86_feature_detected!` answers `true` without looking for a
/// feature the build enables at compile time, which is the very case here.
fn cpu_lacks() -> Vec<&'static str> {
    #[cfg(target_arch = "x86_64")]
    {
        let has = cpu_has();
        let built = [
            ("AVX", cfg!(target_feature = "avx"), has.avx),
            ("AVX2", cfg!(target_feature = "avx2"), has.avx2),
            ("FMA", cfg!(target_feature = "fma"), has.fma),
            ("BMI2", cfg!(target_feature = "bmi2"), has.bmi2),
        ];
        lacking(&built)
    }
    #[cfg(not(target_arch = "x86_64"))]
    Vec::new()
}

/// Says on stderr which features the CPU lacks. Written with plain `write(2)` calls of the
/// message's pieces, not `errln!`'s formatting: this code is compiled for x86-64-v3 too, and
/// the formatting's moves of 16-byte values were AVX instructions, which would kill the process
/// on a CPU without AVX before it said why.
#[cold]
#[inline(never)]
fn refuse_cpu(lacking: &[&str]) {
    let put = |s: &str| {
        #[cfg(unix)]
        // SAFETY: writes `s.len()` bytes from a live `&str` to file descriptor 2.
        unsafe {
            libc::write(2, s.as_ptr().cast(), s.len());
        }
        #[cfg(not(unix))]
        eprint!("{s}");
    };
    put("error: this build of wavetrace uses ");
    for (i, name) in lacking.iter().enumerate() {
        put(if i == 0 { "" } else { ", " });
        put(name);
    }
    put(
        ", which this CPU lacks (it was built for x86-64-v3, see .cargo/config.toml); build it \
         for this CPU with RUSTFLAGS=\"-C target-cpu=native\" cargo build --release\n",
    );
}

/// The names of `features` (name, compiled in, present) that are compiled in but not present.
fn lacking(features: &[(&'static str, bool, bool)]) -> Vec<&'static str> {
    features
        .iter()
        .filter(|&&(_, built, present)| built && !present)
        .map(|&(name, _, _)| name)
        .collect()
}

/// What `cpu_lacks` asks of the CPU.
#[cfg(target_arch = "x86_64")]
struct CpuFeatures {
    avx: bool,
    avx2: bool,
    fma: bool,
    bmi2: bool,
}

/// CPUID leaves 1 and 7 (Intel SDM vol. 2A, CPUID; AMD APM vol. 3, appendix E), with AVX and
/// its successors counted only where the OS saves the YMM registers (OSXSAVE set and XCR0's SSE
/// and AVX state bits on), as the SDM's detection recipe says.
#[cfg(target_arch = "x86_64")]
fn cpu_has() -> CpuFeatures {
    use std::arch::x86_64::{__cpuid, __cpuid_count};
    #[allow(unused_unsafe)]
    // SAFETY: CPUID exists on every x86-64 CPU; XGETBV is executed only when CPUID says the OS
    // enabled it (OSXSAVE).
    unsafe {
        let leaf1 = __cpuid(1);
        let max_leaf = __cpuid(0).eax;
        let leaf7_ebx = if max_leaf >= 7 {
            __cpuid_count(7, 0).ebx
        } else {
            0
        };
        let osxsave = leaf1.ecx & (1 << 27) != 0;
        let ymm_saved = osxsave && xcr0() & 0b110 == 0b110;
        CpuFeatures {
            avx: ymm_saved && leaf1.ecx & (1 << 28) != 0,
            avx2: ymm_saved && leaf7_ebx & (1 << 5) != 0,
            fma: ymm_saved && leaf1.ecx & (1 << 12) != 0,
            bmi2: leaf7_ebx & (1 << 8) != 0,
        }
    }
}

/// XCR0, read with XGETBV. The caller must have seen CPUID's OSXSAVE bit set.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "xsave")]
unsafe fn xcr0() -> u64 {
    // SAFETY: XGETBV with ECX = 0 is defined wherever OSXSAVE is set (the caller's check).
    unsafe { std::arch::x86_64::_xgetbv(0) }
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A feature counts as lacking only when the build uses it and the CPU has it not: a build
    /// for the default x86-64 target (nothing compiled in) runs on any CPU.
    #[test]
    fn lacking_names_the_compiled_in_features_the_cpu_has_not() {
        let features = [
            ("AVX", true, true),
            ("AVX2", true, false),
            ("FMA", false, false),
            ("BMI2", true, false),
        ];
        assert_eq!(lacking(&features), ["AVX2", "BMI2"]);
        assert!(lacking(&[("AVX2", false, false)]).is_empty());
    }

    /// The CPU the tests run on runs this build (it got this far), so CPUID must report every
    /// feature compiled in: a wrong bit or leaf in `cpu_has` would refuse every CPU.
    #[test]
    fn this_cpu_has_what_this_build_uses() {
        assert_eq!(cpu_lacks(), Vec::<&str>::new());
    }

    /// `cpu_has` reads the same bits as the standard library's runtime detection. In the
    /// default-target build (CI's second test run) `is_x86_feature_detected!` really asks the
    /// CPU, so every bit and leaf is compared; in the x86-64-v3 build it answers `true` for
    /// these features, which the CPU running the tests has (the test above).
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn cpuid_reading_agrees_with_std_detection() {
        let has = cpu_has();
        assert_eq!(has.avx, std::is_x86_feature_detected!("avx"), "AVX");
        assert_eq!(has.avx2, std::is_x86_feature_detected!("avx2"), "AVX2");
        assert_eq!(has.fma, std::is_x86_feature_detected!("fma"), "FMA");
        assert_eq!(has.bmi2, std::is_x86_feature_detected!("bmi2"), "BMI2");
    }
}
