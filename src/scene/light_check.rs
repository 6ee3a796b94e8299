//! The light-level check of `info` and `render`: a point light whose irradiance at the centre of
//! the scene's bounds would make the image almost black or almost white is named, with the
//! intensity that would bring that irradiance to 1. The camera's look-at point is checked too and
//! a light that is well placed there is not named: a field that runs to the horizon or stands on
//! a ground sphere of radius 1e4 has its bounds' centre far from anything the camera frames.

use super::Scene;

/// Irradiance (colour's largest channel × intensity / d²) below which a light leaves the image
/// almost black. A typical diffuse pixel is albedo (about 0.5) × N·L (about 0.5) × E = E/4: at
/// E = 0.1 that is linear 0.025, sRGB 44/255, and the CPK carbon grey (albedo 0.28) is darker.
pub const DARK_IRRADIANCE: f64 = 0.1;

/// Irradiance above which a light leaves the image almost white: the typical pixel E/4 is 2,
/// and even an albedo of 0.25 lit at 60° (N·L = 0.5) reaches 1 and clamps.
pub const BRIGHT_IRRADIANCE: f64 = 8.0;

/// The axis-aligned bounds of the finite geometry (spheres with their radii, triangle vertices),
/// or `None` when there is none (planes alone are infinite).
pub fn finite_bounds(scene: &Scene) -> Option<([f64; 3], [f64; 3])> {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    let s = &scene.spheres;
    for i in 0..s.len() {
        let c = s.center(i);
        for k in 0..3 {
            lo[k] = lo[k].min(c[k] as f64 - s.r[i] as f64);
            hi[k] = hi[k].max(c[k] as f64 + s.r[i] as f64);
        }
    }
    let t = &scene.triangles;
    for v in 0..t.vertex_count() {
        let p = t.position(v as u32);
        for k in 0..3 {
            lo[k] = lo[k].min(p[k] as f64);
            hi[k] = hi[k].max(p[k] as f64);
        }
    }
    (lo[0] <= hi[0]).then_some((lo, hi))
}

/// One message per light whose irradiance at the centre of the bounds is outside
/// [`DARK_IRRADIANCE`, `BRIGHT_IRRADIANCE`].
pub fn light_warnings(scene: &Scene) -> Vec<String> {
    let Some((lo, hi)) = finite_bounds(scene) else {
        return Vec::new();
    };
    let centre = [0, 1, 2].map(|k| 0.5 * (lo[k] + hi[k]));
    let mut out = Vec::new();
    for (i, l) in scene.lights.iter().enumerate() {
        let dist2 =
            |p: [f64; 3]| -> f64 { (0..3).map(|k| (l.position[k] as f64 - p[k]).powi(2)).sum() };
        let d2 = dist2(centre);
        let colour = l.color.iter().fold(0f32, |a, &c| a.max(c)) as f64;
        if d2 == 0.0 || colour == 0.0 {
            continue;
        }
        let e = colour * l.intensity as f64 / d2;
        let look_at = scene.camera.look_at.map(|c| c as f64);
        let e_look = colour * l.intensity as f64 / dist2(look_at);
        let verdict = if e < DARK_IRRADIANCE && e_look < DARK_IRRADIANCE {
            "almost black"
        } else if e > BRIGHT_IRRADIANCE && e_look > BRIGHT_IRRADIANCE {
            "almost white"
        } else {
            continue;
        };
        out.push(format!(
            "lights[{i}]: irradiance {e:.3e} at the centre of the scene's bounds \
             ({}, {}, {}), {} units away (intensity {} / d²): the image will be \
             {verdict}; intensity = {} would make it about 1",
            four_decimals(centre[0]),
            four_decimals(centre[1]),
            four_decimals(centre[2]),
            four_decimals(d2.sqrt()),
            crate::scene::check::shown(l.intensity as f64),
            three_digits(d2 / colour)
        ));
    }
    out
}

/// Prints the warnings to stderr (`info` and `render`).
pub fn print_warnings(scene: &Scene) {
    for w in light_warnings(scene) {
        errln!("warning: {w}");
    }
}

/// `x` with three significant digits and no exponent (10000, 2.74, 0.0123), or with one from
/// 1e7 up (2.74e9: a warning's intensity is not read digit by digit).
fn three_digits(x: f64) -> String {
    if x.abs() >= 1e7 {
        return format!("{x:.2e}");
    }
    let decimals = (2 - x.log10().floor() as i64).clamp(0, 12) as usize;
    format!("{x:.decimals$}")
}

/// A coordinate or distance with four decimals, or in exponent form from 1e7 up.
fn four_decimals(x: f64) -> String {
    if x.abs() >= 1e7 {
        format!("{x:.4e}")
    } else {
        format!("{x:.4}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{Light, Spheres};

    fn scene_with(light_at: f32, intensity: f32) -> Scene {
        let mut spheres = Spheres::default();
        // Bounds [-1, 3] in x around centre x = 1.
        spheres.push([0.0, 0.0, 0.0], 1.0, 0);
        spheres.push([2.0, 0.0, 0.0], 1.0, 0);
        Scene {
            spheres,
            planes: Default::default(),
            triangles: Default::default(),
            materials: vec![],
            lights: vec![Light {
                position: [1.0, light_at, 0.0],
                color: [1.0, 0.5, 0.5],
                intensity,
            }],
            camera: crate::scene::Camera {
                position: [1.0, 0.0, -10.0],
                // The bounds' centre, so that both checked points agree.
                look_at: [1.0, 0.0, 0.0],
                up: [0.0, 1.0, 0.0],
                vfov_deg: 40.0,
                width: 8,
                height: 8,
                projection: Default::default(),
                fit: false,
            },
            settings: Default::default(),
        }
    }

    #[test]
    fn angstrom_scene_with_intensity_100_is_dark_and_gets_a_fix() {
        // 100 Å away, intensity 100: E = 0.01, the near-black molecule.
        let w = light_warnings(&scene_with(100.0, 100.0));
        assert_eq!(w.len(), 1, "{w:?}");
        assert!(
            w[0].contains("almost black") && w[0].contains("intensity = 10000"),
            "{}",
            w[0]
        );
    }

    #[test]
    fn bright_light_warns_and_a_sensible_one_does_not() {
        let w = light_warnings(&scene_with(1.0, 100.0));
        assert!(
            w[0].contains("almost white") && w[0].contains("intensity = 1.00 "),
            "{w:?}"
        );
        assert!(light_warnings(&scene_with(10.0, 100.0)).is_empty());
        // Just inside the thresholds at d = 10: E = intensity / 100.
        assert!(light_warnings(&scene_with(10.0, 100.0 * 8.0 * 0.99)).is_empty());
        assert_eq!(
            light_warnings(&scene_with(10.0, 100.0 * 8.0 * 1.01)).len(),
            1
        );
        assert_eq!(
            light_warnings(&scene_with(10.0, 100.0 / 32.0 * 0.99)).len(),
            1
        );
    }

    #[test]
    fn dark_bounds_centre_is_not_named_when_the_look_at_point_is_lit() {
        // The dense field's case: a ground sphere of radius 1e4 puts the bounds' centre 1e4 below
        // a light that lights what the camera looks at.
        let mut s = scene_with(10.0, 100.0);
        s.spheres.push([1.0, -10_000.0, 0.0], 10_000.0, 0);
        s.camera.look_at = [1.0, 9.0, 0.0];
        assert!(light_warnings(&s).is_empty(), "{:?}", light_warnings(&s));
        s.camera.look_at = [1.0, -9_000.0, 0.0];
        assert_eq!(light_warnings(&s).len(), 1);
    }
}
