//! `wavetrace compare`: the packet path against a scalar reference on the same BVH: image error,
//! primary-hit mismatches, ray counts, and optionally a heatmap of the difference.

use std::path::PathBuf;

use clap::Args;

use crate::error::{Error, Result};
use crate::render::policy::SceneOverrides;
use crate::render::{self, Mode, threads_in_use};
use crate::report::timing::{ms, timed_render};

#[derive(Args, Debug)]
pub struct CompareArgs {
    /// The scene file (TOML).
    pub scene: PathBuf,
    /// The reference to compare the packet path against.
    #[arg(long, value_enum, default_value_t = Against::Reference)]
    pub against: Against,
    /// Write a difference heatmap PNG here.
    #[arg(short, long)]
    pub out: Option<PathBuf>,
    /// Exit with status 1 when the max abs linear difference exceeds this.
    #[arg(long, allow_negative_numbers = true)]
    pub max_error: Option<f64>,
    /// Worker threads for both renders (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    #[command(flatten)]
    pub overrides: SceneOverrides,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Against {
    Reference,
    Reference64,
}

pub fn run(a: &CompareArgs) -> Result<()> {
    if let Some(out) = &a.out {
        crate::output::image::check_writable(out)?;
    }
    crate::output::interrupt::install(a.out.as_deref(), false);
    if let Some(m) = a.max_error
        && !(m >= 0.0)
    {
        return Err(Error::input(format!("--max-error {m}: must be >= 0")));
    }
    let scene = a
        .overrides
        .load_writing(&a.scene, a.out.as_deref().as_slice())?;
    let accel = a.overrides.accel(scene);
    let reference_mode = match a.against {
        Against::Reference => Mode::Reference,
        Against::Reference64 => Mode::Reference64,
    };
    let (pfb, pstats, ptime) = timed_render(&accel, Mode::Packet);
    let (rfb, rstats, rtime) = timed_render(&accel, reference_mode);
    let err = crate::output::metrics::compare(&pfb, &rfb);
    let mismatches = render::primary_mismatches(&accel, reference_mode);
    outln!(
        "scene: {} at {}x{}, {} threads",
        a.scene.display(),
        pfb.width,
        pfb.height,
        threads_in_use()
    );
    outln!(
        "packet {:.1} ms, {} {:.1} ms: speedup {:.2}x",
        ms(ptime),
        reference_mode.name(),
        ms(rtime),
        rtime.as_secs_f64() / ptime.as_secs_f64()
    );
    outln!(
        "linear RGB: max abs error {:.3e}, mean abs error {:.3e}, PSNR {:.2} dB",
        err.max_abs,
        err.mean_abs,
        err.psnr
    );
    outln!(
        "8-bit sRGB: {} pixels differ ({:.4}%), {} by more than 1",
        err.pixels_8bit_differ,
        100.0 * err.share_8bit_differ(),
        err.pixels_8bit_off_by_more_than_1
    );
    outln!(
        "primary hits: {} mismatches (hit/miss or primitive) of {}",
        mismatches,
        pfb.pixels.len()
    );
    outln!(
        "rays: packet {} , {} {}{}",
        pstats.total_rays(),
        reference_mode.name(),
        rstats.total_rays(),
        if pstats.rays == rstats.rays && pstats.shadow_rays == rstats.shadow_rays {
            " (equal per class)"
        } else {
            " (differ per class)"
        }
    );
    if err.non_finite > 0 {
        outln!("non-finite pixels in the packet image: {}", err.non_finite);
    }
    if let Some(out) = &a.out {
        let heat = crate::output::metrics::heatmap(&pfb, &rfb);
        let png = crate::output::image::encode_png(pfb.width, pfb.height, &heat)?;
        crate::output::interrupt::write_guarded(|| crate::output::image::write_atomic(out, &png))?;
        outln!(
            "wrote heatmap {}: per-pixel max channel |difference|, log scale: black <= {:.0e}, blue, magenta, red, yellow, white >= {:.0e}",
            out.display(),
            crate::output::metrics::HEAT_MIN,
            crate::output::metrics::HEAT_MAX
        );
    }
    if let Some(max) = a.max_error
        && !(err.max_abs <= max)
    {
        return Err(Error::Check(format!(
            "max abs error {:.3e} exceeds --max-error {max:.3e}",
            err.max_abs
        )));
    }
    Ok(())
}
