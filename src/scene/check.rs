//! The value checks shared by the scene file and the command line: each returns the value as
//! f32, or a message naming the field and what was wrong with it.

/// A check's outcome: the value, or the message (without the file location, which the caller adds).
pub(crate) type Check<T> = std::result::Result<T, String>;

pub(crate) fn finite(field: &str, v: f64) -> Check<f32> {
    if !v.is_finite() {
        return Err(format!("{field} must be finite, got {v}"));
    }
    let f = v as f32;
    if !f.is_finite() {
        return Err(format!("{field} = {v} is too large for f32"));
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
        return Err(format!("{field} must be >= 0, got {v}"));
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
    if f <= 0.0 {
        return Err(format!("{field} must be positive, got {v}"));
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

/// The largest sphere radius accepted. The kernels square radii and centre distances in f32;
/// 1e18² = 1e36 leaves a factor of 300 below `f32::MAX` (3.4e38) for the sums of three squares,
/// where a radius of 3e38 would make r² = inf and the sphere silently invisible.
pub(crate) const MAX_RADIUS: f64 = 1e18;

/// A sphere radius: positive, finite, and small enough that its square is finite in f32.
pub(crate) fn radius(field: &str, r: f64) -> Check<f32> {
    let f = positive(field, r)?;
    if r > MAX_RADIUS {
        return Err(format!(
            "{field} = {r} is too large: the tracer squares it in f32, so keep it at or below \
             {MAX_RADIUS:e}"
        ));
    }
    Ok(f)
}

/// The bounds of a sphere (`centre ± r` on each axis) must be finite in f32: a derived centre at
/// inf (a grid with a huge spacing) would poison the BVH's boxes and hide every other sphere.
/// `extent[i]` is the largest |centre| on axis `i` of the spheres being checked.
pub(crate) fn sphere_bounds(field: &str, extent: [f64; 3], r: f64) -> Check<()> {
    for i in 0..3 {
        let reach = extent[i].abs() + r;
        if !(reach as f32).is_finite() {
            return Err(format!(
                "{field}: a sphere reaches {reach:e} on axis {i}, beyond the f32 range"
            ));
        }
    }
    Ok(())
}
