//! The value checks shared by the scene file and the command line: each returns the value as
//! f32, or a message naming the field and what was wrong with it.

/// A check's outcome: the value, or the message (without the file location, which the caller adds).
pub(crate) type Check<T> = std::result::Result<T, String>;

/// `v` as a message shows it: plainly where that is short (1e-6 to 1e15), else in exponent form
/// (`{}` alone writes 1e300 with all 301 digits, and 1e-300 as 0.000…); with the shortest
/// digits of the f32 it equals where it is one (a value read as f32, such as a sphere list's,
/// is 1e30 and not 1.0000000150474662e30).
pub(crate) fn shown(v: f64) -> String {
    let plain = v == 0.0 || !v.is_finite() || (1e-6..1e15).contains(&v.abs());
    match (v as f32 as f64 == v, plain) {
        (true, true) => format!("{}", v as f32),
        (true, false) => format!("{:e}", v as f32),
        (false, true) => format!("{v}"),
        // Seven significant digits, trailing zeros dropped: a derived value (a centre plus its
        // radius) carries the f64 sum's noise digits otherwise.
        (false, false) => {
            let e = format!("{v:.6e}");
            let (mantissa, exponent) = e.split_once('e').unwrap_or((&e, "0"));
            let mantissa = mantissa.trim_end_matches('0').trim_end_matches('.');
            format!("{mantissa}e{exponent}")
        }
    }
}

pub(crate) fn finite(field: &str, v: f64) -> Check<f32> {
    if !v.is_finite() {
        return Err(format!("{field} must be finite, got {v}"));
    }
    let f = v as f32;
    if !f.is_finite() {
        return Err(format!("{field} = {} is too large for f32", shown(v)));
    }
    Ok(f)
}

pub(crate) fn finite3(field: &str, v: [f64; 3]) -> Check<[f32; 3]> {
    let mut out = [0.0; 3];
    for i in 0..3 {
        out[i] = finite(&format!("{field}[{i}]"), v[i])?;
    }
    Ok(out)
}

pub(crate) fn non_negative(field: &str, v: f64) -> Check<f32> {
    let f = finite(field, v)?;
    if f < 0.0 {
        return Err(format!("{field} must be >= 0, got {}", shown(v)));
    }
    Ok(f)
}

pub(crate) fn color3(field: &str, v: [f64; 3]) -> Check<[f32; 3]> {
    let mut out = [0.0; 3];
    for i in 0..3 {
        out[i] = non_negative(&format!("{field}[{i}]"), v[i])?;
    }
    Ok(out)
}

pub(crate) fn positive(field: &str, v: f64) -> Check<f32> {
    let f = finite(field, v)?;
    if v > 0.0 && f == 0.0 {
        return Err(format!(
            "{field} = {} rounds to 0 in f32 (below 1.4e-45): it must be positive",
            shown(v)
        ));
    }
    if f <= 0.0 {
        return Err(format!("{field} must be positive, got {}", shown(v)));
    }
    Ok(f)
}

/// A material colour is a reflectance: the fraction of light each channel keeps, in [0, 1]. A
/// larger one makes every bounce between facing mirrors brighter, until f32 overflows to inf and
/// inf − inf gives NaN pixels. 0–255 colours are the common mistake, so when every component is
/// an integer up to 255 the message gives the colour divided by 255.
pub(crate) fn reflectance3(field: &str, v: [f64; 3]) -> Check<[f32; 3]> {
    let out = color3(field, v)?;
    if let Some(i) = (0..3).find(|&i| v[i] > 1.0) {
        let mut msg = format!(
            "{field}[{i}] = {} is above 1: a material colour is a reflectance in [0, 1]",
            v[i]
        );
        if v.iter().all(|&c| c.fract() == 0.0 && c <= 255.0) {
            let scaled: Vec<String> = v.iter().map(|c| format!("{:.3}", c / 255.0)).collect();
            msg += &format!(
                "; for a 0-255 colour divide by 255: [{}]",
                scaled.join(", ")
            );
        }
        return Err(msg);
    }
    Ok(out)
}

/// The largest radiance component accepted from a light (`colour × intensity`) or the
/// background. The pixel is a product of these with reflectances (at most 1) and, for a light,
/// the falloff `cos / d²`, summed over at most 256 samples: 1e30 leaves f32 a factor of 3e8 for
/// the falloff and the sum, where a light of colour 1e38 and intensity 100 made 465 pixels of
/// a 32×24 frame inf. (A surface within 1e-4 of a light of 1e30 can still overflow: the
/// falloff has no bound.)
pub(crate) const MAX_RADIANCE: f32 = 1e30;

/// A radiance (in f64, so that the message can name a value beyond f32): each component at
/// most `MAX_RADIANCE`.
pub(crate) fn radiance3(field: &str, v: [f64; 3]) -> Check<()> {
    if let Some(i) = (0..3).find(|&i| !(v[i] <= MAX_RADIANCE as f64)) {
        return Err(format!(
            "{field} is {} in channel {i}: keep it at or below {MAX_RADIANCE:e}, so that the \
             pixels stay finite in f32",
            shown(v[i])
        ));
    }
    Ok(())
}

/// The largest sphere radius accepted. The kernels square radii and centre distances in f32;
/// 1e18² = 1e36 leaves a factor of 300 below `f32::MAX` (3.4e38) for the sums of three squares,
/// where a radius of 3e38 would make r² = inf and the sphere silently invisible.
pub(crate) const MAX_RADIUS: f64 = 1e18;

/// A sphere radius: positive, finite, and small enough that its square is finite in f32.
pub(crate) fn radius(field: &str, r: f64) -> Check<f32> {
    let f = positive(field, r)?;
    if r > MAX_RADIUS {
        return Err(format!(
            "{field} = {} is too large: the tracer squares it in f32, so keep it at or below \
             {MAX_RADIUS:e}",
            shown(r)
        ));
    }
    Ok(f)
}

/// The largest coordinate magnitude accepted for a point of the scene: the camera, its look-at
/// point, a light, a sphere's box (`centre ± r`), a vertex. The tracer squares distances in
/// f32: between two points within 1e18 of the origin a squared distance is at most 1.2e37, a
/// factor of 28 below `f32::MAX`, where a camera 2e19 from its scene made the view direction's
/// squared length inf and the image blank, and a light that far made every shading point's.
pub(crate) const MAX_COORDINATE: f64 = 1e18;

/// A point: finite, and each coordinate within `MAX_COORDINATE` of the origin.
pub(crate) fn point3(field: &str, v: [f64; 3]) -> Check<[f32; 3]> {
    let out = finite3(field, v)?;
    if let Some(i) = (0..3).find(|&i| v[i].abs() > MAX_COORDINATE) {
        return Err(format!(
            "{field}[{i}] = {} is too far from the origin: the tracer squares distances in \
             f32, so keep coordinates within {MAX_COORDINATE:e}",
            shown(v[i])
        ));
    }
    Ok(out)
}

/// The bounds of a sphere (`centre ± r` on each axis) must lie within `MAX_COORDINATE` of the
/// origin: beyond it the kernels' squares overflow f32 (and a derived centre at inf, a grid
/// with a huge spacing, would poison the BVH's boxes and hide every other sphere). `extent[i]`
/// is the largest |centre| on axis `i` of the spheres being checked.
pub(crate) fn sphere_bounds(field: &str, extent: [f64; 3], r: f64) -> Check<()> {
    for i in 0..3 {
        let reach = extent[i].abs() + r;
        if !(reach <= MAX_COORDINATE) {
            return Err(format!(
                "{field}: a sphere reaches {} on axis {i}: the tracer squares distances in f32, \
                 so keep every sphere within {MAX_COORDINATE:e} of the origin",
                shown(reach)
            ));
        }
    }
    Ok(())
}
