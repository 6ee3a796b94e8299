//! The viewer's camera controller: pointer, wheel and key input mapped onto the scene's pinhole
//! camera (orbit around the look-at point, pan, dolly, fly), reset, and the `[camera]` TOML block.
//!
//! Input arrives as the controller's own small event types, so the mapping is tested without a
//! window; `window.rs` translates winit's events into them.

use glam::DVec3;

use crate::scene::Camera;

/// Radians of orbit per pixel of drag: a drag across a 1280-pixel window turns about one turn.
pub const ORBIT_RADIANS_PER_PIXEL: f64 = 0.005;
/// The orbit stops this close (radians) to the up axis, where the camera basis would degenerate
/// (the scene loader rejects `up` within ~1e-3 of the view direction).
pub const POLE_MARGIN: f64 = 0.01;
/// One wheel notch (a "line") moves the camera this fraction of its distance to the look-at point.
pub const DOLLY_PER_NOTCH: f64 = 0.1;
/// Pixels of a touchpad's smooth scroll that count as one notch.
pub const PIXELS_PER_NOTCH: f64 = 40.0;
/// The closest dolly: a fraction of the starting distance, so the look-at point is never reached.
pub const MIN_DISTANCE_FRACTION: f64 = 1e-3;
/// Fly speed, in look-at distances per second (at least one world unit per second).
pub const FLY_DISTANCES_PER_SECOND: f64 = 0.5;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Button {
    Left,
    Right,
    Middle,
}

/// The keys the controller moves the camera with; everything else is the window loop's.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FlyKey {
    /// W / S: along the view direction.
    Forward,
    Back,
    /// A / D: along the camera's right vector.
    Left,
    Right,
    /// Q / E: along the scene's up vector.
    Down,
    Up,
}

const FLY_KEYS: [FlyKey; 6] = [
    FlyKey::Forward,
    FlyKey::Back,
    FlyKey::Left,
    FlyKey::Right,
    FlyKey::Down,
    FlyKey::Up,
];

/// What a drag does.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Drag {
    Orbit,
    Pan,
}

/// The camera and the input state that moves it.
#[derive(Clone, Debug)]
pub struct CameraController {
    /// The scene's camera, for `reset`.
    home: Camera,
    camera: Camera,
    pointer: Option<(f64, f64)>,
    drag: Option<Drag>,
    shift: bool,
    held: [bool; 6],
    /// Bumped on every change of the camera, so the window loop knows when the view moved.
    generation: u64,
}

fn v(a: [f32; 3]) -> DVec3 {
    DVec3::new(a[0] as f64, a[1] as f64, a[2] as f64)
}

fn f(a: DVec3) -> [f32; 3] {
    [a.x as f32, a.y as f32, a.z as f32]
}

/// Rodrigues' rotation of `x` about the unit axis `k` by `angle`.
fn rotate(x: DVec3, k: DVec3, angle: f64) -> DVec3 {
    let (s, c) = angle.sin_cos();
    x * c + k.cross(x) * s + k * k.dot(x) * (1.0 - c)
}

impl CameraController {
    pub fn new(home: Camera) -> Self {
        CameraController {
            home,
            camera: home,
            pointer: None,
            drag: None,
            shift: false,
            held: [false; 6],
            generation: 0,
        }
    }

    /// The current camera (width and height are the scene's; the window loop sets its own).
    pub fn camera(&self) -> Camera {
        self.camera
    }

    pub fn generation(&self) -> u64 {
        self.generation
    }

    /// Whether a drag or a fly key is in progress (the adaptive scale's "moving").
    pub fn is_interacting(&self) -> bool {
        self.drag.is_some() || self.held.iter().any(|&h| h)
    }

    fn set(&mut self, position: DVec3, look_at: DVec3) {
        let (p, t) = (f(position), f(look_at));
        // A move that rounds to nothing, or to a degenerate camera, is dropped.
        if p == t || !p.iter().chain(&t).all(|c| c.is_finite()) {
            return;
        }
        if (p, t) != (self.camera.position, self.camera.look_at) {
            self.camera.position = p;
            self.camera.look_at = t;
            self.generation += 1;
        }
    }

    /// The camera's unit forward, right and up vectors (the renderer's basis, in f64).
    fn basis(&self) -> (DVec3, DVec3, DVec3) {
        let forward = (v(self.camera.look_at) - v(self.camera.position)).normalize();
        let right = forward.cross(v(self.camera.up)).normalize();
        (forward, right, right.cross(forward))
    }

    fn distance(&self) -> f64 {
        (v(self.camera.look_at) - v(self.camera.position)).length()
    }

    /// Turns the camera around the look-at point: `yaw` about the scene's up axis, `pitch` about
    /// the camera's right vector (positive looks down from higher up), stopping `POLE_MARGIN`
    /// short of the poles.
    pub fn orbit(&mut self, yaw: f64, pitch: f64) {
        let up = v(self.camera.up).normalize();
        let target = v(self.camera.look_at);
        let offset = v(self.camera.position) - target;
        let dist = offset.length();
        // Angle of the offset from the up axis, in [0, π].
        let polar = (offset.dot(up) / dist).clamp(-1.0, 1.0).acos();
        let new_polar = (polar - pitch).clamp(POLE_MARGIN, std::f64::consts::PI - POLE_MARGIN);
        let (_, right, _) = self.basis();
        let pitched = rotate(offset, right, new_polar - polar);
        let turned = rotate(pitched, up, yaw);
        self.set(target + turned, target);
    }

    /// Moves position and look-at together by `dx`, `dy` pixels of the screen, scaled so that
    /// the point at the look-at distance follows the pointer. `height` is the image height.
    pub fn pan(&mut self, dx: f64, dy: f64, height: u32) {
        let (_, right, up) = self.basis();
        let per_pixel =
            2.0 * ((self.camera.vfov_deg as f64).to_radians() * 0.5).tan() * self.distance()
                / height.max(1) as f64;
        let shift = (up * dy - right * dx) * per_pixel;
        self.set(
            v(self.camera.position) + shift,
            v(self.camera.look_at) + shift,
        );
    }

    /// Moves the camera towards (positive `notches`) or away from the look-at point, by
    /// `DOLLY_PER_NOTCH` of the distance per notch, never closer than `MIN_DISTANCE_FRACTION` of
    /// the scene camera's distance.
    pub fn dolly(&mut self, notches: f64) {
        let target = v(self.camera.look_at);
        let offset = v(self.camera.position) - target;
        let home_dist = (v(self.home.look_at) - v(self.home.position)).length();
        let dist = offset.length();
        let new_dist =
            (dist * (1.0 - DOLLY_PER_NOTCH).powf(notches)).max(home_dist * MIN_DISTANCE_FRACTION);
        self.set(target + offset * (new_dist / dist), target);
    }

    /// Advances the held fly keys by `dt` seconds; look-at moves with the camera.
    pub fn advance(&mut self, dt: f64) {
        if !self.held.iter().any(|&h| h) || !(dt > 0.0) {
            return;
        }
        let (forward, right, _) = self.basis();
        let up = v(self.camera.up).normalize();
        let mut dir = DVec3::ZERO;
        for (k, key) in FLY_KEYS.iter().enumerate() {
            if self.held[k] {
                dir += match key {
                    FlyKey::Forward => forward,
                    FlyKey::Back => -forward,
                    FlyKey::Left => -right,
                    FlyKey::Right => right,
                    FlyKey::Down => -up,
                    FlyKey::Up => up,
                };
            }
        }
        let step = dir * (self.distance().max(1.0) * FLY_DISTANCES_PER_SECOND * dt);
        self.set(
            v(self.camera.position) + step,
            v(self.camera.look_at) + step,
        );
    }

    /// Back to the scene's camera.
    pub fn reset(&mut self) {
        if self.camera != self.home {
            self.camera = self.home;
            self.generation += 1;
        }
    }

    /// The window lost the keyboard and pointer: no key or button stays held (their releases
    /// would go to another window).
    pub fn on_focus_lost(&mut self) {
        self.held = [false; 6];
        self.drag = None;
        self.shift = false;
    }

    pub fn on_shift(&mut self, pressed: bool) {
        self.shift = pressed;
    }

    pub fn on_fly_key(&mut self, key: FlyKey, pressed: bool) {
        let k = FLY_KEYS.iter().position(|&x| x == key).expect("listed");
        self.held[k] = pressed;
    }

    /// A button press starts a drag (left orbits, left with shift or right pans); a release
    /// ends it.
    pub fn on_button(&mut self, button: Button, pressed: bool) {
        self.drag = match (pressed, button) {
            (false, _) => None,
            (true, Button::Left) if self.shift => Some(Drag::Pan),
            (true, Button::Left) => Some(Drag::Orbit),
            (true, Button::Right | Button::Middle) => Some(Drag::Pan),
        };
    }

    /// The pointer moved to `(x, y)` window pixels; `height` is the image height for panning.
    pub fn on_pointer(&mut self, x: f64, y: f64, height: u32) {
        if let (Some((px, py)), Some(drag)) = (self.pointer, self.drag) {
            let (dx, dy) = (x - px, y - py);
            match drag {
                // Dragging right turns the scene right (the camera goes left around it);
                // dragging down lifts the camera.
                Drag::Orbit => {
                    self.orbit(-dx * ORBIT_RADIANS_PER_PIXEL, dy * ORBIT_RADIANS_PER_PIXEL)
                }
                Drag::Pan => self.pan(dx, dy, height),
            }
        }
        self.pointer = Some((x, y));
    }

    pub fn on_pointer_left(&mut self) {
        self.pointer = None;
    }

    /// Wheel notches away from the user (positive) dolly in.
    pub fn on_wheel_lines(&mut self, lines: f64) {
        self.dolly(lines);
    }

    pub fn on_wheel_pixels(&mut self, pixels: f64) {
        self.dolly(pixels / PIXELS_PER_NOTCH);
    }

    /// The current camera as a `[camera]` block (see `camera_toml`).
    pub fn toml(&self) -> String {
        camera_toml(&self.camera)
    }
}

/// `camera` as a `[camera]` block a scene file accepts: f32 values printed shortest-exact, so
/// pasting it back gives the same camera bit for bit.
pub fn camera_toml(c: &Camera) -> String {
    let a = |x: [f32; 3]| format!("[{:?}, {:?}, {:?}]", x[0], x[1], x[2]);
    format!(
        "[camera]\nposition = {}\nlook_at = {}\nup = {}\nvfov = {:?}\nwidth = {}\nheight = {}\n",
        a(c.position),
        a(c.look_at),
        a(c.up),
        c.vfov_deg,
        c.width,
        c.height
    )
}
