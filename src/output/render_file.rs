//! `wavetrace render`: load a scene, build, render in one mode, and write the image atomically.

use std::path::PathBuf;
use std::time::Instant;

use clap::Args;

use crate::error::Result;
use crate::output::progress::progress_bar;
use crate::render::policy::SceneOverrides;
use crate::render::{self, Mode, threads_in_use};
use crate::report::info::counts_line;
use crate::report::timing::ms;

#[derive(Args, Debug)]
pub struct RenderArgs {
    /// The scene file (TOML).
    pub scene: PathBuf,
    /// Output file: .png (8-bit sRGB), .pfm or .exr (linear float).
    #[arg(short, long, default_value = "out.png")]
    pub out: PathBuf,
    /// Which renderer to run.
    #[arg(long, value_enum, default_value_t = Mode::Packet)]
    pub mode: Mode,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Print nothing but errors; no progress bar.
    #[arg(long, short)]
    pub quiet: bool,
    #[command(flatten)]
    pub overrides: SceneOverrides,
}

pub fn run(a: &RenderArgs) -> Result<()> {
    crate::output::image::check_writable(&a.out)?;
    crate::output::interrupt::install(Some(&a.out), a.quiet);
    let start = Instant::now();
    let scene = a.overrides.load_writing(&a.scene, &[a.out.as_path()])?;
    let load_time = start.elapsed();
    if !a.quiet {
        crate::scene::light_check::print_warnings(&scene);
    }
    let (w, h) = (scene.camera.width, scene.camera.height);
    let say = |s: String| {
        if !a.quiet {
            outln!("{s}");
        }
    };
    say(format!(
        "scene: {} ({})",
        a.scene.display(),
        counts_line(&scene)
    ));
    say(format!(
        "resolution: {w}x{h}, {} sample{} per pixel, max depth {}, mode {}, {} threads",
        scene.settings.samples,
        if scene.settings.samples == 1 { "" } else { "s" },
        scene.settings.max_depth,
        a.mode.name(),
        threads_in_use()
    ));
    let accel = a.overrides.accel(scene);
    if !a.quiet {
        for w in accel.overlap_warnings(a.overrides.build_params()) {
            errln!("warning: {w}");
        }
    }
    let bar = progress_bar(h, a.quiet);
    let start = Instant::now();
    let (fb, stats) = render::render(&accel, a.mode, &|| bar.inc(1));
    let render_time = start.elapsed();
    bar.finish_and_clear();
    let start = Instant::now();
    crate::output::interrupt::write_guarded(|| {
        crate::output::image::write_framebuffer(&a.out, &fb)
    })?;
    let write_time = start.elapsed();
    say(format!(
        "time: load {:.1} ms, build {:.1} ms, render {:.1} ms, write {:.1} ms",
        ms(load_time),
        ms(accel.build_time),
        ms(render_time),
        ms(write_time)
    ));
    for line in stats.describe() {
        say(line);
    }
    say(format!(
        "rays: {} total ({} primary, {} shadow, {} reflection), {:.2} Mrays/s",
        stats.total_rays(),
        stats.primary_rays(),
        stats.total_shadow_rays(),
        stats.reflection_rays(),
        stats.total_rays() as f64 / render_time.as_secs_f64() / 1e6
    ));
    say(format!("wrote {}", a.out.display()));
    Ok(())
}
