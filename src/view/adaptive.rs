//! Adaptive resolution: while the camera moves, render at 1/d of the window's width and height
//! when full frames are too slow, and upscale; when it stops, full resolution again.
//!
//! The rule: moving, after a frame at divisor d took t ms, the next divisor is the smallest
//! integer d' in 1..=MAX_DIVISOR with t·(d/d')² ≤ FRAME_BUDGET_MS (frame time taken as
//! proportional to pixel count), i.e. d' = ⌈d·√(t / budget)⌉. Still, d' = 1.

use std::time::Duration;

/// 33 ms: the frame time of 30 fps, the slowest that still feels interactive.
pub const FRAME_BUDGET_MS: f64 = 33.0;
/// The coarsest scale, 1/8 in each direction (1280×720 → 160×90): below that the picture no
/// longer shows what the camera is looking at.
pub const MAX_DIVISOR: u32 = 8;
/// The camera counts as moving for this long after its last change, so that wheel notches and
/// short drags, which arrive as separate events, do not flip the scale at every frame.
pub const MOTION_LINGER: Duration = Duration::from_millis(200);

/// The divisor for the next frame, from the last frame's divisor and time (see the module doc).
pub fn next_divisor(moving: bool, divisor: u32, frame_ms: f64) -> u32 {
    if !(moving && frame_ms.is_finite() && frame_ms > 0.0) {
        return 1;
    }
    let d = divisor.clamp(1, MAX_DIVISOR) as f64;
    let ideal = d * (frame_ms / FRAME_BUDGET_MS).sqrt();
    // The tiny slack keeps a frame that lands exactly on the budget at its divisor.
    ((ideal - 1e-9).ceil() as u32).clamp(1, MAX_DIVISOR)
}

/// The render size at `divisor` for a `width` × `height` window (rounded up, at least 1).
pub fn scaled_size(width: u32, height: u32, divisor: u32) -> (u32, u32) {
    let d = divisor.max(1);
    (width.div_ceil(d).max(1), height.div_ceil(d).max(1))
}
