//! The window loop: winit events → camera controller and knobs; one render thread that owns the
//! `Accel` and renders on the rayon pool; softbuffer presents the (upscaled) frame plus overlay.
//!
//! At most one frame is ever asked for: the loop submits the next request only when the last
//! frame has come back, with the camera as it is at that moment, so the picture lags the input by
//! at most the frame in flight and nothing queues up behind a slow frame.

use std::num::NonZeroU32;
use std::path::PathBuf;
use std::rc::Rc;
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

use winit::application::ApplicationHandler;
use winit::event::{ElementState, MouseButton, MouseScrollDelta, WindowEvent};
use winit::event_loop::{ActiveEventLoop, EventLoop, EventLoopProxy, OwnedDisplayHandle};
use winit::keyboard::{KeyCode, PhysicalKey};
use winit::window::{Window, WindowId};

use super::adaptive::{self, MOTION_LINGER};
use super::camera::{Button, CameraController, FlyKey};
use super::frame::{Frame, Knobs, Request, SrgbLut, render_frame};
use super::overlay::Overlay;
use super::{Summary, controls_help};
use crate::accel::Accel;
use crate::error::{Error, Result};
use crate::render::Mode;

/// The overlay's ms/frame (median), fps and Mrays/s are over the frames of this last stretch,
/// so that they read steadily.
const OVERLAY_WINDOW: Duration = Duration::from_secs(1);

/// `1234567` as `1,234,567`, for the overlay.
fn thousands(n: u64) -> String {
    let digits = n.to_string();
    let mut out = String::new();
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i).is_multiple_of(3) {
            out.push(',');
        }
        out.push(c);
    }
    out
}

/// What the viewer is asked to do, from the command line.
pub struct Options {
    pub title: String,
    pub scene_name: String,
    pub threads: usize,
    pub exit_after: Option<u64>,
    pub screenshot: Option<PathBuf>,
}

/// The one-request mailbox between the window loop and the render thread.
#[derive(Default)]
struct Mailbox {
    state: Mutex<(Option<Request>, bool)>, // (the pending request, quit)
    wake: Condvar,
}

impl Mailbox {
    fn submit(&self, req: Request) {
        let mut s = self.state.lock().expect("mailbox");
        debug_assert!(s.0.is_none(), "a second frame was queued");
        s.0 = Some(req);
        self.wake.notify_one();
    }

    fn quit(&self) {
        self.state.lock().expect("mailbox").1 = true;
        self.wake.notify_one();
    }

    /// Waits for a request; `None` once told to quit.
    fn take(&self) -> Option<Request> {
        let mut s = self.state.lock().expect("mailbox");
        loop {
            if s.1 {
                return None;
            }
            if let Some(r) = s.0.take() {
                return Some(r);
            }
            s = self.wake.wait(s).expect("mailbox");
        }
    }
}

fn render_thread(
    mut accel: Accel,
    pool: rayon::ThreadPool,
    mailbox: Arc<Mailbox>,
    proxy: EventLoopProxy<Box<Frame>>,
) {
    let lut = pool.install(SrgbLut::new);
    while let Some(req) = mailbox.take() {
        let frame = pool.install(|| render_frame(&mut accel, &req, &lut));
        if proxy.send_event(Box::new(frame)).is_err() {
            return;
        }
    }
}

struct App {
    opts: Options,
    sphere_count: usize,
    ctl: CameraController,
    knobs: Knobs,
    /// The window's size in pixels: the full render resolution.
    size: (u32, u32),
    mailbox: Arc<Mailbox>,
    in_flight: bool,
    /// H was pressed: show the heat map of this camera generation until the view changes.
    heat: Option<u64>,
    window: Option<Rc<Window>>,
    surface: Option<softbuffer::Surface<OwnedDisplayHandle, Rc<Window>>>,
    overlay: Overlay,
    last: Option<Box<Frame>>,
    /// When the camera last changed, and to which generation.
    moved_at: Instant,
    seen_generation: u64,
    last_submit: Instant,
    /// Screenshots asked for (by P or by the end of a scripted run), written from the next
    /// full-resolution frame.
    shot: Option<PathBuf>,
    shots_taken: u32,
    exiting: bool,
    summary: Summary,
    /// Arrival time, render time and rays of the frames of the last `OVERLAY_WINDOW`.
    recent: std::collections::VecDeque<(Instant, Duration, u64)>,
    error: Option<Error>,
}

impl App {
    fn moving(&mut self) -> bool {
        let g = self.ctl.generation();
        if g != self.seen_generation {
            self.seen_generation = g;
            self.moved_at = Instant::now();
        }
        self.ctl.is_interacting() || self.moved_at.elapsed() < MOTION_LINGER
    }

    /// Asks for the next frame unless one is in flight (or the heat map is on show).
    fn submit(&mut self) {
        if self.in_flight || self.exiting {
            return;
        }
        let now = Instant::now();
        self.ctl
            .advance(now.duration_since(self.last_submit).as_secs_f64());
        self.last_submit = now;
        let moving = self.moving();
        if let Some(g) = self.heat
            && g != self.ctl.generation()
        {
            self.heat = None;
        }
        let heat = self.heat.is_some();
        if heat
            && let Some(last) = &self.last
            && last.request.heat
            && last.request.generation == self.ctl.generation()
            && last.request.knobs == self.knobs
            && self.shot.is_none()
        {
            return; // the heat map is computed on demand, once per view
        }
        let divisor = match (&self.last, self.shot.is_some()) {
            (_, true) | (None, _) => 1,
            (Some(last), false) => adaptive::next_divisor(
                moving,
                last.request.divisor,
                last.render_time.as_secs_f64() * 1e3,
            ),
        };
        let mut camera = self.ctl.camera();
        (camera.width, camera.height) = self.size;
        self.mailbox.submit(Request {
            camera,
            knobs: self.knobs,
            divisor,
            heat,
            generation: self.ctl.generation(),
        });
        self.in_flight = true;
    }

    fn fail(&mut self, event_loop: &ActiveEventLoop, e: Error) {
        self.error.get_or_insert(e);
        self.exiting = true;
        event_loop.exit();
    }

    fn next_shot_path(&mut self) -> PathBuf {
        loop {
            self.shots_taken += 1;
            let p = PathBuf::from(format!("wavetrace-view-{:03}.png", self.shots_taken));
            if !p.exists() {
                return p;
            }
        }
    }

    fn on_frame(&mut self, event_loop: &ActiveEventLoop, frame: Box<Frame>) {
        self.in_flight = false;
        self.summary.record(frame.render_time);
        let now = Instant::now();
        self.recent
            .push_back((now, frame.render_time, frame.stats.total_rays()));
        while self
            .recent
            .front()
            .is_some_and(|r| now.duration_since(r.0) > OVERLAY_WINDOW)
        {
            self.recent.pop_front();
        }
        let done = self
            .opts
            .exit_after
            .is_some_and(|n| self.summary.frames() >= n);
        if done && self.shot.is_none() {
            self.shot = self.opts.screenshot.clone();
        }
        if frame.is_full()
            && let Some(path) = self.shot.take()
        {
            match frame.write_screenshot(&path) {
                Ok(()) => errln!("wrote screenshot {}", path.display()),
                Err(e) => return self.fail(event_loop, e),
            }
            if done {
                self.last = Some(frame);
                self.exiting = true;
                event_loop.exit();
                return;
            }
        } else if done && self.shot.is_none() {
            self.last = Some(frame);
            self.exiting = true;
            event_loop.exit();
            return;
        }
        self.last = Some(frame);
        if let Some(w) = &self.window {
            w.request_redraw();
        }
        self.submit();
    }

    fn overlay_lines(&self, frame: &Frame) -> Vec<String> {
        let (w, h) = self.size;
        let (fw, fh) = (frame.fb.width, frame.fb.height);
        let times: Vec<f64> = self
            .recent
            .iter()
            .map(|r| r.1.as_secs_f64() * 1e3)
            .collect();
        let ms = crate::report::timing::median(&times);
        let fps = match (self.recent.front(), self.recent.back()) {
            (Some(a), Some(b)) if self.recent.len() > 1 => {
                (self.recent.len() - 1) as f64 / b.0.duration_since(a.0).as_secs_f64()
            }
            _ => 1e3 / ms,
        };
        let rays: u64 = self.recent.iter().map(|r| r.2).sum();
        let mrays = rays as f64 / (times.iter().sum::<f64>() * 1e-3).max(1e-9) / 1e6;
        let s = &frame.stats;
        let scale = if (fw, fh) == (w, h) {
            String::new()
        } else {
            format!(" (moving: 1/{} → {fw}×{fh})", frame.request.divisor)
        };
        let mode = if frame.request.heat {
            "heat map |packet − reference f32|".to_string()
        } else {
            match frame.request.knobs.mode {
                Mode::Packet => "packet (8-wide)".to_string(),
                m => format!("{} (scalar f32)", m.name()),
            }
        };
        let mut lines = vec![
            format!(
                "{} · {} spheres · {} threads",
                self.opts.scene_name,
                thousands(self.sphere_count as u64),
                self.opts.threads
            ),
            format!("{mode} · {w}×{h}{scale}"),
            format!("{ms:.1} ms/frame · {fps:.1} fps · {mrays:.1} Mrays/s"),
            format!(
                "rays per frame: {} primary · {} shadow · {} reflection",
                thousands(s.primary_rays()),
                thousands(s.total_shadow_rays()),
                thousands(s.reflection_rays())
            ),
            frame.request.knobs.describe(),
        ];
        if frame.request.heat {
            lines.push(format!(
                "heat: black ≤ {:.0e}, blue, magenta, red, yellow, white ≥ {:.0e}",
                crate::output::metrics::HEAT_MIN,
                crate::output::metrics::HEAT_MAX
            ));
        }
        lines.extend(controls_help().iter().map(|s| s.to_string()));
        lines
    }

    fn present(&mut self) -> Result<()> {
        let Some(lines) = self.last.as_ref().map(|f| self.overlay_lines(f)) else {
            return Ok(());
        };
        let (Some(surface), Some(frame)) = (self.surface.as_mut(), self.last.as_ref()) else {
            return Ok(());
        };
        let (w, h) = self.size;
        let (Some(nw), Some(nh)) = (NonZeroU32::new(w), NonZeroU32::new(h)) else {
            return Ok(());
        };
        let fail = |e: softbuffer::SoftBufferError| Error::input(format!("presenting: {e}"));
        surface.resize(nw, nh).map_err(fail)?;
        let mut buf = surface.buffer_mut().map_err(fail)?;
        let (fw, fh) = (frame.fb.width as usize, frame.fb.height as usize);
        let (w, h) = (w as usize, h as usize);
        // Nearest-neighbour upscale of a reduced frame (or a frame of the size before a resize).
        let xs: Vec<usize> = (0..w).map(|x| (x * fw / w).min(fw - 1)).collect();
        for (y, row) in buf.chunks_exact_mut(w).enumerate() {
            let src = &frame.pixels[((y * fh / h).min(fh - 1)) * fw..][..fw];
            if fw == w {
                row.copy_from_slice(src);
            } else {
                for (p, &sx) in row.iter_mut().zip(&xs) {
                    *p = src[sx];
                }
            }
        }
        self.overlay.draw(&mut buf, w, h, &lines);
        buf.present().map_err(fail)
    }

    fn on_key(&mut self, event_loop: &ActiveEventLoop, code: KeyCode, pressed: bool, repeat: bool) {
        let fly = match code {
            KeyCode::KeyW => Some(FlyKey::Forward),
            KeyCode::KeyS => Some(FlyKey::Back),
            KeyCode::KeyA => Some(FlyKey::Left),
            KeyCode::KeyD => Some(FlyKey::Right),
            KeyCode::KeyQ => Some(FlyKey::Down),
            KeyCode::KeyE => Some(FlyKey::Up),
            _ => None,
        };
        if let Some(k) = fly {
            self.ctl.on_fly_key(k, pressed);
            return;
        }
        if !pressed || repeat {
            return;
        }
        match code {
            KeyCode::Escape => {
                self.exiting = true;
                event_loop.exit();
            }
            KeyCode::KeyR => self.ctl.reset(),
            KeyCode::KeyC => {
                let mut cam = self.ctl.camera();
                (cam.width, cam.height) = self.size;
                out!("{}", super::camera::camera_toml(&cam));
            }
            KeyCode::KeyM => self.knobs.toggle_mode(),
            KeyCode::KeyH => {
                self.heat = match self.heat {
                    Some(_) => None,
                    None => Some(self.ctl.generation()),
                }
            }
            KeyCode::BracketLeft => self.knobs.change_depth(-1),
            KeyCode::BracketRight => self.knobs.change_depth(1),
            KeyCode::KeyO => self.knobs.toggle_offset(),
            KeyCode::KeyX => self.knobs.cycle_approx_math(),
            KeyCode::KeyP => {
                let p = self.next_shot_path();
                self.shot = Some(p);
            }
            _ => {}
        }
    }
}

impl ApplicationHandler<Box<Frame>> for App {
    fn resumed(&mut self, event_loop: &ActiveEventLoop) {
        if self.window.is_some() {
            return;
        }
        let attrs = Window::default_attributes()
            .with_title(self.opts.title.clone())
            .with_inner_size(winit::dpi::PhysicalSize::new(self.size.0, self.size.1));
        let window = match event_loop.create_window(attrs) {
            Ok(w) => Rc::new(w),
            Err(e) => {
                return self.fail(
                    event_loop,
                    Error::input(format!("cannot open a window: {e}")),
                );
            }
        };
        let made = softbuffer::Context::new(event_loop.owned_display_handle())
            .and_then(|ctx| softbuffer::Surface::new(&ctx, window.clone()));
        match made {
            Ok(s) => self.surface = Some(s),
            Err(e) => {
                return self.fail(
                    event_loop,
                    Error::input(format!("cannot draw into the window: {e}")),
                );
            }
        }
        self.window = Some(window);
        self.submit();
    }

    fn user_event(&mut self, event_loop: &ActiveEventLoop, frame: Box<Frame>) {
        self.on_frame(event_loop, frame);
    }

    fn window_event(&mut self, event_loop: &ActiveEventLoop, _: WindowId, event: WindowEvent) {
        let before = (
            self.ctl.generation(),
            self.knobs,
            self.heat,
            self.shot.is_some(),
        );
        match event {
            WindowEvent::CloseRequested => {
                self.exiting = true;
                event_loop.exit();
            }
            WindowEvent::Resized(s) => {
                if s.width > 0 && s.height > 0 {
                    self.size = (s.width, s.height);
                }
                if let Some(w) = &self.window {
                    w.request_redraw();
                }
            }
            WindowEvent::RedrawRequested => {
                if let Err(e) = self.present() {
                    self.fail(event_loop, e);
                }
            }
            WindowEvent::Focused(false) => self.ctl.on_focus_lost(),
            WindowEvent::ModifiersChanged(m) => self.ctl.on_shift(m.state().shift_key()),
            WindowEvent::MouseInput { state, button, .. } => {
                let b = match button {
                    MouseButton::Left => Button::Left,
                    MouseButton::Right => Button::Right,
                    MouseButton::Middle => Button::Middle,
                    _ => return,
                };
                self.ctl.on_button(b, state == ElementState::Pressed);
            }
            WindowEvent::CursorMoved { position, .. } => {
                self.ctl.on_pointer(position.x, position.y, self.size.1)
            }
            WindowEvent::CursorLeft { .. } => self.ctl.on_pointer_left(),
            WindowEvent::MouseWheel { delta, .. } => match delta {
                MouseScrollDelta::LineDelta(_, y) => self.ctl.on_wheel_lines(y as f64),
                MouseScrollDelta::PixelDelta(p) => self.ctl.on_wheel_pixels(p.y),
            },
            WindowEvent::KeyboardInput { event, .. } => {
                if let PhysicalKey::Code(code) = event.physical_key {
                    self.on_key(
                        event_loop,
                        code,
                        event.state == ElementState::Pressed,
                        event.repeat,
                    );
                }
            }
            _ => {}
        }
        let after = (
            self.ctl.generation(),
            self.knobs,
            self.heat,
            self.shot.is_some(),
        );
        if before != after || self.ctl.is_interacting() {
            self.submit(); // wakes the loop when the heat map was on show
        }
    }
}

/// Opens the window and runs until Esc, the window closes or `--exit-after` frames are done.
pub fn run(accel: Accel, pool: rayon::ThreadPool, opts: Options) -> Result<Summary> {
    let event_loop = EventLoop::<Box<Frame>>::with_user_event()
        .build()
        .map_err(|e| {
            Error::input(format!(
                "cannot open the display: {e}; use `wavetrace render`"
            ))
        })?;
    let home = accel.scene.camera;
    let knobs = Knobs {
        mode: Mode::Packet,
        settings: accel.scene.settings,
    };
    let sphere_count = accel.scene.spheres.len();
    let mailbox = Arc::new(Mailbox::default());
    let thread = {
        let (mailbox, proxy) = (mailbox.clone(), event_loop.create_proxy());
        std::thread::Builder::new()
            .name("wavetrace-render".into())
            .spawn(move || render_thread(accel, pool, mailbox, proxy))
            .map_err(|e| Error::input(format!("cannot start the render thread: {e}")))?
    };
    let now = Instant::now();
    let mut app = App {
        opts,
        sphere_count,
        ctl: CameraController::new(home),
        knobs,
        size: (home.width, home.height),
        mailbox: mailbox.clone(),
        in_flight: false,
        heat: None,
        window: None,
        surface: None,
        overlay: Overlay::new(),
        last: None,
        moved_at: now - MOTION_LINGER,
        seen_generation: 0,
        last_submit: now,
        shot: None,
        shots_taken: 0,
        exiting: false,
        summary: Summary::new(),
        recent: Default::default(),
        error: None,
    };
    let result = event_loop.run_app(&mut app);
    mailbox.quit();
    // The render thread finishes the frame in flight, finds the loop gone and ends.
    let _ = thread.join();
    if let Some(e) = app.error {
        return Err(e);
    }
    result.map_err(|e| Error::input(format!("the window loop failed: {e}")))?;
    Ok(app.summary)
}
