//! The progress bar of a long render, over the frame's bands, on stderr.

/// A progress bar over a frame's bands, hidden when stderr is not a terminal or when `quiet`.
pub fn progress_bar(height: u32, quiet: bool) -> indicatif::ProgressBar {
    if quiet {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::with_draw_target(
        Some(crate::render::bands(height)),
        indicatif::ProgressDrawTarget::stderr_with_hz(10),
    );
    bar.set_style(
        indicatif::ProgressStyle::with_template("{spinner} {wide_bar} {pos}/{len} bands {elapsed}")
            .expect("static template"),
    );
    bar
}
