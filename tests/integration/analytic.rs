//! Every pixel against a closed-form f64 model: a Whitted tracer written here from DESIGN.md's
//! light-transport rules alone (its own camera, ray/sphere and ray/plane solutions, shadows,
//! mirror recursion), sharing no code with the renderer, checked on small scenes in the packet
//! path and the f32 and f64 references, with shadow-ray counts.

use wavetrace::render::{self, Framebuffer, Mode};

use crate::common::{accel, scene_from};

const EPS32: f64 = f32::EPSILON as f64;

/// Allowed error of an f32 path, in units of `ε32 · scale`, where `scale` is what the pixel
/// would be with every `N·L` equal to 1 and no shadow (the model's `Pixel::scale`). The f32 path
/// rounds the camera ray (normalize: ~3 ε), `t` (a few ε), the hit offset and normal (a few ε),
/// `L`, `d²` and `N·L` (~6 ε), the colour products (~3 ε): about 20 ε of independent roundings,
/// plus, through a mirror, the offset origin (4 ε·scale off the surface) moving the reflected
/// hit. Measured worst over every case below (the test output prints each): 19.6 ε, on the
/// sphere lit from below the floor; 64 ε (7.6e-6 of the scale) keeps a margin of ~3× over it.
const F32_PIXEL_ULPS: f64 = 64.0;

/// The same for the f64 reference, whose framebuffer is the f64 value rounded once to f32
/// (half an f32 ulp) plus f64 rounding far below that: 2 ε32 is four times the rounding
/// (measured worst: 0.5 ε32).
const F64_PIXEL_ULPS: f64 = 2.0;

/// Pixels whose path passes within this relative distance of a discontinuity are excluded, the
/// only exclusion allowed: a ray within `MARGIN · r` of a sphere's rim (silhouette, and a shadow
/// ray at a shadow edge), two surfaces whose distances along a ray are within `MARGIN`
/// (relative; the corner of two planes), a ray within `MARGIN` of parallel to a plane. f32 puts
/// hit or miss there within a few ε of the geometry (~1e-6 relative at these scales), so
/// `1e-4` is ~100× that, and excludes few pixels (counted and bounded by `MAX_EXCLUDED`).
const MARGIN: f64 = 1e-4;

/// `|N·L|` below which a pixel's shadow ray may or may not be cast in f32 (the terminator):
/// `N·L` is a dot product of two unit vectors each a few ε off, so 1e-4 is again ~100× that.
const TERMINATOR_MARGIN: f64 = 1e-4;

/// At most this share of a scene's pixels may be excluded, so that a test cannot pass by
/// excluding everything.
const MAX_EXCLUDED: f64 = 0.02;

// ---------------------------------------------------------------------------------------------
// The model: f64 throughout, from the f32 values the scene file holds.

#[derive(Clone, Copy, Debug, PartialEq)]
enum Kind {
    Diffuse,
    Mirror,
}

#[derive(Clone, Debug)]
struct Model {
    eye: [f64; 3],
    look_at: [f64; 3],
    up: [f64; 3],
    vfov: f64,
    width: u32,
    height: u32,
    max_depth: u32,
    background: [f64; 3],
    materials: Vec<(Kind, [f64; 3])>,
    /// `(centre, radius, material)`.
    spheres: Vec<([f64; 3], f64, usize)>,
    /// `(unit normal, offset, material)`: the plane `P·N + D = 0`.
    planes: Vec<([f64; 3], f64, usize)>,
    /// `(position, colour, intensity)`.
    lights: Vec<([f64; 3], [f64; 3], f64)>,
}

type V = [f64; 3];

fn add(a: V, b: V) -> V {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
fn sub(a: V, b: V) -> V {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn mul(a: V, s: f64) -> V {
    [a[0] * s, a[1] * s, a[2] * s]
}
fn hadamard(a: V, b: V) -> V {
    [a[0] * b[0], a[1] * b[1], a[2] * b[2]]
}
fn dot(a: V, b: V) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: V, b: V) -> V {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn unit(a: V) -> V {
    mul(a, 1.0 / dot(a, a).sqrt())
}
/// A scene value as the file stores it: rounded to f32.
fn f32r(x: f64) -> f64 {
    x as f32 as f64
}
fn f32v(a: V) -> V {
    a.map(f32r)
}

/// What the model knows about one pixel.
#[derive(Clone, Copy, Debug, Default)]
struct Pixel {
    value: V,
    /// The value with every `N·L` = 1 and nothing in shadow (the error scale of the pixel).
    scale: V,
    /// The nearest the pixel's path came to a discontinuity (see `MARGIN`).
    margin: f64,
    /// The smallest `|N·L|` of any light at any diffuse hit of the path.
    min_ndl: f64,
    shadow_rays: u64,
}

/// What a ray hit first.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Surface {
    Sphere(usize),
    Plane(usize),
}

impl Model {
    /// The scene as the renderer reads it, and the model's inputs rounded to the same f32 values.
    fn scene_text(&self) -> String {
        let v = |a: V| format!("[{:e}, {:e}, {:e}]", a[0], a[1], a[2]);
        let mut t = format!(
            "[camera]\nposition = {}\nlook_at = {}\nup = {}\nvfov = {:e}\nwidth = {}\nheight = {}\n\
             [render]\nmax_depth = {}\nbackground = {}\n",
            v(self.eye),
            v(self.look_at),
            v(self.up),
            self.vfov,
            self.width,
            self.height,
            self.max_depth,
            v(self.background)
        );
        for (k, c) in &self.materials {
            let kind = if *k == Kind::Mirror {
                "mirror"
            } else {
                "diffuse"
            };
            t += &format!("[[materials]]\nkind = \"{kind}\"\ncolor = {}\n", v(*c));
        }
        for (p, c, i) in &self.lights {
            t += &format!(
                "[[lights]]\nposition = {}\ncolor = {}\nintensity = {i:e}\n",
                v(*p),
                v(*c)
            );
        }
        for (c, r, m) in &self.spheres {
            t += &format!(
                "[[spheres]]\ncenter = {}\nradius = {r:e}\nmaterial = {m}\n",
                v(*c)
            );
        }
        for (n, d, m) in &self.planes {
            t += &format!(
                "[[planes]]\nnormal = {}\noffset = {d:e}\nmaterial = {m}\n",
                v(*n)
            );
        }
        t
    }

    /// The model's inputs: every number as the f32 scene holds it.
    fn rounded(&self) -> Model {
        let mut m = self.clone();
        m.eye = f32v(m.eye);
        m.look_at = f32v(m.look_at);
        m.up = f32v(m.up);
        m.vfov = f32r(m.vfov);
        m.background = f32v(m.background);
        m.materials.iter_mut().for_each(|(_, c)| *c = f32v(*c));
        m.spheres.iter_mut().for_each(|(c, r, _)| {
            *c = f32v(*c);
            *r = f32r(*r);
        });
        for (n, d, _) in &mut m.planes {
            assert_eq!(
                dot(*n, *n),
                1.0,
                "use unit axis normals: the loader normalizes in f32"
            );
            *d = f32r(*d);
        }
        m.lights.iter_mut().for_each(|(p, c, i)| {
            *p = f32v(*p);
            // The renderer's emission is `colour · intensity` in f32.
            *c = c.map(|c| (c as f32 * *i as f32) as f64);
            *i = 1.0;
        });
        m
    }

    /// The pinhole ray through the centre of pixel `(x, y)`, y down.
    fn primary(&self, x: u32, y: u32) -> V {
        let forward = unit(sub(self.look_at, self.eye));
        let right = unit(cross(forward, self.up));
        let up = cross(right, forward);
        let tan_half = (self.vfov.to_radians() / 2.0).tan();
        let aspect = self.width as f64 / self.height as f64;
        let sx = ((x as f64 + 0.5) / self.width as f64 * 2.0 - 1.0) * tan_half * aspect;
        let sy = (1.0 - (y as f64 + 0.5) / self.height as f64 * 2.0) * tan_half;
        unit(add(add(forward, mul(right, sx)), mul(up, sy)))
    }

    /// Both roots of the ray `o + t·d` (d unit) against sphere `i`, with the line's distance
    /// from the centre from a cross product (no cancellation), or `None` if the line misses.
    fn sphere_roots(&self, i: usize, o: V, d: V) -> (f64, Option<(f64, f64)>) {
        let (c, r, _) = self.spheres[i];
        let oc = sub(c, o);
        let tc = dot(oc, d);
        let rho = dot(cross(oc, d), cross(oc, d)).sqrt();
        if rho > r {
            return (rho, None);
        }
        let h = ((r - rho) * (r + rho)).sqrt();
        (rho, Some((tc - h, tc + h)))
    }

    /// The closest surface along `o + t·d` beyond `from` (the surface `o` lies on, not hit
    /// again at t ≈ 0), updating the discontinuity margin.
    fn closest(&self, o: V, d: V, from: Option<Surface>, px: &mut Pixel) -> Option<(f64, Surface)> {
        let scale = 1.0 + o.iter().fold(0f64, |m, x| m.max(x.abs()));
        let t_min = 1e-9 * scale;
        let mut hits: Vec<(f64, Surface)> = vec![];
        for i in 0..self.spheres.len() {
            let (_, r, _) = self.spheres[i];
            let (rho, roots) = self.sphere_roots(i, o, d);
            let me = from == Some(Surface::Sphere(i));
            if !me && dot(sub(self.spheres[i].0, o), d) + r > 0.0 {
                px.margin = px.margin.min((rho - r).abs() / r);
            }
            if let Some((t0, t1)) = roots {
                for t in [t0, t1] {
                    // From its own surface a ray meets a sphere again only at the far root.
                    if t > t_min && !(me && t < 1e-6 * r) {
                        hits.push((t, Surface::Sphere(i)));
                        break;
                    }
                }
            }
        }
        for (i, &(n, dd, _)) in self.planes.iter().enumerate() {
            if from == Some(Surface::Plane(i)) {
                continue;
            }
            let dn = dot(d, n);
            px.margin = px.margin.min(dn.abs());
            let t = -(dot(o, n) + dd) / dn;
            if t > t_min && t.is_finite() {
                hits.push((t, Surface::Plane(i)));
            }
        }
        hits.sort_by(|a, b| a.0.total_cmp(&b.0));
        if hits.len() >= 2 {
            px.margin = px.margin.min((hits[1].0 - hits[0].0) / hits[1].0);
        }
        hits.first().copied()
    }

    /// Whether anything blocks the segment from `p` (on `from`) to the light at distance `dist`.
    fn occluded(&self, p: V, l: V, dist: f64, from: Surface, px: &mut Pixel) -> bool {
        let mut blocked = false;
        for i in 0..self.spheres.len() {
            let (c, r, _) = self.spheres[i];
            let (rho, roots) = self.sphere_roots(i, p, l);
            let tc = dot(sub(c, p), l);
            if from != Surface::Sphere(i) && tc > 0.0 && tc < dist {
                px.margin = px.margin.min((rho - r).abs() / r);
            }
            if let Some((t0, t1)) = roots {
                let own = from == Surface::Sphere(i);
                blocked |= [t0, t1]
                    .iter()
                    .any(|&t| t < dist && t > if own { 1e-6 * r } else { 0.0 });
            }
        }
        for (i, &(n, dd, _)) in self.planes.iter().enumerate() {
            if from == Surface::Plane(i) {
                continue;
            }
            let t = -(dot(p, n) + dd) / dot(l, n);
            blocked |= t > 0.0 && t < dist;
        }
        blocked
    }

    /// The Whitted radiance along `o + t·d` at recursion `depth` (primary rays are depth 0).
    fn trace(&self, o: V, d: V, depth: u32, weight: V, from: Option<Surface>, px: &mut Pixel) -> V {
        let Some((t, surf)) = self.closest(o, d, from, px) else {
            px.scale = add(px.scale, hadamard(weight, self.background));
            return hadamard(weight, self.background);
        };
        let p = add(o, mul(d, t));
        let (n, m) = match surf {
            Surface::Sphere(i) => {
                let (c, r, m) = self.spheres[i];
                // The hit's offset from the centre, in the sphere's frame.
                (mul(add(sub(o, c), mul(d, t)), 1.0 / r), m)
            }
            Surface::Plane(i) => (self.planes[i].0, self.planes[i].2),
        };
        // Every normal faces the incoming ray.
        let n = if dot(n, d) > 0.0 { mul(n, -1.0) } else { n };
        let (kind, color) = self.materials[m];
        match kind {
            Kind::Diffuse => {
                let mut sum = [0.0; 3];
                for &(lp, e, _) in &self.lights {
                    let to = sub(lp, p);
                    let d2 = dot(to, to);
                    let dist = d2.sqrt();
                    let l = mul(to, 1.0 / dist);
                    let ndl = dot(n, l);
                    px.min_ndl = px.min_ndl.min(ndl.abs());
                    px.scale = add(
                        px.scale,
                        hadamard(weight, hadamard(color, mul(e, 1.0 / d2))),
                    );
                    if ndl <= 0.0 {
                        continue;
                    }
                    px.shadow_rays += 1;
                    if !self.occluded(p, l, dist, surf, px) {
                        sum = add(sum, mul(e, ndl / d2));
                    }
                }
                hadamard(weight, hadamard(color, sum))
            }
            Kind::Mirror => {
                if depth == self.max_depth {
                    return [0.0; 3];
                }
                let r = sub(d, mul(n, 2.0 * dot(d, n)));
                self.trace(p, r, depth + 1, hadamard(weight, color), Some(surf), px)
            }
        }
    }

    fn pixel(&self, x: u32, y: u32) -> Pixel {
        let mut px = Pixel {
            margin: f64::INFINITY,
            min_ndl: f64::INFINITY,
            ..Pixel::default()
        };
        px.value = self.trace(self.eye, self.primary(x, y), 0, [1.0; 3], None, &mut px);
        px
    }
}

// ---------------------------------------------------------------------------------------------
// The comparison.

/// What one mode did against the model.
#[derive(Debug, Default)]
struct Outcome {
    compared: usize,
    excluded: usize,
    /// Pixels (of the compared ones) off by more than the tolerance, and the worst one's
    /// `(x, y, got, want)`.
    wrong: usize,
    worst: Option<(u32, u32, [f32; 3], V)>,
    /// The largest error over the compared pixels, in units of `ε32 · scale`.
    worst_ulps: f64,
    shadow_rays: u64,
}

/// The model's image and shadow-ray count, and the count's uncertainty (lit pixels within
/// `TERMINATOR_MARGIN` of the terminator).
struct Expected {
    pixels: Vec<Pixel>,
    shadow_rays: u64,
    ambiguous_shadow_rays: u64,
}

fn expected(model: &Model) -> Expected {
    let m = model.rounded();
    let pixels: Vec<Pixel> = (0..m.height)
        .flat_map(|y| (0..m.width).map(move |x| (x, y)))
        .map(|(x, y)| m.pixel(x, y))
        .collect();
    Expected {
        shadow_rays: pixels.iter().map(|p| p.shadow_rays).sum(),
        ambiguous_shadow_rays: pixels
            .iter()
            .filter(|p| p.min_ndl < TERMINATOR_MARGIN)
            .count() as u64,
        pixels,
    }
}

fn compare(
    model: &Model,
    want: &Expected,
    mode: Mode,
    fb: &Framebuffer,
    shadow_rays: u64,
) -> Outcome {
    let ulps = if mode == Mode::Reference64 {
        F64_PIXEL_ULPS
    } else {
        F32_PIXEL_ULPS
    };
    let mut o = Outcome {
        shadow_rays,
        ..Outcome::default()
    };
    for (k, (got, px)) in fb.pixels.iter().zip(&want.pixels).enumerate() {
        if px.margin < MARGIN {
            o.excluded += 1;
            continue;
        }
        o.compared += 1;
        let (x, y) = (k as u32 % model.width, k as u32 / model.width);
        let mut bad = false;
        for c in 0..3 {
            let err = (got[c] as f64 - px.value[c]).abs();
            let unit = EPS32 * px.scale[c].max(f64::MIN_POSITIVE);
            o.worst_ulps = o.worst_ulps.max(if err == 0.0 { 0.0 } else { err / unit });
            bad |= !(err <= ulps * unit);
        }
        if bad {
            o.wrong += 1;
            o.worst.get_or_insert((x, y, *got, px.value));
        }
    }
    o
}

/// Renders `model`'s scene in every mode and checks every pixel and the shadow-ray count.
/// Returns the outcomes, packet first, then f32 and f64 references.
fn check(name: &str, model: &Model) -> [Outcome; 3] {
    let want = expected(model);
    let a = accel(scene_from(&model.scene_text()));
    let n = want.pixels.len();
    [Mode::Packet, Mode::Reference, Mode::Reference64].map(|mode| {
        let (fb, stats) = render::render(&a, mode, &|| {});
        let o = compare(model, &want, mode, &fb, stats.total_shadow_rays());
        eprintln!(
            "{name} ({}): {} pixels compared, {} excluded, worst {:.1} ε·scale; shadow rays {} (model {} ± {})",
            mode.name(),
            o.compared,
            o.excluded,
            o.worst_ulps,
            o.shadow_rays,
            want.shadow_rays,
            want.ambiguous_shadow_rays
        );
        assert!(
            o.excluded as f64 <= MAX_EXCLUDED * n as f64,
            "{name} ({}): {} of {n} pixels excluded",
            mode.name(),
            o.excluded
        );
        assert_eq!(
            o.wrong,
            0,
            "{name} ({}): {} pixels differ from the model; first (x, y, got, model) = {:?}",
            mode.name(),
            o.wrong,
            o.worst
        );
        let lo = want.shadow_rays - want.ambiguous_shadow_rays.min(want.shadow_rays);
        let hi = want.shadow_rays + want.ambiguous_shadow_rays;
        assert!(
            (lo..=hi).contains(&o.shadow_rays),
            "{name} ({}): {} shadow rays, the model casts {} (± {})",
            mode.name(),
            o.shadow_rays,
            want.shadow_rays,
            want.ambiguous_shadow_rays
        );
        o
    })
}

/// `check`, and the shadow-ray count must be exact: no lit pixel lies near the terminator.
fn check_exact_count(name: &str, model: &Model) -> [Outcome; 3] {
    let want = expected(model);
    assert_eq!(
        want.ambiguous_shadow_rays, 0,
        "{name}: the scene must keep every pixel {TERMINATOR_MARGIN:e} off the terminator"
    );
    assert!(want.shadow_rays > 0, "{name}: no shadow rays to count");
    let out = check(name, model);
    for o in &out {
        assert_eq!(o.shadow_rays, want.shadow_rays, "{name}");
    }
    out
}

// ---------------------------------------------------------------------------------------------
// The scenes.

const ALBEDO: V = [0.75, 0.5, 0.25];
const WHITE: V = [1.0; 3];

fn base(eye: V, look_at: V, vfov: f64, width: u32, height: u32) -> Model {
    Model {
        eye,
        look_at,
        up: [0.0, 1.0, 0.0],
        vfov,
        width,
        height,
        max_depth: 5,
        background: [0.0; 3],
        materials: vec![(Kind::Diffuse, ALBEDO)],
        spheres: vec![],
        planes: vec![],
        lights: vec![],
    }
}

/// The floor `y = −1`, material `m`.
fn floor(m: usize) -> ([f64; 3], f64, usize) {
    ([0.0, 1.0, 0.0], 1.0, m)
}

#[test]
fn single_sphere_and_light_every_pixel() {
    let mut m = base([0.0; 3], [0.0, 0.0, 1.0], 30.0, 33, 25);
    m.background = [0.25, 0.5, 0.75];
    m.spheres.push(([0.5, -0.25, 10.0], 2.0, 0));
    m.lights.push(([3.0, 4.0, 2.0], [1.0, 0.5, 0.25], 80.0));
    let want = expected(&m);
    let on_sphere = want.pixels.iter().filter(|p| p.shadow_rays > 0).count();
    assert!(on_sphere > 100 && on_sphere < 33 * 25 - 100, "{on_sphere}");
    check("single sphere", &m);
}

#[test]
fn plane_row_falls_off_as_cos_over_d2() {
    // The whole image is floor; the model's value at each pixel is c·E·cosθ/d².
    let mut m = base([0.0, 1.0, 0.0], [0.0, -1.0, 4.0], 30.0, 31, 21);
    m.planes.push(floor(0));
    m.lights.push(([0.5, 2.0, 6.0], WHITE, 20.0));
    let want = expected(&m);
    // The middle row really varies: its ends differ from its centre by far more than rounding.
    let row = &want.pixels[10 * 31..11 * 31];
    assert!(row[0].value[0] < 0.9 * row[15].value[0], "{:?}", row[0]);
    check_exact_count("plane row", &m);
}

#[test]
fn terminator_pixels_and_exact_shadow_ray_count() {
    // A light level with the sphere's centre, to its right: the terminator crosses the disc.
    let mut m = base([0.0; 3], [0.0, 0.0, 1.0], 40.0, 32, 24);
    m.spheres.push(([0.0, 0.0, 10.0], 3.0, 0));
    m.lights.push(([20.0, 1.0, 10.0], WHITE, 400.0));
    let want = expected(&m);
    let hit = want.pixels.iter().filter(|p| p.min_ndl.is_finite()).count() as u64;
    assert!(
        want.shadow_rays > 50 && want.shadow_rays < hit - 50,
        "{} of {hit}",
        want.shadow_rays
    );
    check_exact_count("terminator", &m);
}

#[test]
fn umbra_is_exactly_zero() {
    // A sphere under a light casts a hard shadow on the floor.
    let mut m = base([0.0, 2.0, 0.0], [0.0, -1.0, 6.0], 35.0, 40, 30);
    m.planes.push(floor(0));
    m.spheres.push(([0.0, 0.5, 6.0], 0.6, 0));
    m.lights.push(([0.0, 3.0, 6.5], WHITE, 30.0));
    let want = expected(&m);
    let umbra: Vec<usize> = (0..want.pixels.len())
        .filter(|&k| {
            let p = &want.pixels[k];
            p.shadow_rays > 0 && p.value == [0.0; 3] && p.margin >= MARGIN
        })
        .collect();
    assert!(umbra.len() > 20, "{} umbra pixels", umbra.len());
    check_exact_count("umbra", &m);
    let a = accel(scene_from(&m.scene_text()));
    for mode in [Mode::Packet, Mode::Reference, Mode::Reference64] {
        let (fb, _) = render::render(&a, mode, &|| {});
        for &k in &umbra {
            assert_eq!(fb.pixels[k], [0.0; 3], "{}: umbra pixel {k}", mode.name());
        }
    }
}

/// A corridor between two mirror walls `x = ±1`, a diffuse wall at `z = 12` lit from inside:
/// a ray reaches the wall after as many mirror bounces as its slope takes (up to ~6).
fn corridor(max_depth: u32) -> Model {
    let mut m = base([0.0; 3], [0.0, 0.0, 1.0], 80.0, 36, 20);
    m.max_depth = max_depth;
    m.background = [0.25, 0.5, 0.75];
    m.materials.push((Kind::Mirror, [0.5, 0.75, 1.0]));
    m.planes.push(([1.0, 0.0, 0.0], 1.0, 1));
    m.planes.push(([1.0, 0.0, 0.0], -1.0, 1));
    m.planes.push(([0.0, 0.0, 1.0], -12.0, 0));
    m.lights.push(([0.3, 0.5, 6.0], WHITE, 60.0));
    m
}

#[test]
fn mirror_colour_multiplies_the_reflected_value_at_depth_caps_0_1_5() {
    let mut seen = vec![];
    for cap in [0, 1, 5] {
        let m = corridor(cap);
        let want = expected(&m);
        // Pixels reaching the wall: those the depth cap lets through, so each cap differs.
        let lit = want.pixels.iter().filter(|p| p.value != [0.0; 3]).count();
        seen.push(lit);
        check_exact_count(&format!("corridor, depth cap {cap}"), &m);
    }
    assert!(seen[0] < seen[1] && seen[1] < seen[2], "{seen:?}");
    // Past depth 5 some rays still need more bounces: the cap is what blacks them out.
    let deeper = expected(&corridor(12));
    let lit = deeper.pixels.iter().filter(|p| p.value != [0.0; 3]).count();
    assert!(lit > seen[2], "{lit} vs {seen:?}");
}

#[test]
fn light_below_the_floor_adds_nothing_and_casts_no_shadow_ray_from_it() {
    // The floor faces the camera, so a light under it has N·L < 0 there: no shadow ray. The
    // sphere's underside faces it: a shadow ray is cast, and the floor blocks it.
    let mut m = base([0.0, 1.5, 0.0], [0.0, -0.5, 6.0], 40.0, 40, 30);
    m.planes.push(floor(0));
    m.spheres.push(([0.0, 0.5, 6.0], 1.0, 0));
    m.lights.push(([1.0, 3.0, 4.0], WHITE, 20.0));
    m.lights.push(([0.0, -4.0, 6.0], WHITE, 20.0));
    let mut above = m.clone();
    above.lights.pop();
    let (both, one) = (expected(&m), expected(&above));
    // Only the sphere's underside adds shadow rays for the light below, all of them blocked.
    assert!(both.shadow_rays > one.shadow_rays);
    for (a, b) in both.pixels.iter().zip(&one.pixels) {
        assert_eq!(a.value, b.value);
    }
    check("light below the floor", &m);
}

#[test]
fn tiny_far_sphere_matches_the_model() {
    // scenes/stability/tiny_sphere.toml: r = 1e-3 at 1e4, where the f32 spacing of a world-space
    // hit point (9.8e-4) is the radius.
    let mut m = base([0.0; 3], [0.0, 0.0, 1e4], 3.4e-5, 80, 60);
    m.background = [0.08, 0.10, 0.16];
    m.materials = vec![(Kind::Diffuse, [0.85; 3])];
    m.spheres.push(([0.0, 0.0, 1e4], 1e-3, 0));
    m.lights.push(([0.0, 3000.0, -2000.0], WHITE, 1.5e8));
    check_exact_count("tiny far sphere", &m);
}

#[test]
fn camera_one_above_a_huge_sphere_matches_the_model() {
    // The ground is a sphere of radius 1e4 whose top is 1 below the camera; the view is 25° to
    // 65° below the horizontal, all ground.
    let mut m = base([0.0, 1.0, 0.0], [0.0, 0.0, 1.0], 40.0, 32, 32);
    m.spheres.push(([0.0, -1e4, 0.0], 1e4, 0));
    m.lights.push(([2.0, 6.0, 8.0], WHITE, 50.0));
    check_exact_count("huge sphere from 1 above", &m);
}

#[test]
fn camera_and_light_inside_a_diffuse_sphere_light_its_inside() {
    // Sphere normals face the ray: from inside, the inner surface faces the light.
    let mut m = base([0.0, 0.5, -4.0], [0.0; 3], 70.0, 32, 24);
    m.spheres.push(([0.0; 3], 10.0, 0));
    m.lights.push(([2.0, 3.0, -1.0], WHITE, 50.0));
    let want = expected(&m);
    assert_eq!(want.shadow_rays, 32 * 24);
    check_exact_count("inside a sphere", &m);
}

#[test]
fn light_inside_a_tiny_sphere_is_blocked() {
    // One light sealed in a sphere of radius 1e-3, 6 or more from every floor point (the old
    // `d·(1 − 1/4096)` segment end let it through wherever d > 4.096); one light in the open.
    let mut m = base([0.0, 1.0, 0.0], [0.0, -1.0, 5.0], 40.0, 32, 24);
    m.planes.push(floor(0));
    m.spheres.push(([0.0, 5.0, 6.0], 1e-3, 0));
    m.lights.push(([0.0, 5.0, 6.0], WHITE, 40.0));
    m.lights.push(([-3.0, 4.0, 2.0], WHITE, 20.0));
    let want = expected(&m);
    assert_eq!(want.shadow_rays, 2 * 32 * 24);
    check_exact_count("light inside a tiny sphere", &m);
}
