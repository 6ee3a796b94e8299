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
