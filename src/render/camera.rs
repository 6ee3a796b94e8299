//! The camera: primary rays through each pixel (pinhole or orthographic), scalar and 8-wide; the
//! sub-pixel sample pattern; and `fit`, which moves the camera to frame the geometry.
//!
//! The basis and scale factors are computed once in the renderer's precision; both forms then use
//! the same operations, so the f32 scalar and packet paths shoot bit-identical primary rays.

use crate::geometry::KernelConfig;
use crate::real::{Real, Vec3R};
use crate::scene::check::shown;
use crate::scene::{Camera, Projection, Scene};
use crate::simd::{self, F8, Vec3x8};

/// The most samples per pixel `[render] samples` accepts: 16×16 strata. More buys nothing a
/// box filter can show and multiplies the frame time.
pub const MAX_SAMPLES: u32 = 256;

/// The share of the frame's tighter side that `fit` fills: 5% margin on each side.
pub const FIT_FILL: f64 = 0.9;

/// The camera reduced to what ray generation needs, in precision `R`.
#[derive(Clone, Copy, Debug)]
pub struct CameraBasis<R: Real> {
    pub origin: R::V,
    pub forward: R::V,
    pub right: R::V,
    pub up: R::V,
    /// `2 / width` and `2 / height`.
    pub inv_w2: R,
    pub inv_h2: R,
    /// Perspective: `tan(vfov / 2) · aspect` and `tan(vfov / 2)`. Orthographic: half the view's
    /// width and height in world units.
    pub scale_x: R,
    pub scale_y: R,
    /// Orthographic: every ray runs along `forward` from its own point on the image plane.
    pub orthographic: bool,
}

/// Sub-pixel position of sample `s` of `n`, in [0, 1)²: the 2-D Hammersley set, x = (s + ½)/n,
/// y = the base-2 radical inverse of s shifted by 1/(2n). For n a power of two it is a (0, m, 2)
/// net: every 1/n-wide column, row and elementary rectangle holds one sample (stratified); for
/// other n the columns still are. n = 1 gives the pixel centre. Fixed, so frames are
/// deterministic and independent of the thread count.
pub fn sample_offset(s: u32, n: u32) -> [f32; 2] {
    debug_assert!(s < n);
    let radical_inverse = (s.reverse_bits() as f64) / (1u64 << 32) as f64;
    let nf = n as f64;
    [
        ((s as f64 + 0.5) / nf) as f32,
        (radical_inverse + 0.5 / nf) as f32,
    ]
}

/// The pixel centre, the one sample of `samples = 1`.
pub const CENTER: [f32; 2] = [0.5, 0.5];

/// `look_at − position` as a unit vector, normalized in `R` as the rays are; where its squared
/// length underflows in f32 (a look-at point within ~1e-19 of the camera, which the scene may
/// place anywhere ahead) normalized in f64 and rounded to `R` instead: normalized in f32 it was
/// NaN, and the frame blank. (Coordinates are within `check::MAX_COORDINATE`, so the square
/// cannot overflow.) Every other camera keeps the bits it had.
fn view_direction<R: Real>(cam: &Camera) -> R::V {
    let d = R::v_f32(cam.look_at) - R::v_f32(cam.position);
    if R::dot(d, d).to_f64() >= f32::MIN_POSITIVE as f64 {
        return R::normalize(d);
    }
    let d64 = glam::DVec3::from_array(cam.look_at.map(f64::from))
        - glam::DVec3::from_array(cam.position.map(f64::from));
    // Scaled first, so that the f64 square cannot underflow either (f32 differences are at
    // least 1e-45, whose square is 1e-90).
    let u = (d64 / d64.abs().max_element()).normalize();
    R::v(R::from_f64(u.x), R::from_f64(u.y), R::from_f64(u.z))
}

impl<R: Real> CameraBasis<R> {
    pub fn new(cam: &Camera) -> Self {
        let v = |a: [f32; 3]| R::v_f32(a);
        let origin = v(cam.position);
        let forward = view_direction::<R>(cam);
        let right = R::normalize(R::cross(forward, v(cam.up)));
        let up = R::cross(right, forward);
        let aspect = cam.width as f64 / cam.height as f64;
        let (half_h, orthographic) = match cam.projection {
            Projection::Perspective => (((cam.vfov_deg as f64).to_radians() * 0.5).tan(), false),
            Projection::Orthographic { view_height } => (view_height as f64 * 0.5, true),
        };
        CameraBasis {
            origin,
            forward,
            right,
            up,
            inv_w2: R::from_f64(2.0 / cam.width as f64),
            inv_h2: R::from_f64(2.0 / cam.height as f64),
            scale_x: R::from_f64(half_h * aspect),
            scale_y: R::from_f64(half_h),
            orthographic,
        }
    }

    /// Image-plane coordinates in [-1, 1]·scale of the point `off` inside pixel `(x, y)`.
    #[inline]
    fn screen1(&self, x: u32, y: u32, off: [f32; 2]) -> (R, R) {
        let px = R::from_f64(x as f64) + R::from_f32(off[0]);
        let py = R::from_f64(y as f64) + R::from_f32(off[1]);
        let sx = (px * self.inv_w2 - R::ONE) * self.scale_x;
        let sy = (R::ONE - py * self.inv_h2) * self.scale_y;
        (sx, sy)
    }

    /// The unit direction through the centre of pixel `(x, y)`; y grows downwards. Perspective
    /// only (an orthographic ray's direction is `forward`): see `primary1`.
    #[inline]
    pub fn dir1(&self, x: u32, y: u32) -> R::V {
        self.primary1(x, y, CENTER).1
    }

    /// The primary ray (origin, unit direction) through the point `off` of pixel `(x, y)`.
    #[inline]
    pub fn primary1(&self, x: u32, y: u32, off: [f32; 2]) -> (R::V, R::V) {
        let (sx, sy) = self.screen1(x, y, off);
        if self.orthographic {
            (self.origin + self.right * sx + self.up * sy, self.forward)
        } else {
            (
                self.origin,
                R::normalize(self.forward + self.right * sx + self.up * sy),
            )
        }
    }
}

impl CameraBasis<f32> {
    /// `dir8`, normalized as `kernels` says (`KernelConfig::normalize8`: with approximate math,
    /// the speed-against-error knob); exact math gives `dir8`.
    #[inline]
    pub fn dir8_with(&self, x: F8, y: F8, kernels: &KernelConfig) -> Vec3x8 {
        self.primary8(x, y, CENTER, kernels).1
    }

    /// `dir1` for eight pixels at once; lane for lane bit-identical to it.
    #[inline]
    pub fn dir8(&self, x: F8, y: F8) -> Vec3x8 {
        self.primary8(x, y, CENTER, &KernelConfig::default()).1
    }

    /// `primary1` for eight pixels at once, lane for lane bit-identical to it with exact math.
    /// Pixel coordinates are whole numbers in f32.
    #[inline]
    pub fn primary8(
        &self,
        x: F8,
        y: F8,
        off: [f32; 2],
        kernels: &KernelConfig,
    ) -> (Vec3x8, Vec3x8) {
        let one = simd::splat(1.0);
        let px = x + simd::splat(off[0]);
        let py = y + simd::splat(off[1]);
        let sx = (px * simd::splat(self.inv_w2) - one) * simd::splat(self.scale_x);
        let sy = (one - py * simd::splat(self.inv_h2)) * simd::splat(self.scale_y);
        let splat3 = |v: <f32 as Real>::V| Vec3x8::splat([v.x(), v.y(), v.z()]);
        let (o, f, r, u) = (
            splat3(self.origin),
            splat3(self.forward),
            splat3(self.right),
            splat3(self.up),
        );
        if self.orthographic {
            return (o + r * sx + u * sy, f);
        }
        let d = f + r * sx + u * sy;
        (o, kernels.normalize8(d))
    }
}

/// The least clearance, in units of f32's rounding at the coordinates' magnitude, that [`fit`]
/// leaves between the eye and a sphere's surface or a triangle's vertex. Hard case: as vfov
/// nears 180°, the fitted eye closes on the primitive that bounds the frame (for one unit
/// sphere the gap is 1/(2·t²), t = FIT_FILL·tan(vfov/2): 4.7e-7 at 179.9°, about 4 units of
/// f32 rounding), and the f32 image then depends on how the eye's position rounds. Measured on
/// a unit sphere at 64×36 (`compare --against reference64`): at 179.9° 60 of 2,304 primary
/// rays hit another primitive than the f64 reference's, and at 179.99° 1,722; at 179.5° (gap
/// 1.2e-5, about 100 units) none, max error 1.7e-5. 32 units refuses the first two and keeps
/// the third.
const FIT_MIN_CLEARANCE_ULPS: f64 = 32.0;

/// Refuses a fitted perspective eye (`position`, as the camera will hold it in f32) that lies within
/// [`FIT_MIN_CLEARANCE_ULPS`] of f32's rounding of a sphere's surface or a triangle, or inside a
/// sphere.
fn refuse_eye_on_a_surface(scene: &Scene, position: [f32; 3]) -> Result<(), String> {
    use glam::DVec3;
    let eye = DVec3::from(position.map(f64::from));
    let (s, t) = (&scene.spheres, &scene.triangles);
    let v64 = |v: u32| DVec3::from(t.position(v).map(f64::from));
    let unit = FIT_MIN_CLEARANCE_ULPS * f32::EPSILON as f64;
    let too_near = |gap: f64, extent: f64| !(gap >= unit * eye.abs().max_element().max(extent));
    let refuse = |gap: f64, what: String| {
        Err(format!(
            "the fitted camera would be {} from {what}, within f32 rounding of it, so that the \
             image would depend on that rounding: vfov {}° is too wide to fit this scene; a \
             narrower one moves the camera back",
            shown(gap),
            scene.camera.vfov_deg
        ))
    };
    let at = |c: DVec3| format!("[{}, {}, {}]", shown(c.x), shown(c.y), shown(c.z));
    for i in 0..s.len() {
        let (c, r) = (DVec3::from(s.center(i).map(f64::from)), s.r[i] as f64);
        let gap = (eye - c).length() - r;
        if too_near(gap, c.abs().max_element() + r) {
            let what = format!("the surface of a sphere at {} (radius {})", at(c), shown(r));
            return refuse(gap, what);
        }
    }
    for f in 0..t.len() {
        let [a, b, c] = [t.v0[f], t.v1[f], t.v2[f]].map(v64);
        let gap = triangle_distance(eye, a, b, c);
        let extent = a.abs().max(b.abs()).max(c.abs()).max_element();
        if too_near(gap, extent) {
            return refuse(gap, format!("a triangle with a vertex at {}", at(a)));
        }
    }
    Ok(())
}

/// The distance from `p` to the triangle `abc`, in f64: to its closest point, found by which of
/// the Voronoi regions of the vertices, edges and face `p` lies in (Ericson, Real-Time Collision
/// Detection, 5.1.5). A degenerate triangle (no area) gives the nearest vertex's distance.
fn triangle_distance(p: glam::DVec3, a: glam::DVec3, b: glam::DVec3, c: glam::DVec3) -> f64 {
    let (ab, ac, ap, bp, cp) = (b - a, c - a, p - a, p - b, p - c);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return ap.length();
    }
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return bp.length();
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return (ap - ab * (d1 / (d1 - d3))).length();
    }
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return cp.length();
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return (ap - ac * (d2 / (d2 - d6))).length();
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && d4 - d3 >= 0.0 && d5 - d6 >= 0.0 {
        return (bp - (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)))).length();
    }
    let (v, w) = (vb / (va + vb + vc), vc / (va + vb + vc));
    let face = (ap - ab * v - ac * w).length();
    if face.is_finite() {
        face
    } else {
        ap.length().min(bp.length()).min(cp.length())
    }
}

/// Moves `scene`'s camera so that every sphere and triangle fits in the frame with the
/// [`FIT_FILL`] margin, keeping its view direction, `up`, field of view and resolution. Planes
/// are infinite and do not count. Orthographic cameras get a new `view_height` as well.
///
/// Perspective: each side plane of the view frustum must have every sphere (centre c, radius ρ;
/// a triangle vertex is ρ = 0) on its inner side by ρ. In camera coordinates (a, b, z) along
/// right, up, forward, with t = tan(half angle)·FIT_FILL and s = √(1 + t²), the right and left
/// planes through the eye E require E_a − t·E_z ≥ max(a − t·z + ρ·s) =: A and
/// E_a + t·E_z ≤ min(a + t·z − ρ·s) =: B, tight at E_a = (A + B)/2, E_z = (B − A)/(2t); the same
/// for up/down. The eye takes the smaller E_z (further back) of the two pairs, centred on both.
pub fn fit(scene: &mut Scene) -> Result<(), String> {
    let cam = &scene.camera;
    let v64 = |a: [f32; 3]| glam::DVec3::new(a[0] as f64, a[1] as f64, a[2] as f64);
    let forward = (v64(cam.look_at) - v64(cam.position)).normalize();
    let right = forward.cross(v64(cam.up)).normalize();
    let up = right.cross(forward);
    let aspect = cam.width as f64 / cam.height as f64;

    // Every finite primitive as (centre, radius) in camera coordinates.
    let s = &scene.spheres;
    let t = &scene.triangles;
    let to_cam = |p: glam::DVec3| glam::DVec3::new(p.dot(right), p.dot(up), p.dot(forward));
    let items = (0..s.len())
        .map(|i| (to_cam(v64(s.center(i))), s.r[i] as f64))
        .chain((0..t.vertex_count()).map(|v| (to_cam(v64(t.position(v as u32))), 0.0)));
    if s.is_empty() && t.vertex_count() == 0 {
        return Err(
            "fit: the scene has no spheres or triangles to frame (planes are infinite)".into(),
        );
    }
    let (eye, view_height) = match cam.projection {
        Projection::Perspective => {
            let ty = ((cam.vfov_deg as f64).to_radians() * 0.5).tan() * FIT_FILL;
            let tx = ty * aspect;
            let (sx, sy) = ((1.0 + tx * tx).sqrt(), (1.0 + ty * ty).sqrt());
            let inf = f64::INFINITY;
            let (mut a_lo, mut a_hi, mut b_lo, mut b_hi) = (-inf, inf, -inf, inf);
            for (c, r) in items {
                a_lo = a_lo.max(c.x - tx * c.z + r * sx);
                a_hi = a_hi.min(c.x + tx * c.z - r * sx);
                b_lo = b_lo.max(c.y - ty * c.z + r * sy);
                b_hi = b_hi.min(c.y + ty * c.z - r * sy);
            }
            let ez = ((a_hi - a_lo) / (2.0 * tx)).min((b_hi - b_lo) / (2.0 * ty));
            let eye = glam::DVec3::new(0.5 * (a_lo + a_hi), 0.5 * (b_lo + b_hi), ez);
            (eye, None)
        }
        Projection::Orthographic { .. } => {
            let mut lo = glam::DVec3::splat(f64::INFINITY);
            let mut hi = glam::DVec3::splat(f64::NEG_INFINITY);
            for (c, r) in items {
                lo = lo.min(c - glam::DVec3::splat(r));
                hi = hi.max(c + glam::DVec3::splat(r));
            }
            let size = hi - lo;
            let height = (size.y.max(size.x / aspect) / FIT_FILL).max(f64::MIN_POSITIVE);
            // The image plane in front of everything, by a margin that does not matter (rays
            // are parallel), so one view height.
            let eye = glam::DVec3::new(0.5 * (lo.x + hi.x), 0.5 * (lo.y + hi.y), lo.z - height);
            (eye, Some(height))
        }
    };
    if !(eye.is_finite()) {
        return Err("fit: the geometry's extent is not finite".into());
    }
    let world = right * eye.x + up * eye.y + forward * eye.z;
    // look_at only gives the direction: one unit ahead, or more so that f32 keeps the direction
    // where the coordinates are large.
    let ahead = world.abs().max_element().max(1.0);
    let look_at = world + forward * ahead;
    // Within the scene's coordinate limit (`check::MAX_COORDINATE`), as a camera in the file is.
    let to_f32 = |v: glam::DVec3, what: &str| -> Result<[f32; 3], String> {
        crate::scene::check::point3(what, v.to_array())
            .map_err(|e| format!("fit: the {e} (is the field of view too narrow?)"))
    };
    let position = to_f32(world, "camera position")?;
    // (An orthographic eye stands a whole view height in front of everything.)
    if view_height.is_none() {
        refuse_eye_on_a_surface(scene, position)?;
    }
    let cam = &mut scene.camera;
    cam.position = position;
    cam.look_at = to_f32(look_at, "look-at point")?;
    if let Some(h) = view_height {
        let h = h as f32;
        if !(h.is_finite() && h > 0.0) {
            return Err("fit: the view height is not representable".into());
        }
        cam.projection = Projection::Orthographic { view_height: h };
    }
    cam.fit = false;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::triangle_distance;
    use glam::DVec3;

    /// Each Voronoi region of the triangle (0,0,0), (2,0,0), (0,2,0): the face, the three
    /// edges, the three vertices; and a degenerate triangle, whose face division is 0/0.
    #[test]
    fn triangle_distance_takes_the_closest_point_of_each_region() {
        let (a, b, c) = (
            DVec3::ZERO,
            DVec3::new(2.0, 0.0, 0.0),
            DVec3::new(0.0, 2.0, 0.0),
        );
        let d = |x: f64, y: f64, z: f64| triangle_distance(DVec3::new(x, y, z), a, b, c);
        let near = |got: f64, want: f64| assert!((got - want).abs() < 1e-12, "{got} != {want}");
        near(d(0.5, 0.5, 3.0), 3.0); // above the face
        near(d(1.0, -1.0, 0.0), 1.0); // beside edge ab
        near(d(-1.0, 1.0, 0.0), 1.0); // beside edge ac
        near(d(2.0, 2.0, 0.0), 2f64.sqrt()); // beside edge bc, closest point (1, 1, 0)
        near(d(-1.0, -1.0, 0.0), 2f64.sqrt()); // beyond a
        near(d(3.0, -1.0, 0.0), 2f64.sqrt()); // beyond b
        near(d(0.0, 3.0, 1.0), 2f64.sqrt()); // beyond c
        let line = triangle_distance(DVec3::new(1.0, 1.0, 0.0), a, b, DVec3::new(4.0, 0.0, 0.0));
        near(line, 1.0);
        let point = triangle_distance(DVec3::new(0.0, 0.0, 5.0), a, a, a);
        near(point, 5.0);
    }
}
