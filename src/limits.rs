//! Resource limits checked before anything big is allocated: a render's memory estimate against
//! the memory the machine has available.

use crate::error::{Error, Result};
use crate::scene::Scene;
use crate::scene::generate::available_memory_bytes;

/// Bytes a render of `scene` needs beyond the scene itself: BVH, build temporaries, and two
/// framebuffers (a `compare` holds both images).
pub fn render_bytes(scene: &Scene) -> u64 {
    let pixels = scene.camera.width as u64 * scene.camera.height as u64;
    let spheres = scene.spheres.len() as u64;
    // BVH: at most 2n − 1 sparse nodes of 32 bytes during the build, plus 32-byte references
    // and 24-byte boxes per sphere.
    let bvh = spheres * (2 * 32 + 32 + 24);
    pixels * 12 * 2 + bvh
}

pub fn format_bytes(b: u64) -> String {
    let b = b as f64;
    if b >= 1e9 {
        format!("{:.1} GB", b / 1e9)
    } else if b >= 1e6 {
        format!("{:.1} MB", b / 1e6)
    } else {
        format!("{:.0} kB", b / 1e3)
    }
}

/// Refuses a render that would not fit in the available memory.
pub fn check_render_memory(scene: &Scene) -> Result<()> {
    let need = render_bytes(scene);
    if let Some(avail) = available_memory_bytes()
        && need > avail
    {
        return Err(Error::input(format!(
            "this render would need about {} but only {} is available",
            format_bytes(need),
            format_bytes(avail)
        )));
    }
    Ok(())
}
