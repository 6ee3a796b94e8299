//! Particle and molecular files read as they are: PDB and mmCIF through `pdbtbx`, XYZ with a small
//! reader of our own, each optionally gzipped. The result is atoms (element, position); turning
//! them into spheres and materials is the scene builder's. Errors read `FILE:LINE: what`.
//!
//! Limits and conventions:
//! - A `.gz` file may inflate to at most [`MAX_INFLATED_BYTES`], and to no more text than the
//!   memory budget (`--max-memory`, the memory available, `ulimit -v`) allows for its atoms
//!   ([`inflate_limit`]).
//! - Element symbols the tables of [`super::elements`] do not list (a dummy atom's `Zz`, or an
//!   element such as Mo) are drawn with the fallback radius and colour, and one warning per file
//!   names them with their counts.

use std::cell::Cell;
use std::io::Read;
use std::path::Path;

use super::budget::{self, BYTES_PER_SPHERE, format_bytes};
use super::elements::{self, symbol_case};
use crate::error::{Error, Result};

/// The most bytes a `.gz` particle file may inflate to. A guard against a decompression bomb,
/// which the memory budget (estimated from the gzip trailer) cannot see through when the trailer
/// lies: 4 GiB of PDB text is about 50 M atoms, beyond what one render here can hold anyway. The
/// memory budget usually allows less ([`inflate_limit`]).
pub const MAX_INFLATED_BYTES: u64 = 4 << 30;

/// The shortest line of each format, used to estimate atoms from a file's size before reading it:
/// a PDB `ATOM` record is 80 columns plus a newline (66 without the element columns, the floor),
/// an mmCIF `atom_site` row is rarely under 60, an XYZ line `H 0 0 0` is at least 8.
pub const PDB_BYTES_PER_ATOM: u64 = 54;
pub const CIF_BYTES_PER_ATOM: u64 = 40;
pub const XYZ_BYTES_PER_ATOM: u64 = 8;

/// Bytes `pdbtbx` holds per atom while it parses (its `Atom` with name strings, residue and chain
/// structure, and the text): the cost of reading, before the atoms become 20-byte spheres.
pub const PARSED_BYTES_PER_ATOM: u64 = 400;

thread_local! {
    /// `--max-memory` of the scene being loaded on this thread ([`with_max_memory`]).
    static MAX_MEMORY: Cell<Option<u64>> = const { Cell::new(None) };
}

/// Runs `f` (the building of a scene) with `max_memory` (`--max-memory`) as the cap the particle
/// files it reads are inflated within ([`inflate_limit`]); the loader wraps the scene builder in
/// this, which reaches [`load`] without a way to pass it.
pub fn with_max_memory<T>(max_memory: Option<u64>, f: impl FnOnce() -> T) -> T {
    struct Restore(Option<u64>);
    impl Drop for Restore {
        fn drop(&mut self) {
            MAX_MEMORY.with(|m| m.set(self.0));
        }
    }
    let _restore = Restore(MAX_MEMORY.with(|m| m.replace(max_memory)));
    f()
}

/// The most text a `.gz` file of `format` may inflate to, and why when it is the memory budget:
/// the text whose atoms the loader's estimate would have refused had the gzip trailer told the
/// truth (each [`Format::bytes_per_atom`] bytes of text may be an atom that costs
/// [`PARSED_BYTES_PER_ATOM`] to read and [`BYTES_PER_SPHERE`] to render, beside the text itself),
/// and never more than [`MAX_INFLATED_BYTES`].
pub fn inflate_limit(format: Format) -> (u64, Option<String>) {
    let per_atom = format.bytes_per_atom();
    if let Some((limit, which)) = budget::budget(MAX_MEMORY.with(Cell::get)) {
        let text = limit as u128 * per_atom as u128
            / (per_atom + PARSED_BYTES_PER_ATOM + BYTES_PER_SPHERE) as u128;
        if text < MAX_INFLATED_BYTES as u128 {
            let why = format!(
                "the most text that fits the memory budget ({which}; each {per_atom} B of {} \
                 text may be an atom that needs {} B to read and render)",
                format.name(),
                PARSED_BYTES_PER_ATOM + BYTES_PER_SPHERE
            );
            return (text as u64, Some(why));
        }
    }
    (MAX_INFLATED_BYTES, None)
}

/// The formats, from the file extension (`.pdb`, `.ent`; `.cif`, `.mmcif`; `.xyz`; each may end
/// in `.gz`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    Pdb,
    Mmcif,
    Xyz,
}

impl Format {
    /// The format of `path` and whether it is gzipped.
    pub fn of(path: &Path) -> std::result::Result<(Format, bool), String> {
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().to_ascii_lowercase())
            .unwrap_or_default();
        let (stem, gz) = match name.strip_suffix(".gz") {
            Some(s) => (s, true),
            None => (name.as_str(), false),
        };
        let format = match stem.rsplit_once('.').map(|(_, e)| e) {
            Some("pdb" | "ent") => Format::Pdb,
            Some("cif" | "mmcif") => Format::Mmcif,
            Some("xyz") => Format::Xyz,
            _ => {
                return Err(format!(
                    "{}: unknown particle format: use .pdb, .ent, .cif, .mmcif or .xyz, \
                     optionally gzipped (.pdb.gz)",
                    path.display()
                ));
            }
        };
        Ok((format, gz))
    }

    pub fn bytes_per_atom(self) -> u64 {
        match self {
            Format::Pdb => PDB_BYTES_PER_ATOM,
            Format::Mmcif => CIF_BYTES_PER_ATOM,
            Format::Xyz => XYZ_BYTES_PER_ATOM,
        }
    }

    fn name(self) -> &'static str {
        match self {
            Format::Pdb => "PDB",
            Format::Mmcif => "mmCIF",
            Format::Xyz => "XYZ",
        }
    }
}

/// Atoms of one file: positions, and for each an index into `symbols` (canonical element
/// symbols, each once, in order of first appearance).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Atoms {
    pub position: Vec<[f32; 3]>,
    pub element: Vec<u16>,
    pub symbols: Vec<String>,
}

impl Atoms {
    pub fn len(&self) -> usize {
        self.position.len()
    }

    pub fn is_empty(&self) -> bool {
        self.position.is_empty()
    }

    /// Appends an atom; `line` is only for the message when the position does not fit f32.
    fn push(
        &mut self,
        symbol: String,
        p: [f64; 3],
        line: usize,
    ) -> std::result::Result<(), Located> {
        let mut out = [0f32; 3];
        for k in 0..3 {
            let f = p[k] as f32;
            if !f.is_finite() {
                let axis = ["x", "y", "z"][k];
                return Err(Located::at(
                    line,
                    format!("{axis} must be finite, got {}", p[k]),
                ));
            }
            out[k] = f;
        }
        let index = match self.symbols.iter().position(|s| *s == symbol) {
            Some(i) => i,
            None => {
                self.symbols.push(symbol);
                self.symbols.len() - 1
            }
        };
        self.position.push(out);
        self.element.push(index as u16);
        Ok(())
    }

    /// The warning for atoms whose element the tables do not list, which get the fallback radius
    /// and colour: one message naming each such symbol with its count, or `None`. `name` is the
    /// file.
    pub fn unknown_elements_warning(&self, name: &str) -> Option<String> {
        let mut counts = vec![0usize; self.symbols.len()];
        for &e in &self.element {
            counts[e as usize] += 1;
        }
        let unknown: Vec<(&String, usize)> = self
            .symbols
            .iter()
            .zip(counts)
            .filter(|(s, _)| !elements::is_known(s))
            .collect();
        if unknown.is_empty() {
            return None;
        }
        let total: usize = unknown.iter().map(|(_, n)| n).sum();
        let list: Vec<String> = unknown.iter().map(|(s, n)| format!("{s} ×{n}")).collect();
        Some(format!(
            "{name}: {total} atom{} of elements the tracer has no radius or colour for ({}) are \
             drawn with {:.1} Å and the CPK colour for other elements; for a real element, set \
             `radii` and `materials`",
            if total == 1 { "" } else { "s" },
            list.join(", "),
            elements::FALLBACK_RADIUS
        ))
    }
}

/// A message with an optional 1-based line.
struct Located {
    line: Option<usize>,
    message: String,
}

impl Located {
    fn at(line: usize, message: impl Into<String>) -> Located {
        Located {
            line: Some(line),
            message: message.into(),
        }
    }
}

/// Reads the particle file at `path` (format from the extension). Errors name `path` and, where
/// the problem is in the text, the line. Atoms of elements the tables do not list are kept, and a
/// warning naming them goes to stderr.
pub fn load(path: &Path) -> Result<Atoms> {
    let (format, gz) = Format::of(path).map_err(Error::input)?;
    let raw = super::read_input_file(path, "particle file")?;
    let name = path.display().to_string();
    let bytes = if gz {
        let (limit, why) = inflate_limit(format);
        inflate(&raw, &name, limit, why.as_deref())?
    } else {
        raw
    };
    let atoms = parse(&bytes, format, &name)?;
    if let Some(w) = atoms.unknown_elements_warning(&name) {
        eprintln!("warning: {w}");
    }
    Ok(atoms)
}

/// Gunzips `raw` (all members), refusing more than `limit` bytes of text; `why` says what the
/// limit is when it is not [`MAX_INFLATED_BYTES`].
fn inflate(raw: &[u8], name: &str, limit: u64, why: Option<&str>) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    // The trailer's size (of the last member, modulo 2³²) is a hint only; within the limit it
    // saves the regrowth of the buffer.
    if let Some(t) = raw.len().checked_sub(4) {
        let hint = u32::from_le_bytes([raw[t], raw[t + 1], raw[t + 2], raw[t + 3]]) as u64;
        out.reserve(hint.min(limit) as usize + 1);
    }
    flate2::read::MultiGzDecoder::new(raw)
        .take(limit + 1)
        .read_to_end(&mut out)
        .map_err(|e| Error::input(format!("{name}: cannot decompress: {e}")))?;
    if out.len() as u64 > limit {
        return Err(Error::input(match why {
            Some(why) => format!(
                "{name}: inflates to more than {}, {why}",
                format_bytes(limit)
            ),
            None => format!(
                "{name}: inflates to more than {} GiB, the most a particle file may hold",
                limit >> 30
            ),
        }));
    }
    Ok(out)
}

/// Parses particle text already read (and inflated). `name` is used in messages.
pub fn parse(bytes: &[u8], format: Format, name: &str) -> Result<Atoms> {
    let located = |e: Located| match e.line {
        Some(l) => Error::input(format!("{name}:{l}: {}", e.message)),
        None => Error::input(format!("{name}: {}", e.message)),
    };
    let atoms = match format {
        Format::Xyz => {
            let text = std::str::from_utf8(bytes).map_err(|e| {
                let line = 1 + bytes[..e.valid_up_to()]
                    .iter()
                    .filter(|&&b| b == b'\n')
                    .count();
                Error::input(format!("{name}:{line}: the XYZ file is not UTF-8 text"))
            })?;
            parse_xyz(text).map_err(located)?
        }
        Format::Pdb | Format::Mmcif => parse_pdbtbx(bytes, format).map_err(located)?,
    };
    if atoms.is_empty() {
        return Err(Error::input(format!("{name}: the file holds no atoms")));
    }
    Ok(atoms)
}

/// XYZ: line 1 the atom count, line 2 a comment, then `element x y z` per atom (further columns,
/// such as velocities, are ignored). A trajectory holds several frames; only the first is read.
fn parse_xyz(text: &str) -> std::result::Result<Atoms, Located> {
    let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l));
    let (_, first) = lines
        .next()
        .ok_or_else(|| Located::at(1, "expected the atom count, found an empty file"))?;
    let count: usize = first.trim().parse().map_err(|_| {
        Located::at(
            1,
            format!(
                "expected the atom count (a non-negative integer), got `{}`",
                first.trim()
            ),
        )
    })?;
    if lines.next().is_none() {
        return Err(Located::at(2, "expected the comment line"));
    }
    let mut atoms = Atoms::default();
    let mut last_line = 2;
    for (line, text) in lines.by_ref().take(count) {
        last_line = line;
        let mut tokens = text.split_ascii_whitespace();
        let Some(el) = tokens.next() else {
            return Err(Located::at(
                line,
                "expected `element x y z`, found a blank line",
            ));
        };
        let symbol = symbol_case(el).ok_or_else(|| {
            Located::at(
                line,
                format!("expected an element symbol such as C or Fe, got `{el}`"),
            )
        })?;
        let mut p = [0f64; 3];
        for (k, axis) in ["x", "y", "z"].iter().enumerate() {
            let tok = tokens.next().ok_or_else(|| {
                Located::at(line, format!("expected `element x y z`, {axis} is missing"))
            })?;
            p[k] = tok.parse().map_err(|_| {
                Located::at(line, format!("{axis}: cannot parse `{tok}` as a number"))
            })?;
            if !p[k].is_finite() {
                return Err(Located::at(
                    line,
                    format!("{axis} must be finite, got `{tok}`"),
                ));
            }
        }
        atoms.push(symbol, p, line)?;
    }
    if atoms.len() < count {
        return Err(Located::at(
            last_line + 1,
            format!(
                "the header promises {count} atoms, the file ends after {}",
                atoms.len()
            ),
        ));
    }
    Ok(atoms)
}

/// PDB or mmCIF through `pdbtbx`, first model only (an NMR ensemble would otherwise overlay all
/// its models). Its breaking errors come back with their line; a panic inside it (malformed input
/// it does not expect) becomes an error too, never a crash.
fn parse_pdbtbx(bytes: &[u8], format: Format) -> std::result::Result<Atoms, Located> {
    match format {
        Format::Pdb => check_pdb_coordinates(bytes)?,
        _ => check_cif_coordinates(bytes)?,
    }
    quiet_pdbtbx_panics();
    let read = || {
        let mut options = pdbtbx::ReadOptions::new();
        options
            .set_format(match format {
                Format::Mmcif => pdbtbx::Format::Mmcif,
                _ => pdbtbx::Format::Pdb,
            })
            .set_level(pdbtbx::StrictnessLevel::Loose)
            .set_only_first_model(true);
        options.read_raw(std::io::BufReader::new(bytes))
    };
    let result = std::panic::catch_unwind(read).map_err(|payload| {
        let why = payload
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| payload.downcast_ref::<String>().cloned())
            .unwrap_or_default();
        Located {
            line: None,
            message: format!("malformed file, the PDB/mmCIF reader gave up: {why}"),
        }
    })?;
    let pdb = match result {
        Ok((pdb, _warnings)) => pdb,
        Err(errors) => {
            let worst = errors
                .iter()
                .find(|e| e.level() == pdbtbx::ErrorLevel::BreakingError)
                .or(errors.first());
            return Err(match worst {
                Some(e) => pdb_error(e),
                None => Located {
                    line: None,
                    message: "the PDB/mmCIF reader rejected the file".into(),
                },
            });
        }
    };
    let mut atoms = Atoms::default();
    atoms.position.reserve(pdb.atom_count());
    for atom in pdb.atoms() {
        let symbol = match atom.element() {
            Some(e) => e.symbol().to_string(),
            // No element pdbtbx knows: the first letter of the atom name, the PDB convention for
            // the organic elements, keeping a symbol that is not an element's (`X`).
            None => atom
                .name()
                .chars()
                .find(|c| c.is_ascii_alphabetic())
                .and_then(|c| symbol_case(&c.to_string()))
                .ok_or_else(|| Located {
                    line: None,
                    message: format!(
                        "atom {} (`{}`) has no element and its name gives none",
                        atom.serial_number(),
                        atom.name()
                    ),
                })?,
        };
        let symbol = symbol_case(&symbol).unwrap_or(symbol);
        let (x, y, z) = atom.pos();
        atoms.push(symbol, [x, y, z], 0).map_err(|mut e| {
            e.line = None;
            e.message = format!("atom {}: {}", atom.serial_number(), e.message);
            e
        })?;
    }
    Ok(atoms)
}

/// Makes panics raised inside `pdbtbx` silent (they become errors through `catch_unwind`), and
/// leaves every other panic to the hook that was installed before. Installed once.
fn quiet_pdbtbx_panics() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            let in_pdbtbx = info.location().is_some_and(|l| l.file().contains("pdbtbx"));
            if !in_pdbtbx {
                previous(info);
            }
        }));
    });
}

/// Checks the coordinates of every `ATOM`/`HETATM` record (columns 31–54, three numbers of 8
/// columns) before `pdbtbx` reads them, which would otherwise panic on some malformed records
/// without saying where; this gives the line.
fn check_pdb_coordinates(bytes: &[u8]) -> std::result::Result<(), Located> {
    for (i, line) in bytes.split(|&b| b == b'\n').enumerate() {
        if !(line.starts_with(b"ATOM  ") || line.starts_with(b"HETATM")) {
            continue;
        }
        let line_no = i + 1;
        let record = String::from_utf8_lossy(&line[..6]).trim().to_string();
        if line.len() < 54 {
            return Err(Located::at(
                line_no,
                format!(
                    "{record} record is {} columns long; its coordinates need columns 31-54",
                    line.len()
                ),
            ));
        }
        for (k, axis) in ["x", "y", "z"].iter().enumerate() {
            let field = &line[30 + 8 * k..38 + 8 * k];
            let text = String::from_utf8_lossy(field);
            let ok = text.trim().parse::<f64>().is_ok_and(|v| v.is_finite());
            if !ok {
                return Err(Located::at(
                    line_no,
                    format!(
                        "{record} record: {axis} (columns {}-{}) is not a number: `{}`",
                        31 + 8 * k,
                        38 + 8 * k,
                        text.trim()
                    ),
                ));
            }
        }
    }
    Ok(())
}

/// The mmCIF counterpart of [`check_pdb_coordinates`]: in the `_atom_site` loop, every row's
/// `Cartn_x`, `Cartn_y` and `Cartn_z` must be numbers. Rows are whitespace-separated tokens
/// (quoted with ' or " when they hold spaces) and may span lines; the line named is the one
/// holding the bad value.
fn check_cif_coordinates(bytes: &[u8]) -> std::result::Result<(), Located> {
    let text = String::from_utf8_lossy(bytes);
    let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l)).peekable();
    while let Some((_, line)) = lines.next() {
        if line.trim() != "loop_" {
            continue;
        }
        let mut columns = Vec::new();
        while let Some(&(_, l)) = lines.peek() {
            match l.trim().strip_prefix("_atom_site.") {
                Some(name) => columns.push(name.to_string()),
                None => break,
            }
            lines.next();
        }
        let want = ["Cartn_x", "Cartn_y", "Cartn_z"].map(|c| columns.iter().position(|n| n == c));
        if columns.is_empty() {
            continue;
        }
        let mut k = 0usize;
        while let Some(&(line_no, l)) = lines.peek() {
            let t = l.trim_start();
            if t.starts_with('_')
                || t.starts_with("loop_")
                || t.starts_with("data_")
                || t.starts_with('#')
                || t.starts_with(';')
            {
                break;
            }
            lines.next();
            for token in cif_tokens(l) {
                let column = k % columns.len();
                k += 1;
                if let Some(axis) = want.iter().position(|w| *w == Some(column))
                    && !token.parse::<f64>().is_ok_and(|v| v.is_finite())
                {
                    return Err(Located::at(
                        line_no,
                        format!(
                            "_atom_site.Cartn_{} is not a number: `{token}`",
                            ["x", "y", "z"][axis]
                        ),
                    ));
                }
            }
        }
        if !k.is_multiple_of(columns.len()) {
            let line_no = lines.peek().map_or(text.lines().count(), |&(n, _)| n);
            return Err(Located::at(
                line_no,
                format!(
                    "the _atom_site loop ends inside a row ({} values for {} columns)",
                    k,
                    columns.len()
                ),
            ));
        }
    }
    Ok(())
}

/// The CIF tokens of one line: whitespace-separated, or quoted with ' or " (a quote closes only
/// before whitespace or the end, as CIF 1.1 has it).
fn cif_tokens(line: &str) -> Vec<&str> {
    let b = line.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        if b[i].is_ascii_whitespace() {
            i += 1;
            continue;
        }
        let q = b[i];
        if q == b'\'' || q == b'"' {
            let mut j = i + 1;
            while j < b.len()
                && !(b[j] == q && (j + 1 == b.len() || b[j + 1].is_ascii_whitespace()))
            {
                j += 1;
            }
            out.push(&line[i + 1..j.min(b.len())]);
            i = j + 1;
        } else {
            let mut j = i;
            while j < b.len() && !b[j].is_ascii_whitespace() {
                j += 1;
            }
            out.push(&line[i..j]);
            i = j;
        }
    }
    out
}

/// A `pdbtbx` error as `LINE: title: detail`, taking the line from its context.
fn pdb_error(e: &pdbtbx::PDBError) -> Located {
    use pdbtbx::Context;
    fn line_of(c: &Context) -> Option<usize> {
        match c {
            Context::FullLine { linenumber, .. } | Context::Line { linenumber, .. } => {
                Some(*linenumber)
            }
            Context::Range {
                start_linenumber, ..
            }
            | Context::RangeHighlights {
                start_linenumber, ..
            } => Some(*start_linenumber),
            Context::Multiple { contexts } => contexts.iter().find_map(|(_, c)| line_of(c)),
            Context::None | Context::Show { .. } => None,
        }
    }
    let detail = e.long_description().trim();
    Located {
        // pdbtbx counts lines from 1 in PDB files, as we do.
        line: line_of(e.context()),
        message: if detail.is_empty() {
            e.short_description().to_string()
        } else {
            format!("{}: {detail}", e.short_description())
        },
    }
}

/// Atoms a particle file of `bytes` on disk may hold at most, for the memory budget before
/// reading: a gzipped file counts its inflated size from the gzip trailer (ISIZE, the size modulo
/// 2³²; clamped to [`MAX_INFLATED_BYTES`]). Also returns the text bytes held while parsing.
pub fn estimate(path: &Path) -> Option<(u64, u64)> {
    let (format, gz) = Format::of(path).ok()?;
    let meta = std::fs::metadata(path).ok()?;
    if !meta.is_file() {
        return None;
    }
    let text = if gz {
        gzip_isize(path)
            .unwrap_or(0)
            .max(meta.len())
            .min(MAX_INFLATED_BYTES)
    } else {
        meta.len()
    };
    Some((text / format.bytes_per_atom(), text))
}

fn gzip_isize(path: &Path) -> Option<u64> {
    use std::io::{Seek, SeekFrom};
    let mut f = std::fs::File::open(path).ok()?;
    f.seek(SeekFrom::End(-4)).ok()?;
    let mut b = [0u8; 4];
    f.read_exact(&mut b).ok()?;
    Some(u32::from_le_bytes(b) as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn xyz(text: &str) -> std::result::Result<Atoms, String> {
        parse(text.as_bytes(), Format::Xyz, "w.xyz").map_err(|e| e.to_string())
    }

    fn pdb(text: &str) -> std::result::Result<Atoms, String> {
        parse(text.as_bytes(), Format::Pdb, "p.pdb").map_err(|e| e.to_string())
    }

    /// An 78-column ATOM record (name in columns 13-16, element in 77-78).
    fn atom(serial: u32, name: &str, p: [f32; 3], element: &str) -> String {
        format!(
            "ATOM  {serial:>5} {name:<4} ALA A{serial:>4}    {:>8.3}{:>8.3}{:>8.3}  1.00 10.00          {element:>2}\n",
            p[0], p[1], p[2]
        )
    }

    #[test]
    fn unknown_elements_are_kept_and_named_once() {
        let a = xyz("4\nc\nZz 0 0 0\nC 1 0 0\nzz 2 0 0\nMo 3 0 0\n").unwrap();
        assert_eq!(a.symbols, ["Zz", "C", "Mo"]);
        let w = a.unknown_elements_warning("w.xyz").unwrap();
        assert!(w.starts_with("w.xyz: 3 atoms of elements"), "{w}");
        assert!(w.contains("(Zz ×2, Mo ×1)"), "{w}");
        assert!(w.contains("drawn with 2.0 Å"), "{w}");
        let a = xyz("1\nc\nFe 0 0 0\n").unwrap();
        assert_eq!(a.unknown_elements_warning("w.xyz"), None);
        // PDB: a name that gives no element pdbtbx knows keeps its first letter.
        let a = pdb(&atom(1, "X1", [0.0; 3], "")).unwrap();
        assert_eq!(a.symbols, ["X"]);
        assert!(
            a.unknown_elements_warning("p.pdb")
                .unwrap()
                .contains("(X ×1)")
        );
    }

    #[test]
    fn gzip_inflates_within_the_memory_budget() {
        use std::io::Write;
        let text = "REMARK\n".repeat(300_000); // 2.1 MB
        let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
        gz.write_all(text.as_bytes()).unwrap();
        let mut raw = gz.finish().unwrap();
        assert_eq!(
            inflate(&raw, "g.pdb.gz", 3 << 20, None).unwrap().len(),
            text.len()
        );
        // A trailer that lies about the size (which the estimate before reading believes):
        // inflating stops at the limit.
        let n = raw.len();
        raw[n - 4..].copy_from_slice(&1000u32.to_le_bytes());
        let e = inflate(&raw, "g.pdb.gz", 1 << 20, Some("why")).unwrap_err();
        assert_eq!(
            e.to_string(),
            "g.pdb.gz: inflates to more than 1.0 MiB, why"
        );

        // The limit from --max-memory: the text whose atoms would need the budget.
        let (limit, why) = with_max_memory(Some(63 << 20), || inflate_limit(Format::Pdb));
        assert_eq!(limit, (63 << 20) * 54 / 630);
        let why = why.unwrap();
        assert!(why.contains("--max-memory is 63.0 MiB"), "{why}");
        assert!(why.contains("each 54 B of PDB text"), "{why}");
        // Restored afterwards; never above 4 GiB.
        let (after, _) = inflate_limit(Format::Pdb);
        assert!(after > limit || budget::available_memory_bytes().is_some_and(|a| a < 64 << 20));
        let (big, why) = with_max_memory(Some(1 << 50), || inflate_limit(Format::Xyz));
        assert!(big <= MAX_INFLATED_BYTES);
        if big == MAX_INFLATED_BYTES {
            assert_eq!(why, None);
        }
    }

    #[test]
    fn format_comes_from_the_extension() {
        let of = |s: &str| Format::of(Path::new(s));
        assert_eq!(of("a/1crn.pdb"), Ok((Format::Pdb, false)));
        assert_eq!(of("1CRN.PDB.GZ"), Ok((Format::Pdb, true)));
        assert_eq!(of("x.cif.gz"), Ok((Format::Mmcif, true)));
        assert_eq!(of("x.mmcif"), Ok((Format::Mmcif, false)));
        assert_eq!(of("water.xyz"), Ok((Format::Xyz, false)));
        assert!(of("x.gro").unwrap_err().contains("unknown particle format"));
        assert!(of("x.gz").is_err());
    }

    #[test]
    fn xyz_reads_the_first_frame() {
        let a = xyz(
            "3\nwater\nO 0 0 0\nH 0.757 0.586 0.0 extra columns\nh -0.757 0.586 0\n2\nnext frame\n",
        )
        .unwrap();
        assert_eq!(a.len(), 3);
        assert_eq!(a.symbols, ["O", "H"]);
        assert_eq!(a.element, [0, 1, 1]);
        assert_eq!(a.position[1], [0.757, 0.586, 0.0]);
    }

    #[test]
    fn xyz_errors_name_the_line() {
        assert!(
            xyz("x\n")
                .unwrap_err()
                .starts_with("w.xyz:1: expected the atom count")
        );
        assert!(
            xyz("2\nc\nO 0 0 0\n")
                .unwrap_err()
                .starts_with("w.xyz:4: the header promises 2 atoms")
        );
        let e = xyz("2\nc\nO 0 0 0\nH 0 zero 0\n").unwrap_err();
        assert!(e.starts_with("w.xyz:4: y: cannot parse `zero`"), "{e}");
        assert!(
            xyz("1\nc\n12 0 0 0\n")
                .unwrap_err()
                .starts_with("w.xyz:3: expected an element symbol")
        );
        assert!(
            xyz("1\nc\nO 0 0\n")
                .unwrap_err()
                .contains("w.xyz:3: expected `element x y z`, z is missing")
        );
        assert!(
            xyz("1\nc\nO 0 nan 0\n")
                .unwrap_err()
                .contains("w.xyz:3: y must be finite")
        );
        assert!(
            xyz("1\nc\nO 0 1e300 0\n")
                .unwrap_err()
                .contains("w.xyz:3: y must be finite")
        );
        assert!(
            xyz("0\nempty\n")
                .unwrap_err()
                .contains("w.xyz: the file holds no atoms")
        );
        let bad_utf8 = parse(b"1\nc\nO 0 0 \xff\n", Format::Xyz, "w.xyz").unwrap_err();
        assert!(
            bad_utf8
                .to_string()
                .starts_with("w.xyz:3: the XYZ file is not UTF-8")
        );
    }
}
