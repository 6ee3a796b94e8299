//! Plain-text sphere lists: one sphere per line, `x y z radius material_index [r g b]`, with
//! blank lines and `#` comments; the optional colour (each in [0, 1]) multiplies the material's. Large files are cut at line boundaries and the pieces parsed in parallel,
//! then appended in file order, so the result does not depend on the thread count.

use std::path::Path;

use rayon::prelude::*;

use super::{Spheres, check};
use crate::error::{Error, Result};

/// Bytes of text per parallel piece: big enough that a piece costs far more than its scheduling.
const PIECE_BYTES: usize = 1 << 20;

/// Reads the sphere list at `path` and appends its spheres to `out`. Errors name `path`.
pub fn load_sphere_list(path: &Path, material_count: usize, out: &mut Spheres) -> Result<()> {
    let bytes = super::read_input_file(path, "sphere list")?;
    let name = path.display().to_string();
    let text = std::str::from_utf8(&bytes).map_err(|e| {
        let line = 1 + bytes[..e.valid_up_to()]
            .iter()
            .filter(|&&b| b == b'\n')
            .count();
        Error::input(format!("{name}:{line}: the sphere list is not UTF-8 text"))
    })?;
    parse_sphere_list(text, &name, material_count, out)
}

/// Parses a sphere list and appends its spheres to `out`. On error `out` is left unchanged and
/// the message is `display_name:LINE: what was wrong`, with the line 1-based.
pub fn parse_sphere_list(
    text: &str,
    display_name: &str,
    material_count: usize,
    out: &mut Spheres,
) -> Result<()> {
    // A leading UTF-8 byte-order mark (Windows editors write one) is invisible in an editor and
    // would otherwise make the first number unreadable; the TOML reader skips it too.
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let pieces = split_at_lines(text, PIECE_BYTES);
    let parsed: Vec<std::result::Result<Piece, PieceError>> = pieces
        .par_iter()
        .map(|piece| parse_piece(piece, material_count))
        .collect();
    // Line numbers are piece-local; add up the lines of the pieces before the first failure.
    let mut lines_before = 0;
    let mut total = 0;
    for p in &parsed {
        match p {
            Ok(p) => {
                lines_before += p.lines;
                total += p.spheres.len();
            }
            Err(e) => {
                return Err(Error::input(format!(
                    "{display_name}:{}: {}",
                    lines_before + e.line,
                    e.message
                )));
            }
        }
    }
    out.cx.reserve(total);
    out.cy.reserve(total);
    out.cz.reserve(total);
    out.r.reserve(total);
    out.material.reserve(total);
    for p in parsed.into_iter().flatten() {
        let mut spheres = p.spheres;
        out.append(&mut spheres);
    }
    Ok(())
}

/// Cuts `text` into pieces of about `target` bytes, each ending just after a newline (the last
/// piece may end without one).
fn split_at_lines(text: &str, target: usize) -> Vec<&str> {
    let mut pieces = Vec::with_capacity(text.len() / target + 1);
    let mut rest = text;
    while rest.len() > target {
        let cut = match rest.as_bytes()[target..].iter().position(|&b| b == b'\n') {
            Some(p) => target + p + 1,
            None => rest.len(),
        };
        let (head, tail) = rest.split_at(cut);
        pieces.push(head);
        rest = tail;
    }
    if !rest.is_empty() {
        pieces.push(rest);
    }
    pieces
}

struct Piece {
    spheres: Spheres,
    /// Lines in the piece, so the next piece's line numbers can be offset.
    lines: usize,
}

struct PieceError {
    /// 1-based, local to the piece.
    line: usize,
    message: String,
}

const FIELD_NAMES: [&str; 4] = ["x", "y", "z", "radius"];

fn parse_piece(text: &str, material_count: usize) -> std::result::Result<Piece, PieceError> {
    // ~30 bytes per sphere line; reserving avoids regrowth in the hot loop.
    let mut spheres = Spheres::with_capacity(text.len() / 24);
    let mut lines = 0;
    for line in text.split_terminator('\n') {
        lines += 1;
        let err = |message: String| PieceError {
            line: lines,
            message,
        };
        let data = match line.find('#') {
            Some(p) => &line[..p],
            None => line,
        };
        let mut tokens = [""; 8];
        let mut n = 0;
        for tok in data.split_ascii_whitespace() {
            if n < 8 {
                tokens[n] = tok;
            }
            n += 1;
        }
        if n == 0 {
            continue;
        }
        if n != 5 && n != 8 {
            return Err(err(format!(
                "expected 5 fields `x y z radius material_index` or 8 with a colour `r g b`, found {n}"
            )));
        }
        let mut v = [0f32; 4];
        for i in 0..4 {
            v[i] = tokens[i].parse::<f32>().map_err(|_| {
                err(format!(
                    "{}: cannot parse `{}` as a number",
                    FIELD_NAMES[i], tokens[i]
                ))
            })?;
            // `parse` accepts "nan", "inf" and overflows such as 1e39 to inf.
            if !v[i].is_finite() {
                return Err(err(format!(
                    "{} must be finite, got `{}`",
                    FIELD_NAMES[i], tokens[i]
                )));
            }
        }
        if v[3] <= 0.0 {
            return Err(err(format!("radius must be positive, got `{}`", tokens[3])));
        }
        // The limits inline spheres have (`check::radius`, `check::sphere_bounds`): beyond them
        // the kernels' squares overflow f32 and the sphere vanishes from the packet path.
        let r = v[3] as f64;
        check::radius("radius", r)
            .and_then(|_| check::sphere_bounds("the sphere", [v[0], v[1], v[2]].map(f64::from), r))
            .map_err(err)?;
        let material: u32 = tokens[4].parse().map_err(|_| {
            err(format!(
                "material index must be a non-negative integer, got `{}`",
                tokens[4]
            ))
        })?;
        if material as usize >= material_count {
            return Err(err(format!(
                "material index {material} is out of range: the scene has {material_count} material{}",
                if material_count == 1 { "" } else { "s" }
            )));
        }
        if n == 5 {
            spheres.push([v[0], v[1], v[2]], v[3], material);
            continue;
        }
        let mut rgb = [0f32; 3];
        for k in 0..3 {
            let tok = tokens[5 + k];
            let name = ["r", "g", "b"][k];
            rgb[k] = tok
                .parse::<f32>()
                .map_err(|_| err(format!("{name}: cannot parse `{tok}` as a number")))?;
            // Catches NaN too. 0–255 colours must be scaled, not clamped to white in silence.
            if !(0.0..=1.0).contains(&rgb[k]) {
                return Err(err(format!(
                    "{name} must be in [0, 1], got `{tok}`{}",
                    if rgb[k] > 1.0 && rgb[k] <= 255.0 {
                        " (for 0-255 colours divide by 255)"
                    } else {
                        ""
                    }
                )));
            }
        }
        spheres.push_colored([v[0], v[1], v[2]], v[3], material, rgb);
    }
    Ok(Piece { spheres, lines })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str, materials: usize) -> Result<Spheres> {
        let mut s = Spheres::default();
        parse_sphere_list(text, "p.txt", materials, &mut s).map(|_| s)
    }

    fn err(text: &str, materials: usize) -> String {
        parse(text, materials).unwrap_err().to_string()
    }

    #[test]
    fn comments_blank_lines_and_crlf_are_skipped() {
        let text = "# particles\n\n1 2 3 0.5 0\n   \n-1.5e1 0 +2 1 1 # trailing comment\r\n\t# indented\n4 5 6 2 0";
        let s = parse(text, 2).unwrap();
        assert_eq!(s.len(), 3);
        assert_eq!(s.center(0), [1.0, 2.0, 3.0]);
        assert_eq!(s.center(1), [-15.0, 0.0, 2.0]);
        assert_eq!((s.r[1], s.material[1]), (1.0, 1));
        assert_eq!(s.center(2), [4.0, 5.0, 6.0]);
        assert!(parse("", 0).unwrap().is_empty());
    }

    #[test]
    fn wrong_field_count_names_line() {
        let e = err("1 2 3 1 0\n# c\n1 2 3 1\n", 1);
        assert!(e.starts_with("p.txt:3: expected 5 fields"), "{e}");
        assert!(e.contains("found 4"), "{e}");
        assert!(err("1 2 3 1 0 7\n", 1).contains("p.txt:1: expected 5 fields"));
    }

    #[test]
    fn unparsable_number_is_quoted() {
        let e = err("\n\n1 2 3 1 0\n1 2.x 3 1 0\n", 1);
        assert!(e.starts_with("p.txt:4: y: cannot parse `2.x`"), "{e}");
    }

    #[test]
    fn nan_and_inf_are_rejected() {
        assert!(err("nan 0 0 1 0\n", 1).starts_with("p.txt:1: x must be finite, got `nan`"));
        assert!(err("0 0 0 inf 0\n", 1).starts_with("p.txt:1: radius must be finite"));
        assert!(err("0 0 1e39 1 0\n", 1).starts_with("p.txt:1: z must be finite, got `1e39`"));
    }

    #[test]
    fn non_positive_radius_is_rejected() {
        assert!(
            err("0 0 0 1 0\n0 0 0 -1 0\n", 1)
                .starts_with("p.txt:2: radius must be positive, got `-1`")
        );
        assert!(err("0 0 0 0 0\n", 1).contains("radius must be positive"));
    }

    #[test]
    fn material_index_out_of_range_gives_count() {
        let e = err("0 0 0 1 3\n", 3);
        assert!(
            e.starts_with("p.txt:1: material index 3 is out of range: the scene has 3 materials"),
            "{e}"
        );
        assert!(err("0 0 0 1 -1\n", 3).contains("non-negative integer, got `-1`"));
        assert!(err("0 0 0 1 0.5\n", 3).contains("got `0.5`"));
        assert!(err("0 0 0 1 0\n", 0).contains("the scene has 0 materials"));
    }

    #[test]
    fn line_numbers_are_global_across_pieces() {
        // The cut points fall on line boundaries and lose nothing.
        let mut text = String::new();
        for i in 0..10_000 {
            text.push_str(&format!("{i} 0 0 0.5 0\n"));
            if i % 7 == 0 {
                text.push_str("# comment\n\n");
            }
        }
        let good_lines = text.lines().count();
        text.push_str("1 2 3 oops 0\n");
        let pieces = split_at_lines(&text, 1000);
        assert!(pieces.len() > 50);
        assert_eq!(pieces.concat(), text);
        let e = err(&text, 1);
        assert!(
            e.starts_with(&format!("p.txt:{}: radius", good_lines + 1)),
            "{e}"
        );
        // A file of several pieces keeps its order and counts lines across the cuts.
        let mut big = String::new();
        for i in 0..200_000 {
            big.push_str(&format!("{i} 1 2 0.25 0 # sphere {i}\n"));
        }
        assert!(big.len() > 2 * PIECE_BYTES);
        let s = parse(&big, 1).unwrap();
        assert_eq!(s.len(), 200_000);
        assert!(s.cx.iter().enumerate().all(|(i, &x)| x == i as f32));
        big.push_str("1 2\n");
        assert!(err(&big, 1).starts_with("p.txt:200001: expected 5 fields"));
    }

    #[test]
    fn colour_columns_are_optional_per_line_and_checked() {
        let s = parse("0 0 0 1 0\n1 0 0 1 0 0.5 0.25 1\n", 1).unwrap();
        assert!(s.has_colors());
        assert_eq!(s.rgb[0], [1.0, 0.5]);
        assert_eq!(s.rgb[2], [1.0, 1.0]);
        assert_eq!(s.tint(1, [0.5, 1.0, 0.5]), [0.25, 0.25, 0.5]);
        // Without colour columns there are no colour arrays (model only what the scene needs).
        assert!(!parse("0 0 0 1 0\n", 1).unwrap().has_colors());
        let e = err("0 0 0 1 0 255 0 0\n", 1);
        assert!(
            e.starts_with("p.txt:1: r must be in [0, 1], got `255`"),
            "{e}"
        );
        assert!(e.contains("divide by 255"), "{e}");
        assert!(err("0 0 0 1 0 0 -0.1 0\n", 1).contains("g must be in [0, 1]"));
        assert!(err("0 0 0 1 0 0 0 nan\n", 1).contains("b must be in [0, 1]"));
        assert!(err("0 0 0 1 0 0 0 x\n", 1).contains("b: cannot parse `x`"));
        assert!(err("0 0 0 1 0 0 0\n", 1).contains("found 7"));
        // Across parallel pieces, a coloured piece after a plain one backfills white.
        let mut big = String::new();
        for i in 0..100_000 {
            big.push_str(&format!("{i} 1 2 0.25 0\n"));
        }
        big.push_str("0 0 0 1 0 0.5 0.5 0.5\n");
        assert!(big.len() > PIECE_BYTES);
        let s = parse(&big, 1).unwrap();
        assert_eq!(s.rgb[1].len(), 100_001);
        assert_eq!((s.rgb[1][0], s.rgb[1][100_000]), (1.0, 0.5));
    }

    #[test]
    fn failed_parse_leaves_output_unchanged() {
        let mut s = Spheres::default();
        s.push([0.0; 3], 1.0, 0);
        assert!(parse_sphere_list("1 1 1 1 0\nbad\n", "p.txt", 1, &mut s).is_err());
        assert_eq!(s.len(), 1);
    }

    #[test]
    fn missing_file_names_the_path() {
        let mut s = Spheres::default();
        let e = load_sphere_list(Path::new("/nonexistent/dir/list.txt"), 1, &mut s).unwrap_err();
        assert!(
            e.to_string()
                .contains("cannot read sphere list /nonexistent/dir/list.txt"),
            "{e}"
        );
    }
}
