//! Per-element tables for particle files: Bondi's van der Waals radii and the CPK colours (the
//! Jmol variant, whose carbon is grey rather than black so that it shades), and symbol lookup.

/// The radius, in Å, of an element Bondi's table does not list (most metals, for example Fe and
/// Ca). 2.0 Å sits at the upper middle of Bondi's values (1.2 for H to 2.75 for K), so such
/// atoms stay visible without swallowing their neighbours; `radii = { Fe = 1.3 }` overrides it.
pub const FALLBACK_RADIUS: f32 = 2.0;

/// The colour of an element the CPK table does not list: the classic CPK "other" pink.
pub const FALLBACK_CPK: u32 = 0xDD77FF;

/// One row: symbol, Bondi radius in Å (A. Bondi, "van der Waals Volumes and Radii",
/// J. Phys. Chem. 68 (1964) 441, table I), and the CPK colour as sRGB hex (Jmol).
struct Row {
    symbol: &'static str,
    bondi: Option<f32>,
    cpk: u32,
}

const fn row(symbol: &'static str, bondi: Option<f32>, cpk: u32) -> Row {
    Row { symbol, bondi, cpk }
}

#[rustfmt::skip]
const TABLE: &[Row] = &[
    row("H", Some(1.20), 0xFFFFFF), row("He", Some(1.40), 0xD9FFFF),
    row("Li", Some(1.82), 0xCC80FF), row("Be", None, 0xC2FF00), row("B", None, 0xFFB5B5),
    row("C", Some(1.70), 0x909090), row("N", Some(1.55), 0x3050F8), row("O", Some(1.52), 0xFF0D0D),
    row("F", Some(1.47), 0x90E050), row("Ne", Some(1.54), 0xB3E3F5),
    row("Na", Some(2.27), 0xAB5CF2), row("Mg", Some(1.73), 0x8AFF00), row("Al", None, 0xBFA6A6),
    row("Si", Some(2.10), 0xF0C8A0), row("P", Some(1.80), 0xFF8000), row("S", Some(1.80), 0xFFFF30),
    row("Cl", Some(1.75), 0x1FF01F), row("Ar", Some(1.88), 0x80D1E3),
    row("K", Some(2.75), 0x8F40D4), row("Ca", None, 0x3DFF00), row("Ti", None, 0xBFC2C7),
    row("Mn", None, 0x9C7AC7), row("Fe", None, 0xE06633), row("Co", None, 0xF090A0),
    row("Ni", Some(1.63), 0x50D050), row("Cu", Some(1.40), 0xC88033), row("Zn", Some(1.39), 0x7D80B0),
    row("Ga", Some(1.87), 0xC28F8F), row("As", Some(1.85), 0xBD80E3), row("Se", Some(1.90), 0xFFA100),
    row("Br", Some(1.85), 0xA62929), row("Kr", Some(2.02), 0x5CB8D1),
    row("Pd", Some(1.63), 0x006985), row("Ag", Some(1.72), 0xC0C0C0), row("Cd", Some(1.58), 0xFFD98F),
    row("In", Some(1.93), 0xA67573), row("Sn", Some(2.17), 0x668080), row("Te", Some(2.06), 0xD47A00),
    row("I", Some(1.98), 0x940094), row("Xe", Some(2.16), 0x429EB0),
    row("Pt", Some(1.72), 0xD0D0E0), row("Au", Some(1.66), 0xFFD123), row("Hg", Some(1.55), 0xB8B8D0),
    row("Tl", Some(1.96), 0xA6544D), row("Pb", Some(2.02), 0x575961), row("U", Some(1.86), 0x008FFF),
];

/// An element symbol in canonical case (`FE`, `fe` → `Fe`): first letter upper, the rest lower.
/// `None` unless it names one of the 118 elements (deuterium `D` is hydrogen). The scene's
/// `radii` and `materials` keys go through this, so a misspelt key (`Qq`) is refused instead of
/// silently matching nothing; a data file's symbols go through the looser [`symbol_case`].
pub fn canonical_symbol(s: &str) -> Option<String> {
    let out = symbol_case(s)?;
    pdbtbx::Element::from_symbol(&out).is_some().then_some(out)
}

/// A data file's element symbol in canonical case (`FE`, `fe` → `Fe`), whether or not it names an
/// element: a dummy atom's `Zz` stays `Zz` and is drawn with the fallbacks ([`is_known`] tells).
/// `None` unless it is one to three ASCII letters. Deuterium `D` is hydrogen.
pub fn symbol_case(s: &str) -> Option<String> {
    if s.is_empty() || s.len() > 3 || !s.bytes().all(|b| b.is_ascii_alphabetic()) {
        return None;
    }
    let mut out = s[..1].to_ascii_uppercase();
    out.push_str(&s[1..].to_ascii_lowercase());
    if out == "D" {
        out = "H".into();
    }
    Some(out)
}

/// Whether the tables here list `symbol` (canonical case) at all: one they do not gets both
/// [`FALLBACK_RADIUS`] and [`FALLBACK_CPK`], which the particle reader warns about.
pub fn is_known(symbol: &str) -> bool {
    find(symbol).is_some()
}

fn find(symbol: &str) -> Option<&'static Row> {
    TABLE.iter().find(|r| r.symbol == symbol)
}

/// Bondi's van der Waals radius of `symbol` (canonical case) in Å, or [`FALLBACK_RADIUS`].
pub fn vdw_radius(symbol: &str) -> f32 {
    find(symbol)
        .and_then(|r| r.bondi)
        .unwrap_or(FALLBACK_RADIUS)
}

/// Whether Bondi's table lists `symbol`.
pub fn has_bondi_radius(symbol: &str) -> bool {
    find(symbol).is_some_and(|r| r.bondi.is_some())
}

/// The CPK colour of `symbol` as a *linear* RGB albedo: the table's sRGB values decoded, since the
/// framebuffer is linear and the PNG writer encodes to sRGB again.
pub fn cpk_albedo(symbol: &str) -> [f32; 3] {
    let hex = find(symbol).map_or(FALLBACK_CPK, |r| r.cpk);
    let channel = |shift: u32| srgb_to_linear(((hex >> shift) & 0xFF) as f32 / 255.0);
    [channel(16), channel(8), channel(0)]
}

/// The sRGB → linear transfer function (IEC 61966-2-1), the inverse of the PNG writer's.
fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.040_45 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn symbols_are_canonicalised_and_junk_rejected() {
        assert_eq!(canonical_symbol("FE").as_deref(), Some("Fe"));
        assert_eq!(canonical_symbol("o").as_deref(), Some("O"));
        assert_eq!(canonical_symbol("D").as_deref(), Some("H"));
        for bad in ["", "1", "C1", "Abcd", "Ö", "Qq", "X", "Zz", "Uuu"] {
            assert_eq!(canonical_symbol(bad), None, "{bad:?}");
        }
        // Every element, not only those the tables list.
        for good in ["Og", "RB", "y", "Tc", "Fe", "Xe"] {
            assert!(canonical_symbol(good).is_some(), "{good:?}");
        }
        // A data file's symbols only need to look like one.
        assert_eq!(symbol_case("ZZ").as_deref(), Some("Zz"));
        assert_eq!(symbol_case("d").as_deref(), Some("H"));
        for bad in ["", "1", "C1", "Abcd", "Ö"] {
            assert_eq!(symbol_case(bad), None, "{bad:?}");
        }
        assert!(is_known("Fe") && is_known("C") && !is_known("Zz") && !is_known("Rb"));
    }

    #[test]
    fn bondi_radii_and_the_fallback() {
        assert_eq!(vdw_radius("H"), 1.20);
        assert_eq!(vdw_radius("C"), 1.70);
        assert_eq!(vdw_radius("O"), 1.52);
        assert_eq!(vdw_radius("K"), 2.75);
        assert!(!has_bondi_radius("Fe"));
        assert_eq!(vdw_radius("Fe"), FALLBACK_RADIUS);
        assert_eq!(vdw_radius("Xx"), FALLBACK_RADIUS);
    }

    #[test]
    fn cpk_colours_are_linear() {
        assert_eq!(cpk_albedo("H"), [1.0, 1.0, 1.0]);
        let o = cpk_albedo("O");
        assert_eq!(o[0], 1.0);
        // 0x0D = 13/255 = 0.051 in sRGB is 0.004 linear: decoded, not taken as is.
        assert!(o[1] > 0.003 && o[1] < 0.005, "{o:?}");
        let c = cpk_albedo("C");
        assert!(
            c[0] == c[1] && c[1] == c[2] && c[0] > 0.2 && c[0] < 0.3,
            "{c:?}"
        );
        let other = cpk_albedo("Xx");
        assert!(
            other[0] > 0.7 && other[1] < 0.2 && other[2] == 1.0,
            "{other:?}"
        );
        // Symbols are unique in the table.
        for (i, r) in TABLE.iter().enumerate() {
            assert!(
                TABLE[..i].iter().all(|q| q.symbol != r.symbol),
                "{}",
                r.symbol
            );
            assert_eq!(canonical_symbol(r.symbol).as_deref(), Some(r.symbol));
        }
    }
}
