//! What leaves the renderer: image files (PNG, PFM) written atomically, the comparison of two
//! framebuffers (error metrics and heatmaps), and the clean-up of a partial file on interruption.

pub mod console;
pub mod image;
pub mod interrupt;
pub mod metrics;
pub mod progress;
pub mod render_file;
