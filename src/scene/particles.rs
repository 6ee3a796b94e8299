//! Particle and molecular files read as they are: PDB and mmCIF through `pdbtbx`, XYZ with a small
//! reader of our own, each optionally gzipped. The result is atoms (element, position); turning
//! them into spheres and materials is the scene builder's. Errors read `FILE:LINE: what`.
//!
//! Limits and conventions:
//! - Lines end with LF or CRLF; a lone CR (old Mac line endings) is refused with its line.
//! - A `.gz` file may inflate to at most [`MAX_INFLATED_BYTES`], and to no more text than the
//!   memory budget (`--max-memory`, the memory available, `ulimit -v`) allows for its atoms
//!   ([`inflate_limit`]).
//! - PDB: only `ATOM`/`HETATM`, `MODEL` and `TER` records are read ([`PdbRecords`]); every other
//!   record (headers, remarks, crystallographic records) is skipped unread, whatever it holds
//!   (but for a lone CR, refused anywhere in the file).
//!   Atom records are ASCII in fixed columns (a tab or a non-ASCII byte is refused with its
//!   column) and hold their coordinates (columns 31-54); a record shorter than 80 columns is
//!   blank-filled, as the format defines.
//! - mmCIF is ASCII (CIF 1.1): a non-ASCII byte in the `_atom_site` loop is refused with its line;
//!   elsewhere (a title, an author's name) it is read as `?`.
//! - Element symbols the tables of [`super::elements`] do not list (a dummy atom's `Zz`, or an
//!   element such as Mo) are drawn with the fallback radius and colour, and one warning per file
//!   names them with their counts.

use std::collections::{HashMap, HashSet};
use std::io::Read;
use std::ops::Range;
use std::path::Path;

use super::budget::{self, BYTES_PER_SPHERE, format_bytes};
use super::check;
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

/// Bytes held per atom while a file of each format is parsed (for PDB and mmCIF, `pdbtbx`'s
/// `Atom` with its name strings and the residue and chain structure around it; the text is
/// counted apart): the cost of reading, before the atoms become spheres. `pdbtbx` builds a
/// residue, and in mmCIF a chain, per distinct id, so the worst case is one atom each. Peak RSS
/// of `wavetrace info` (2026-12-25, AMD EPYC): PDB, 300,000 `ATOM` records, ten atoms per
/// residue, 145 MB (485 B an atom, text and spheres included); one atom per residue, 385 MB
/// (1,284 B); mmCIF, 100,000 rows, one atom per residue 192 MB (1,922 B), one per chain
/// 240 MB (2,400 B). (All were 400 B until then, and a CA-only trace under `ulimit -v` ended
/// in an allocation failure, exit 134, instead of the budget's refusal.) Since mmCIF's rows
/// reach pdbtbx as one chain and one residue ([`CIF_COLLAPSED`], later that day): 100,000 rows
/// one per chain 94 MB (939 B, the two copies of the text included), 1,000,000 rows 872 MB
/// (872 B). XYZ is our own reader: a symbol index and a position per atom.
pub const PDB_PARSED_BYTES_PER_ATOM: u64 = 1400;
pub const CIF_PARSED_BYTES_PER_ATOM: u64 = 1100;
pub const XYZ_PARSED_BYTES_PER_ATOM: u64 = 400;

/// The most text a `.gz` file of `format` may inflate to, and why when it is the memory budget:
/// the text whose atoms the loader's estimate would have refused had the gzip trailer told the
/// truth (each [`Format::bytes_per_atom`] bytes of text may be an atom that costs
/// [`Format::parsed_bytes_per_atom`] to read and [`BYTES_PER_SPHERE`] to render, beside the text
/// itself),
/// and never more than [`MAX_INFLATED_BYTES`]. `max_memory` is `--max-memory`.
pub fn inflate_limit(format: Format, max_memory: Option<u64>) -> (u64, Option<String>) {
    let per_atom = format.bytes_per_atom();
    let parsed = format.parsed_bytes_per_atom();
    if let Some((limit, which)) = budget::budget(max_memory) {
        let copies = format.text_copies();
        let text = limit as u128 * per_atom as u128
            / (copies * per_atom + parsed + BYTES_PER_SPHERE) as u128;
        if text < MAX_INFLATED_BYTES as u128 {
            let why = format!(
                "the most text that fits the memory budget ({which}; each {per_atom} B of {} \
                 text may be an atom that needs {} B to read and render)",
                format.name(),
                (copies - 1) * per_atom + parsed + BYTES_PER_SPHERE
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

    /// How many copies of a file's text are held while it is parsed: an mmCIF file's and the
    /// collapsed copy pdbtbx reads ([`CIF_COLLAPSED`]).
    pub fn text_copies(self) -> u64 {
        match self {
            Format::Mmcif => 2,
            Format::Pdb | Format::Xyz => 1,
        }
    }

    /// Bytes held per atom while a file of this format is parsed (see
    /// [`PDB_PARSED_BYTES_PER_ATOM`]).
    pub fn parsed_bytes_per_atom(self) -> u64 {
        match self {
            Format::Pdb => PDB_PARSED_BYTES_PER_ATOM,
            Format::Mmcif => CIF_PARSED_BYTES_PER_ATOM,
            Format::Xyz => XYZ_PARSED_BYTES_PER_ATOM,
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
                // A finite number beyond f32's range (`1e39`) is said so, briefly (`{}` wrote
                // 1e300 with all its 301 digits).
                let why = if p[k].is_finite() {
                    "is beyond f32's range (3.4e38)"
                } else {
                    "must be finite"
                };
                return Err(Located::at(
                    line,
                    format!("{axis} = {} {why}", super::check::shown(p[k])),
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

/// The radius of the spheres of element `symbol`: `base` (its `radii` entry, checked with
/// [`check::radius`] as it was read, or Bondi's) times `radius_scale`, held to the limits every
/// sphere radius has ([`check::radius`]: positive, and at most [`check::MAX_RADIUS`], since the
/// kernels square it in f32). The scene builder calls this for each element of a file.
pub fn sphere_radius(
    symbol: &str,
    base: f32,
    radius_scale: f32,
) -> std::result::Result<f32, String> {
    let r = base as f64 * radius_scale as f64;
    let (b, k) = (check::shown(base as f64), check::shown(radius_scale as f64));
    // check::radius's own message would name only the product.
    if r > check::MAX_RADIUS {
        return Err(format!(
            "the radius of {symbol} ({b} × radius_scale {k} = {r:.3e}) is too large: the tracer \
             squares radii in f32, so keep them at or below {:e}",
            check::MAX_RADIUS
        ));
    }
    check::radius(
        &format!("the radius of {symbol} ({b} × radius_scale {k})"),
        r,
    )
}

/// Checks that every atom's sphere (its centre ± `radius[element]`) lies within
/// [`check::MAX_COORDINATE`] of the origin on each axis, as [`check::sphere_bounds`] does for
/// inline spheres: the readers check only that the centres are finite in f32. The scene builder
/// calls it once the radii are known, for every atom of the file (dropped hydrogens too).
pub fn check_bounds(atoms: &Atoms, radius: &[f32]) -> std::result::Result<(), String> {
    let mut extent = vec![[0f64; 3]; atoms.symbols.len()];
    for (p, &e) in atoms.position.iter().zip(&atoms.element) {
        for k in 0..3 {
            let e = &mut extent[e as usize][k];
            *e = e.max((p[k] as f64).abs());
        }
    }
    for (e, ext) in extent.iter().enumerate() {
        let field = format!("the {} atoms", atoms.symbols[e]);
        check::sphere_bounds(&field, *ext, radius[e] as f64)?;
    }
    Ok(())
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
/// warning naming them goes to stderr. A `.gz` file inflates within `max_memory`
/// (`--max-memory`) and the memory available ([`inflate_limit`]).
pub fn load(path: &Path, max_memory: Option<u64>) -> Result<Atoms> {
    let (format, gz) = Format::of(path).map_err(Error::input)?;
    let raw = super::read_input_file(path, "particle file")?;
    let name = path.display().to_string();
    let bytes = if gz {
        let (limit, why) = inflate_limit(format, max_memory);
        inflate(&raw, &name, limit, why.as_deref())?
    } else {
        raw
    };
    let atoms = parse(&bytes, format, &name)?;
    if let Some(w) = atoms.unknown_elements_warning(&name) {
        errln!("warning: {w}");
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
    // A UTF-8 byte-order mark, which some Windows editors write, is not part of the first line
    // (as in scene files and sphere lists): before it was dropped, a PDB file's first record
    // was skipped unsaid as an unknown record type, and an XYZ count read as `\u{feff}1`.
    let bytes = bytes.strip_prefix("\u{feff}".as_bytes()).unwrap_or(bytes);
    check_line_ends(bytes).map_err(located)?;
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

/// Refuses a carriage return that does not end a line (CRLF): a file with old Mac line endings
/// (CR alone) would otherwise be read as one long line, and its atoms silently lost or misread.
fn check_line_ends(bytes: &[u8]) -> std::result::Result<(), Located> {
    let mut line = 1;
    let mut start = 0;
    for (i, &b) in bytes.iter().enumerate() {
        match b {
            b'\n' => {
                line += 1;
                start = i + 1;
            }
            b'\r' if bytes.get(i + 1) != Some(&b'\n') => {
                return Err(Located::at(
                    line,
                    format!(
                        "a carriage return (CR) at column {} does not end the line: lines must \
                         end with LF or CRLF (convert a file with old Mac line endings)",
                        // In characters, as the scene file's messages count them.
                        String::from_utf8_lossy(&bytes[start..i]).chars().count() + 1
                    ),
                ));
            }
            _ => {}
        }
    }
    Ok(())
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
/// its models). A PDB file reaches it through [`PdbRecords`], an mmCIF file through
/// [`AsciiOnly`] after [`check_cif_atom_site`]. Its breaking errors come back with their line; a
/// panic inside it (malformed input it does not expect) becomes an error too, never a crash.
///
/// The element of each atom is the file's, as those two read it: pdbtbx knows only the 118
/// elements and replaces any other symbol (a dummy atom's `Zz`) with a guess from the atom name
/// (`C1` becomes carbon), where the tracer keeps the symbol and draws it with the fallbacks.
fn parse_pdbtbx(bytes: &[u8], format: Format) -> std::result::Result<Atoms, Located> {
    let CifChecked {
        unknown: cif_unknown,
        text: cif_text,
    } = match format {
        Format::Mmcif => check_cif_atom_site(bytes)?,
        _ => CifChecked {
            unknown: HashMap::new(),
            text: None,
        },
    };
    quiet_pdbtbx_panics();
    let mut records = PdbRecords::new(bytes);
    let mut ascii = AsciiOnly(cif_text.as_deref().unwrap_or(bytes));
    let mut read = || {
        let mut options = pdbtbx::ReadOptions::new();
        options
            .set_format(match format {
                Format::Mmcif => pdbtbx::Format::Mmcif,
                _ => pdbtbx::Format::Pdb,
            })
            .set_level(pdbtbx::StrictnessLevel::Loose)
            .set_only_first_model(true);
        match format {
            Format::Mmcif => options.read_raw(std::io::BufReader::new(&mut ascii)),
            _ => options.read_raw(std::io::BufReader::new(&mut records)),
        }
    };
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(&mut read));
    // A record refused on the way in: pdbtbx saw a read error there and stopped.
    if let Some(e) = records.error.take() {
        return Err(e);
    }
    let result = result.map_err(|payload| {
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
                Some(e) => pdb_error(e, bytes),
                None => Located {
                    line: None,
                    message: "the PDB/mmCIF reader rejected the file".into(),
                },
            });
        }
    };
    let mut atoms = Atoms::default();
    atoms.position.reserve(pdb.atom_count());
    // pdbtbx copies a residue's atoms that have no alternate location into each of its
    // conformers, and `atoms()` yields every copy: each record is taken once, by its serial
    // number (for PDB rewritten to count the records, see `PdbRecords`; for mmCIF
    // `_atom_site.id`, one per row).
    let pdb_records = if format == Format::Pdb {
        records.element.len()
    } else {
        0
    };
    let mut seen_record = vec![false; pdb_records];
    let mut seen_id = HashSet::new();
    for atom in pdb.atoms() {
        let serial = atom.serial_number();
        let first = if format == Format::Pdb {
            // (A serial beyond the records is refused by the lookup below.)
            seen_record
                .get_mut(serial.wrapping_sub(1))
                .is_none_or(|seen| !std::mem::replace(seen, true))
        } else {
            seen_id.insert(serial)
        };
        if !first {
            continue;
        }
        let symbol = if format == Format::Pdb {
            // Serial numbers were rewritten to count the records from 1 (see `PdbRecords`).
            let e = records
                .element
                .get(serial.wrapping_sub(1))
                .ok_or_else(|| Located {
                    line: None,
                    message: format!(
                        "the PDB reader numbered an atom {serial}, beyond the {} records read",
                        records.element.len()
                    ),
                })?;
            records.symbols[*e as usize].clone()
        } else if let Some(s) = cif_unknown.get(&serial) {
            s.clone()
        } else {
            match atom.element() {
                Some(e) => symbol_case(e.symbol()).unwrap_or_default(),
                // No element at all (`check_cif_atom_site` makes this rare): the first letter of
                // the atom name, the PDB convention for the organic elements.
                None => atom
                    .name()
                    .chars()
                    .find(|c| c.is_ascii_alphabetic())
                    .and_then(|c| symbol_case(&c.to_string()))
                    .ok_or_else(|| Located {
                        line: None,
                        message: format!(
                            "atom {serial} (`{}`) has no element and its name gives none",
                            atom.name()
                        ),
                    })?,
            }
        };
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

/// The text of a PDB file as `pdbtbx` is given it, a line at a time: `ATOM`/`HETATM` records
/// checked and normalised ([`atom_record`]), `MODEL` records (the end of the first model) as
/// `MODEL n`, `TER` records (chain breaks), and an empty line for every other record. pdbtbx
/// slices the fixed columns of the records it knows without checking their length or encoding,
/// so a short `CRYST1`, `SCALE1` or `SSBOND`, or a `REMARK` with a non-ASCII byte, would stop
/// the file with a message about byte offsets; the tracer needs none of them. Line numbers stay
/// the file's. A record refused is kept in `error`, and pdbtbx sees a read error there.
///
/// The element of each atom record is decided here ([`atom_record`]) and kept in `element` (an
/// index into `symbols`), and the record's serial number is rewritten to its place among the
/// atom records (1, 2, …, modulo 100000, which pdbtbx counts on past 99999 as it does for the
/// files of large systems), so that each atom pdbtbx returns names its record. The tracer does
/// not use serial numbers otherwise (and hexadecimal or hybrid-36 ones are read so too).
struct PdbRecords<'a> {
    rest: &'a [u8],
    line: usize,
    models: usize,
    out: Vec<u8>,
    at: usize,
    error: Option<Located>,
    element: Vec<u16>,
    symbols: Vec<String>,
}

impl<'a> PdbRecords<'a> {
    fn new(bytes: &'a [u8]) -> PdbRecords<'a> {
        PdbRecords {
            rest: bytes,
            line: 0,
            models: 0,
            out: Vec::with_capacity(82),
            at: 0,
            error: None,
            element: Vec::new(),
            symbols: Vec::new(),
        }
    }

    /// The next line of the file, rewritten into `out`.
    fn next_line(&mut self) -> std::result::Result<(), Located> {
        let (line, rest) = match self.rest.iter().position(|&b| b == b'\n') {
            Some(i) => (&self.rest[..i], &self.rest[i + 1..]),
            None => (self.rest, &self.rest[self.rest.len()..]),
        };
        self.rest = rest;
        self.line += 1;
        self.out.clear();
        self.at = 0;
        let line = line.strip_suffix(b"\r").unwrap_or(line);
        let name = &line[..line.len().min(6)];
        let name_is = |record: &[u8]| name.trim_ascii_end() == record;
        if name == b"ATOM  " || name == b"HETATM" {
            let serial = (self.element.len() + 1) % 100_000;
            let symbol =
                atom_record(line, serial, &mut self.out).map_err(|e| Located::at(self.line, e))?;
            let index = match self.symbols.iter().position(|s| *s == symbol) {
                Some(i) => i,
                None => {
                    self.symbols.push(symbol);
                    self.symbols.len() - 1
                }
            };
            self.element.push(index as u16);
        } else if line.starts_with(b"ATOM") && line.get(4).is_none_or(|b| b.is_ascii_whitespace()) {
            // `ATOM` not followed by two spaces: short, or in columns other than the format's.
            return Err(Located::at(
                self.line,
                if line.len() < 6 {
                    short_atom_record("ATOM", line.len())
                } else {
                    format!(
                        "`{}` is not a record name: an ATOM record starts with `ATOM` and two \
                         spaces (PDB records are fixed columns padded with spaces)",
                        String::from_utf8_lossy(name).escape_debug()
                    )
                },
            ));
        } else if name_is(b"MODEL") {
            self.models += 1;
            self.out
                .extend_from_slice(format!("MODEL     {:>4}", self.models).as_bytes());
        } else if name_is(b"TER") {
            self.out.extend_from_slice(b"TER");
        }
        self.out.push(b'\n');
        Ok(())
    }
}

impl Read for PdbRecords<'_> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        while self.at == self.out.len() {
            if self.rest.is_empty() || self.error.is_some() {
                return Ok(0);
            }
            if let Err(e) = self.next_line() {
                self.error = Some(e);
                return Err(std::io::Error::other("a PDB record was refused"));
            }
        }
        let n = buf.len().min(self.out.len() - self.at);
        buf[..n].copy_from_slice(&self.out[self.at..self.at + n]);
        self.at += n;
        Ok(n)
    }
}

fn short_atom_record(record: &str, len: usize) -> String {
    format!("{record} record is {len} columns long; its coordinates need columns 31-54")
}

/// A numeric field of an atom record that pdbtbx parses (and refuses the file over) but the
/// tracer does not use: its name, columns (0-based, end exclusive), whether it must be an integer
/// (and whether unsigned), and what a blank one becomes.
struct Field {
    name: &'static str,
    columns: Range<usize>,
    kind: Kind,
    blank: &'static str,
}

#[derive(Clone, Copy)]
enum Kind {
    Unsigned,
    Integer,
    Real,
}

impl Kind {
    /// Whether `text` (trimmed) parses as pdbtbx parses the field.
    fn parses(self, text: &str) -> bool {
        match self {
            Kind::Unsigned => text.parse::<usize>().is_ok(),
            Kind::Integer => text.parse::<isize>().is_ok(),
            Kind::Real => text.parse::<f64>().is_ok_and(f64::is_finite),
        }
    }

    /// Whether pdbtbx takes `n` (as it computed it) for this kind: its `get_usize` and
    /// `get_isize` ask for an integral value within `usize`'s or `isize`'s range.
    fn holds(self, n: f64) -> bool {
        match self {
            Kind::Real => n.is_finite(),
            Kind::Integer => (isize::MIN as f64..isize::MAX as f64).contains(&n) && n.trunc() == n,
            Kind::Unsigned => (0.0..usize::MAX as f64).contains(&n) && n.trunc() == n,
        }
    }

    fn expected(self) -> &'static str {
        match self {
            Kind::Unsigned => "a non-negative integer",
            Kind::Integer => "an integer",
            Kind::Real => "a number",
        }
    }
}

const ATOM_FIELDS: [Field; 3] = [
    Field {
        name: "residue number",
        columns: 22..26,
        kind: Kind::Integer,
        blank: "0",
    },
    Field {
        name: "occupancy",
        columns: 54..60,
        kind: Kind::Real,
        blank: "1.00",
    },
    Field {
        name: "temperature factor",
        columns: 60..66,
        kind: Kind::Real,
        blank: "0.00",
    },
];

/// Checks an `ATOM`/`HETATM` record, writes it to `out` as pdbtbx reads it without fault (with
/// `serial` as its serial number), and returns its element symbol:
/// - ASCII only, without tabs or other control characters (the columns are fixed; pdbtbx slices
///   them by byte and panics inside a multi-byte character);
/// - at least 54 columns, with numbers for x, y and z (columns 31-54) within the f32 range;
/// - 80 columns: a shorter record is blank-filled, as the format defines (pdbtbx refuses a record
///   without columns 73-78 even when they would be blank), a longer one cut;
/// - the fields pdbtbx parses but the tracer does not use: a blank residue number, occupancy or
///   temperature factor gets a neutral value (0, 1.00, 0.00), and a blank residue name `UNK`; one
///   that is not a number is refused, since it usually means the columns are shifted. The charge
///   (columns 79-80, whose conventions vary) is blanked;
/// - the element is columns 77-78 (any one to two letters: `Zz` is kept, `D` is hydrogen); when
///   they are blank, it comes from the atom name's alignment ([`element_from_name`]: ` CA ` is a
///   C-alpha, carbon, `CA  ` calcium, `FE` iron, `HG21` hydrogen).
fn atom_record(
    line: &[u8],
    serial: usize,
    out: &mut Vec<u8>,
) -> std::result::Result<String, String> {
    let record = if line.starts_with(b"HETATM") {
        "HETATM"
    } else {
        "ATOM"
    };
    if let Some(c) = line.iter().position(|b| !(b' '..=b'~').contains(b)) {
        let b = line[c];
        let what = match b {
            b'\t' => "a tab".to_string(),
            0x80.. => format!("a non-ASCII byte (0x{b:02X})"),
            _ => format!("a control character (0x{b:02X})"),
        };
        return Err(format!(
            "{record} record: {what} at column {}: PDB records are ASCII, in fixed columns padded \
             with spaces",
            c + 1
        ));
    }
    if line.len() < 54 {
        return Err(short_atom_record(record, line.len()));
    }
    let mut rec = [b' '; 80];
    let n = line.len().min(80);
    rec[..n].copy_from_slice(&line[..n]);
    // ASCII throughout, so every column range is text.
    fn text(rec: &[u8; 80], columns: Range<usize>) -> &str {
        std::str::from_utf8(&rec[columns])
            .unwrap_or_default()
            .trim()
    }
    for (k, axis) in ["x", "y", "z"].iter().enumerate() {
        let columns = 30 + 8 * k..38 + 8 * k;
        let t = text(&rec, columns.clone());
        let (from, to) = (columns.start + 1, columns.end);
        if !Kind::Real.parses(t) {
            return Err(format!(
                "{record} record: {axis} (columns {from}-{to}) is not a number: `{t}`"
            ));
        }
        if !t.parse::<f32>().is_ok_and(f32::is_finite) {
            return Err(format!(
                "{record} record: {axis} (columns {from}-{to}) is beyond the f32 range: `{t}`"
            ));
        }
    }
    for f in &ATOM_FIELDS {
        let t = text(&rec, f.columns.clone());
        if t.is_empty() {
            let width = f.columns.len();
            rec[f.columns.clone()].copy_from_slice(format!("{:>width$}", f.blank).as_bytes());
        } else if !f.kind.parses(t) {
            return Err(format!(
                "{record} record: the {} (columns {}-{}) is not {}: `{t}`",
                f.name,
                f.columns.start + 1,
                f.columns.end,
                f.kind.expected()
            ));
        }
    }
    if text(&rec, 17..20).is_empty() {
        rec[17..20].copy_from_slice(b"UNK");
    }
    rec[78..80].copy_from_slice(b"  ");
    rec[6..11].copy_from_slice(format!("{serial:>5}").as_bytes());
    let column = text(&rec, 76..78);
    let symbol = if !column.is_empty() {
        symbol_case(column).ok_or_else(|| {
            format!(
                "{record} record: the element (columns 77-78) is not an element symbol: \
                 `{column}`"
            )
        })?
    } else {
        element_from_name(&rec[12..16]).ok_or_else(|| {
            format!(
                "{record} record: no element (columns 77-78), and the atom name (columns 13-16) \
                 `{}` gives none",
                text(&rec, 12..16)
            )
        })?
    };
    out.extend_from_slice(&rec);
    Ok(symbol)
}

/// The element of a PDB atom record without one (columns 77-78 blank), from its atom name
/// (columns 13-16, `name`), by the format's alignment rule: a name whose column 13 is blank or a
/// digit holds a one-letter element in column 14 (` CA ` is a C-alpha, carbon; `1HB ` a
/// hydrogen); one that starts in column 13 is a two-letter element (`FE`, `CL1 `, a left-aligned
/// `CA  ` calcium), unless it is a four-character hydrogen name (`HG21`, `HO5'`), which
/// starts in column 13 too. Else the name's first letter; `None` when it has none.
fn element_from_name(name: &[u8]) -> Option<String> {
    let known = |s: &str| elements::canonical_symbol(s);
    fn letters(b: &[u8]) -> Option<&str> {
        std::str::from_utf8(b).ok().map(str::trim)
    }
    // A letter that names no element (a dummy `X1`) is kept, drawn with the fallbacks.
    let first_letter = || {
        let c = name.iter().find(|b| b.is_ascii_alphabetic())?;
        symbol_case(&(*c as char).to_string())
    };
    if !name[0].is_ascii_alphabetic() {
        return first_letter();
    }
    let whole = letters(name)?;
    if let Some(e) = known(whole).filter(|_| whole.len() <= 2) {
        return Some(e);
    }
    if name[0].eq_ignore_ascii_case(&b'H') {
        return Some("H".into());
    }
    letters(&name[..2]).and_then(known).or_else(first_letter)
}

/// An mmCIF file's bytes as `pdbtbx` is given them: every non-ASCII byte read as `?`. CIF 1.1 is
/// ASCII, and pdbtbx slices its tokens by byte, panicking inside a multi-byte character (and
/// refuses non-UTF-8 text without saying where); [`check_cif_atom_site`] has refused any in the
/// atoms, so only text the tracer does not read (a title, an author's name) is changed.
struct AsciiOnly<'a>(&'a [u8]);

impl Read for AsciiOnly<'_> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = buf.len().min(self.0.len());
        for (o, &b) in buf[..n].iter_mut().zip(&self.0[..n]) {
            *o = if b.is_ascii() { b } else { b'?' };
        }
        self.0 = &self.0[n..];
        Ok(n)
    }
}

/// What [`check_cif_atom_site`] found: the element symbols pdbtbx does not know, by atom id, and
/// the copy of the text pdbtbx is given ([`CIF_COLLAPSED`], [`CIF_TAGS`]; `None` when it would
/// equal the file).
struct CifChecked {
    unknown: HashMap<usize, String>,
    text: Option<Vec<u8>>,
}

/// The `_atom_site` columns whose values are replaced in the copy of the file pdbtbx reads, and
/// what by: one chain, one residue, one conformer for every atom. The tracer keeps each atom
/// once by its id ([`parse_pdbtbx`]) and reads none of that structure, and pdbtbx builds it in
/// quadratic time: each atom's chain is looked up among all chains before it (from the first),
/// and each new residue among all of its chain's residues. Measured 2026-12-25 (AMD EPYC,
/// `wavetrace info`, one atom per chain or per residue, load times): 20,000 and 50,000 chains
/// 0.92 and 7.3 s, 20,000 and 50,000 residues in one chain 0.27 and 1.4 s, so that 1,000,000
/// waters in one chain would have taken about ten minutes; collapsed, 50,000 atoms load in
/// 0.19 s and 1,000,000 in 4.0 s, however they are grouped. (The alternate location is
/// collapsed too: pdbtbx copies the atoms of a residue that have none into each of its
/// conformers, which in one residue would copy every atom of the file.) The atoms come out in
/// the order of their rows.
const CIF_COLLAPSED: [(&str, &str); 8] = [
    ("label_asym_id", "A"),
    ("auth_asym_id", "A"),
    ("label_seq_id", "1"),
    ("auth_seq_id", "1"),
    ("label_comp_id", "X"),
    ("auth_comp_id", "X"),
    ("label_alt_id", "."),
    ("pdbx_PDB_ins_code", "?"),
];

/// The `_atom_site` columns pdbtbx needs (it ignores a loop without `group_PDB`, and refuses one
/// without any of the others).
const CIF_REQUIRED: [&str; 10] = [
    "group_PDB",
    "id",
    "type_symbol",
    "label_atom_id",
    "label_comp_id",
    "label_asym_id",
    "label_seq_id",
    "Cartn_x",
    "Cartn_y",
    "Cartn_z",
];

/// The `_atom_site` tags the tracer or pdbtbx reads, as pdbtbx spells them. CIF tags are
/// case-insensitive, but pdbtbx matches them as written (`_ATOM_SITE.CARTN_X` is no column of
/// its, and a loop without `_atom_site.group_PDB` so spelt is no atom loop to it: such a file
/// had given "No Atoms"). The checker reads a tag in any case, and the copy pdbtbx reads has
/// it as spelt here ([`CifChecked::text`]); a tag not listed is left as written (neither reads
/// it).
const CIF_TAGS: [&str; 18] = [
    "_atom_site.group_PDB",
    "_atom_site.id",
    "_atom_site.type_symbol",
    "_atom_site.label_atom_id",
    "_atom_site.label_alt_id",
    "_atom_site.label_comp_id",
    "_atom_site.auth_comp_id",
    "_atom_site.label_asym_id",
    "_atom_site.auth_asym_id",
    "_atom_site.label_seq_id",
    "_atom_site.auth_seq_id",
    "_atom_site.pdbx_PDB_ins_code",
    "_atom_site.Cartn_x",
    "_atom_site.Cartn_y",
    "_atom_site.Cartn_z",
    "_atom_site.occupancy",
    "_atom_site.B_iso_or_equiv",
    "_atom_site.pdbx_PDB_model_num",
];

/// Whether `name` (a tag without its `_`) is an `_atom_site` tag, in any case (not
/// `_atom_site_anisotrop.…`, say).
fn is_atom_site_name(name: &[u8]) -> bool {
    let prefix = b"atom_site.";
    name.len() > prefix.len() && name[..prefix.len()].eq_ignore_ascii_case(prefix)
}

/// What a CIF value is, as pdbtbx's lexer reads it.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum CifValueKind {
    /// `?`.
    Unknown,
    /// `.` where no number starts with it.
    Inapplicable,
    /// A word up to whitespace: a number or text.
    Plain,
    /// `'…'` or `"…"`, closed by the next such quote wherever it stands (pdbtbx does not ask
    /// for whitespace after it, as CIF 1.1 does).
    Quoted,
    /// `;…;`: from a `;` to the next `;` that begins a line.
    TextField,
}

/// One value of a CIF file.
#[derive(Clone, Copy, Debug)]
struct CifValue<'a> {
    kind: CifValueKind,
    /// The value, without its quotes or semicolons.
    text: &'a [u8],
    /// Its bytes in the file, quotes included.
    start: usize,
    end: usize,
    /// The line it starts on (1-based).
    line: usize,
}

/// A CIF file read as pdbtbx 0.12's lexer reads it (`read/mmcif/lexer.rs`), so that the checker
/// sees every loop pdbtbx sees, with the same values in the same columns. A line-by-line reading
/// could not: pdbtbx takes `loop_` anywhere a data item may start, tags and values anywhere on a
/// line, and a text field opened after other words. The bytes are read as pdbtbx receives them
/// through [`AsciiOnly`], each non-ASCII byte as `?`. Whitespace is space, tab, LF and CR (a word
/// also ends at a form feed); a comment runs from a `#` where a token would start to the end of
/// its line; the reserved words (`data_`, `global_`, `loop_`, `save_`, `stop_`) are matched as
/// prefixes in any case, so `loop_x` is `loop_` and then `x`.
struct CifLexer<'a> {
    s: &'a [u8],
    i: usize,
    line: usize,
    /// The line and offset of the first value that starts with `.`, is no number, and has more
    /// after the `.` (`.x`, `..`): pdbtbx reads it as `.` and then the rest, and for each `.` of
    /// a run it scans the rest of the run, so that a long one takes quadratic time.
    split_dot: Option<(usize, usize)>,
}

impl<'a> CifLexer<'a> {
    fn bytes(&self) -> &'a [u8] {
        self.s
    }

    fn at_end(&self) -> bool {
        self.i >= self.s.len()
    }

    fn next_byte(&self) -> Option<u8> {
        self.bytes().get(self.i).copied()
    }

    /// Skips whitespace and comments.
    fn skip(&mut self) {
        let b = self.bytes();
        while let Some(&c) = b.get(self.i) {
            match c {
                b'\n' => {
                    self.line += 1;
                    self.i += 1;
                }
                b' ' | b'\t' | b'\r' => self.i += 1,
                b'#' => {
                    while self.i < b.len() && !matches!(b[self.i], b'\n' | b'\r') {
                        self.i += 1;
                    }
                }
                _ => return,
            }
        }
    }

    /// Whether the text at the position starts with `word`, in any case.
    fn starts_with(&self, word: &str) -> bool {
        let rest = &self.bytes()[self.i..];
        rest.len() >= word.len() && rest[..word.len()].eq_ignore_ascii_case(word.as_bytes())
    }

    fn reserved(&self) -> bool {
        ["data_", "global_", "loop_", "save_", "stop_"]
            .iter()
            .any(|w| self.starts_with(w))
    }

    /// The word at the position, up to whitespace (pdbtbx's `parse_identifier`).
    fn word(&mut self) -> &'a [u8] {
        let b = self.bytes();
        let start = self.i;
        while self.i < b.len() && !b[self.i].is_ascii_whitespace() {
            self.i += 1;
        }
        &self.s[start..self.i]
    }

    /// The next value, or `None` where pdbtbx's `parse_value` fails: at the end, a reserved
    /// word, a tag, a character no value starts with, or an unclosed quote or text field (on
    /// which pdbtbx then refuses the file).
    fn value(&mut self) -> Option<CifValue<'a>> {
        use CifValueKind::*;
        self.skip();
        if self.at_end() || self.reserved() {
            return None;
        }
        let b = self.bytes();
        let (start, line) = (self.i, self.line);
        let (kind, text) = match b[start] {
            // A number starts with `.` only if a digit follows: the test is made first, as
            // each `.` of a run of them would scan the rest of the run.
            b'.' if b.get(start + 1).is_some_and(u8::is_ascii_digit)
                && pdbtbx_number(self.word()).is_some() =>
            {
                (Plain, &self.s[start..self.i])
            }
            b'.' => {
                if b.get(start + 1).is_some_and(|c| !c.is_ascii_whitespace()) {
                    self.split_dot.get_or_insert((line, start));
                }
                self.i = start + 1;
                (Inapplicable, &self.s[start..start + 1])
            }
            // `AsciiOnly` gives pdbtbx a `?` for each non-ASCII byte.
            c if c == b'?' || !c.is_ascii() => {
                self.i = start + 1;
                (Unknown, &self.s[start..start + 1])
            }
            q @ (b'\'' | b'"') => {
                let len = b[start + 1..]
                    .iter()
                    .position(|&c| matches!(c, b'\n' | b'\r') || c == q)?;
                if b[start + 1 + len] != q {
                    return None;
                }
                self.i = start + len + 2;
                (Quoted, &self.s[start + 1..start + 1 + len])
            }
            b';' => {
                let (mut j, mut eol, mut lines) = (start + 1, false, 0);
                loop {
                    let c = *b.get(j)?;
                    if eol && c == b';' {
                        break;
                    }
                    eol = matches!(c, b'\n' | b'\r');
                    lines += usize::from(c == b'\n');
                    j += 1;
                }
                self.line += lines;
                self.i = j + 1;
                (TextField, &self.s[start + 1..j])
            }
            c if c.is_ascii_graphic()
                && !matches!(c, b'#' | b'$' | b'\'' | b'"' | b'_' | b'[' | b']' | b';') =>
            {
                (Plain, self.word())
            }
            _ => return None,
        };
        Some(CifValue {
            kind,
            text,
            start,
            end: self.i,
            line,
        })
    }
}

/// The number pdbtbx makes of `word` (its `parse_numeric`, for a word [`pdbtbx_number`] takes
/// without an uncertainty), and whether that is the number written. pdbtbx forms the integer
/// part and the exponent in `u32`, which wraps in a release build: `4294967297` is read as 1, and
/// `4294967296.5` as 0.5. The fraction is a sum of `digit / 10^k` and the exponent a multiply by
/// `10^e`, so `0.07e2` is 7.000000000000001, which is no integer to it.
fn pdbtbx_value(word: &[u8]) -> Option<(f64, bool)> {
    if pdbtbx_number(word) != Some(false) {
        return None;
    }
    let (sign, digits) = match word.first() {
        Some(b'-') => (-1.0, &word[1..]),
        Some(b'+') => (1.0, &word[1..]),
        _ => (1.0, word),
    };
    let mut exact = true;
    let mut whole = 0u32;
    let mut i = 0;
    while let Some(d) = digits.get(i).filter(|d| d.is_ascii_digit()) {
        let next = whole
            .checked_mul(10)
            .and_then(|w| w.checked_add(u32::from(d - b'0')));
        exact &= next.is_some();
        whole = whole.wrapping_mul(10).wrapping_add(u32::from(d - b'0'));
        i += 1;
    }
    let mut fraction = 0.0f64;
    if digits.get(i) == Some(&b'.') {
        i += 1;
        let mut power = 1.0f64;
        while let Some(d) = digits.get(i).filter(|d| d.is_ascii_digit()) {
            power *= 10.0;
            fraction += f64::from(d - b'0') / power;
            i += 1;
        }
    }
    let mut number = (f64::from(whole) + fraction) * sign;
    if matches!(digits.get(i), Some(b'e' | b'E')) {
        i += 1;
        let negative = digits.get(i) == Some(&b'-');
        i += usize::from(matches!(digits.get(i), Some(b'+' | b'-')));
        let mut e = 0u32;
        let mut any = false;
        while let Some(d) = digits.get(i).filter(|d| d.is_ascii_digit()) {
            let next = e
                .checked_mul(10)
                .and_then(|w| w.checked_add(u32::from(d - b'0')));
            exact &= next.is_some_and(|e| e <= i32::MAX as u32);
            e = e.wrapping_mul(10).wrapping_add(u32::from(d - b'0'));
            any = true;
            i += 1;
        }
        if any {
            let e = e as i32;
            number *= 10f64.powi(if negative { e.wrapping_neg() } else { e });
        }
    }
    Some((number, exact))
}

/// How pdbtbx reads `word` as a number (its `parse_numeric`): `None` if not a number, else
/// whether it carries an uncertainty (`1.5(2)`, which no coordinate may: pdbtbx refuses it
/// there). A number is an optional sign, digits with an optional fraction (digits on at least
/// one side of the point), an optional exponent (`e` or `E`, then an optional sign and digits),
/// an optional uncertainty (digits in parentheses), and nothing after.
fn pdbtbx_number(word: &[u8]) -> Option<bool> {
    let b = word;
    let mut i = usize::from(matches!(b.first(), Some(b'+' | b'-')));
    let digits = |i: &mut usize| {
        let from = *i;
        while b.get(*i).is_some_and(u8::is_ascii_digit) {
            *i += 1;
        }
        *i > from
    };
    let whole = digits(&mut i);
    let mut fraction = false;
    if b.get(i) == Some(&b'.') {
        i += 1;
        fraction = digits(&mut i);
    }
    if matches!(b.get(i), Some(b'e' | b'E')) {
        i += 1;
        if i == b.len() {
            return None;
        }
        i += usize::from(matches!(b[i], b'+' | b'-'));
        digits(&mut i);
    }
    let uncertain = b.get(i) == Some(&b'(');
    if uncertain {
        i += 1;
        digits(&mut i);
        if b.get(i) != Some(&b')') {
            return None;
        }
        i += 1;
    }
    ((whole || fraction) && i == b.len()).then_some(uncertain)
}

/// The `_atom_site` columns whose value pdbtbx needs in every row (it panics on `?` or `.`), and
/// the numeric ones it refuses the file over when they hold something else, with their kinds.
const CIF_NEEDS_VALUE: [&str; 4] = ["id", "type_symbol", "label_atom_id", "label_comp_id"];
const CIF_NUMERIC: [(&str, Kind); 10] = [
    ("id", Kind::Unsigned),
    ("Cartn_x", Kind::Real),
    ("Cartn_y", Kind::Real),
    ("Cartn_z", Kind::Real),
    ("label_seq_id", Kind::Integer),
    ("auth_seq_id", Kind::Integer),
    ("pdbx_PDB_model_num", Kind::Unsigned),
    ("occupancy", Kind::Real),
    ("B_iso_or_equiv", Kind::Real),
    ("pdbx_formal_charge", Kind::Integer),
];

/// Checks the `_atom_site` loop of an mmCIF file before `pdbtbx` reads it, which would otherwise
/// panic, or refuse the file without saying where, on a malformed one; this gives the line. The
/// file is read as pdbtbx reads it ([`CifLexer`]), so every loop pdbtbx takes for the atoms (any
/// loop with an `_atom_site` tag, in any case) is checked here. It must have the columns pdbtbx
/// needs ([`CIF_REQUIRED`]) and be ASCII; in every row `Cartn_x`, `Cartn_y` and `Cartn_z` must be
/// numbers, the columns of [`CIF_NEEDS_VALUE`] must not be `?` or `.` (nor the chain,
/// `auth_asym_id` or else `label_asym_id`), and the numeric columns of [`CIF_NUMERIC`] numbers of
/// their kind as pdbtbx computes them ([`pdbtbx_value`]), `group_PDB` ATOM or HETATM, no value
/// may hold a control character, and no two rows that pdbtbx reads (the first model's, see
/// `AtomSiteCheck::id_rows`) may share an `id`, in any of the atom loops (the category's key, by
/// which [`parse_pdbtbx`] takes each record once). The line named is the one holding the bad
/// value. Its tags are spelt in the copy pdbtbx reads as pdbtbx spells them ([`CIF_TAGS`]), and
/// its collapsed columns' values replaced ([`CIF_COLLAPSED`]); a value so replaced must stand
/// between whitespace, so that the replacement is one value too. A text field among its rows is
/// refused (the copy keeps the file's lines), and so is a `loop_` without tags anywhere (pdbtbx
/// panics on it), and a value anywhere that starts with `.` and is no number (pdbtbx splits it
/// into `.` and the rest, and scans the rest again for each `.` of a run). What pdbtbx itself
/// refuses outside the atom loop (an unclosed quote, a loop whose values do not fill its rows)
/// is left to it.
///
/// Returns the element symbol of each atom of the first model (by `_atom_site.id`, the
/// category's key) whose `type_symbol` pdbtbx does not know (it would guess one from the atom
/// name): one to three letters, such as a dummy atom's `Zz`, or `D` (hydrogen); any other is
/// refused.
fn check_cif_atom_site(bytes: &[u8]) -> std::result::Result<CifChecked, Located> {
    let mut checker = AtomSiteCheck {
        original: bytes,
        unknown: HashMap::new(),
        edits: Vec::new(),
        id_rows: HashMap::new(),
        first_model: None,
    };
    let mut lx = CifLexer {
        s: bytes,
        i: 0,
        line: 1,
        split_dot: None,
    };
    // pdbtbx's `parse_main`: one data block, its items and save frames. Where pdbtbx would
    // refuse the file (no `data_`, an item that is none, an unclosed frame), the check stops and
    // pdbtbx says so.
    lx.skip();
    if lx.starts_with("data_") {
        lx.i += "data_".len();
        lx.word();
        loop {
            lx.skip();
            if lx.at_end() {
                break;
            }
            if lx.starts_with("save_") {
                lx.i += "save_".len();
                lx.word();
                while checker.data_item(&mut lx)? {}
                lx.skip();
                if !lx.starts_with("save_") {
                    break;
                }
                lx.i += "save_".len();
            } else if !checker.data_item(&mut lx)? {
                break;
            }
        }
    }
    if let Some((line, start)) = lx.split_dot {
        lx.i = start;
        let word = String::from_utf8_lossy(lx.word());
        let shown: String = word.chars().take(20).collect();
        let more = if shown.len() < word.len() { "…" } else { "" };
        return Err(Located::at(
            line,
            format!(
                "`{shown}{more}`: a value that starts with `.` and is no number, which the mmCIF \
                 reader splits into `.` and `{}{more}`: quote it",
                &shown[1..]
            ),
        ));
    }
    let AtomSiteCheck { unknown, edits, .. } = checker;
    let text = (!edits.is_empty()).then(|| edited_text(bytes, &edits));
    Ok(CifChecked { unknown, text })
}

/// The state of [`check_cif_atom_site`]: what it found and what the copy will change.
struct AtomSiteCheck<'a> {
    /// The file as given, for the messages about its non-ASCII bytes.
    original: &'a [u8],
    unknown: HashMap<usize, String>,
    /// Byte ranges of the text to replace, in increasing order, each with its replacement.
    edits: Vec<(usize, usize, &'static str)>,
    /// The line of each id of the rows pdbtbx reads (those of the first model), for a repeat's
    /// message, over all the atom loops (pdbtbx reads each): the id is the category's key, by
    /// which `parse_pdbtbx` takes each record once, so a repeated one would drop an atom unsaid.
    /// (Rows of later models are not read, so a file whose ids restart in each model is read.)
    id_rows: HashMap<usize, usize>,
    /// The model of the first atom loop's first row, with which every atom loop must start.
    first_model: Option<usize>,
}

impl AtomSiteCheck<'_> {
    /// One data item (a loop, or a tag and its value) as pdbtbx's `parse_data_item` reads it,
    /// checking an atom loop; `false` where there is none (pdbtbx refuses the file, or a frame
    /// ends).
    fn data_item(&mut self, lx: &mut CifLexer) -> std::result::Result<bool, Located> {
        lx.skip();
        if lx.starts_with("loop_") {
            let loop_line = lx.line;
            lx.i += "loop_".len();
            lx.skip();
            let mut tags = Vec::new();
            while lx.next_byte() == Some(b'_') {
                let (start, line) = (lx.i, lx.line);
                lx.i += 1;
                tags.push((lx.word(), start, line));
                lx.skip();
            }
            if tags.is_empty() {
                // pdbtbx divides the values among no columns, and panics.
                return Err(Located::at(
                    loop_line,
                    "a `loop_` without tags, which the mmCIF reader does not take",
                ));
            }
            if tags.iter().any(|(name, ..)| is_atom_site_name(name)) {
                self.atom_loop(lx, loop_line, &tags)?;
                return Ok(true);
            }
            let mut values = 0usize;
            while lx.value().is_some() {
                values += 1;
            }
            return Ok(values.is_multiple_of(tags.len()));
        }
        if lx.next_byte() == Some(b'_') {
            lx.i += 1;
            lx.word();
            return Ok(lx.value().is_some());
        }
        Ok(false)
    }

    /// Refuses a token of the atom loop (bytes `start..end`) that holds a non-ASCII byte.
    fn ascii_only(
        &self,
        start: usize,
        end: usize,
        line: usize,
    ) -> std::result::Result<(), Located> {
        match self.original[start..end].iter().position(|b| !b.is_ascii()) {
            None => Ok(()),
            Some(k) => Err(Located::at(line, non_ascii_cif(self.original, start + k))),
        }
    }

    /// Checks the values of an `_atom_site` loop whose tags are `tags` (each a name without its
    /// `_`, its byte offset and line), and records the copy's edits.
    fn atom_loop(
        &mut self,
        lx: &mut CifLexer,
        loop_line: usize,
        tags: &[(&[u8], usize, usize)],
    ) -> std::result::Result<(), Located> {
        // Each column's name: after `_atom_site.` as pdbtbx spells it (`CIF_TAGS`), or the
        // whole tag for another category's (which no list below names).
        let mut columns = Vec::with_capacity(tags.len());
        for &(name, start, line) in tags {
            self.ascii_only(start, start + 1 + name.len(), line)?;
            // ASCII, as just checked.
            let written = String::from_utf8_lossy(&lx.s[start..start + 1 + name.len()]);
            if !is_atom_site_name(&written.as_bytes()[1..]) {
                columns.push(written.into_owned());
                continue;
            }
            let spelt = match CIF_TAGS.iter().find(|t| t.eq_ignore_ascii_case(&written)) {
                Some(&spelt) => {
                    if spelt != written {
                        self.edits.push((start, start + written.len(), spelt));
                    }
                    spelt
                }
                None => &written,
            };
            columns.push(spelt["_atom_site.".len()..].to_string());
        }
        let column = |c: &str| columns.iter().position(|n| n == c);
        if let Some(missing) = CIF_REQUIRED.iter().find(|c| column(c).is_none()) {
            return Err(Located::at(
                loop_line,
                format!(
                    "the _atom_site loop has no `_atom_site.{missing}` column, which the mmCIF \
                     reader needs (with {})",
                    CIF_REQUIRED.join(", ")
                ),
            ));
        }
        let numeric: Vec<Option<Kind>> = columns
            .iter()
            .map(|c| CIF_NUMERIC.iter().find(|(n, _)| n == c).map(|&(_, k)| k))
            .collect();
        let needs_value: Vec<bool> = columns
            .iter()
            .map(|c| CIF_NEEDS_VALUE.contains(&c.as_str()))
            .collect();
        // What each column's values become in the copy pdbtbx reads (`CifChecked::text`).
        let collapse: Vec<Option<&'static str>> = columns
            .iter()
            .map(|c| CIF_COLLAPSED.iter().find(|(n, _)| n == c).map(|&(_, v)| v))
            .collect();
        let (auth_chain, label_chain) = (column("auth_asym_id"), column("label_asym_id"));
        let (id_column, type_column) = (column("id"), column("type_symbol"));
        let null =
            |v: &CifValue| matches!(v.kind, CifValueKind::Unknown | CifValueKind::Inapplicable);
        let mut chain_given = false;
        let (mut id, mut element) = (0usize, None);
        let (model_column, group_column) = (column("pdbx_PDB_model_num"), column("group_PDB"));
        // pdbtbx reads a row without a model number as model 1, and a loop's rows up to the
        // first whose model differs from its first row's (`only_first_model`), then no further.
        let (mut model, mut id_at) = (1usize, (0usize, ""));
        let (mut loop_model, mut read) = (None, true);
        let mut k = 0usize;
        let mut last_line = loop_line;
        let text = lx.s;
        let spaced = |at: Option<&u8>| at.is_none_or(|c| c.is_ascii_whitespace());
        while let Some(v) = lx.value() {
            let (c, line_no) = (k % columns.len(), v.line);
            k += 1;
            last_line = line_no;
            self.ascii_only(v.start, v.end, line_no)?;
            // ASCII, as just checked, so never the `?`.
            let token = std::str::from_utf8(v.text).unwrap_or("?");
            if v.kind == CifValueKind::TextField {
                return Err(Located::at(
                    line_no,
                    "a text field (`;`) among the _atom_site rows, which this reader does not \
                     take: quote the value instead",
                ));
            }
            let bad = |what: &str| {
                Err(Located::at(
                    line_no,
                    format!("_atom_site.{} {what}: `{token}`", columns[c]),
                ))
            };
            if let Some(value) = collapse[c] {
                // The copy no longer holds the value; replaced, it must still be one value.
                if !(spaced(v.start.checked_sub(1).map(|k| &text[k])) && spaced(text.get(v.end))) {
                    let mut end = v.end;
                    while text.get(end).is_some_and(|c| !c.is_ascii_whitespace()) {
                        end += 1;
                    }
                    return Err(Located::at(
                        line_no,
                        format!(
                            "_atom_site.{} `{}`: a value that runs into the one before or after \
                             it without a space, which this reader does not take",
                            columns[c],
                            String::from_utf8_lossy(&text[v.start..end])
                        ),
                    ));
                }
                self.edits.push((v.start, v.end, value));
            }
            if needs_value[c] && null(&v) {
                return bad("has no value, which the mmCIF reader needs in every row");
            }
            if let Some(&b) = v.text.iter().find(|&&b| b < b' ' || b == 0x7f) {
                // pdbtbx's atoms refuse them in a name, and it then reports no atoms. (Not
                // echoed: an escape would reach the terminal.)
                return Err(Located::at(
                    line_no,
                    format!(
                        "_atom_site.{} holds a control character (0x{b:02X})",
                        columns[c]
                    ),
                ));
            }
            // (pdbtbx takes a null as ATOM.)
            if Some(c) == group_column && !null(&v) && !matches!(token, "ATOM" | "HETATM") {
                return bad("is neither ATOM nor HETATM");
            }
            // The number as pdbtbx reads it (`pdbtbx_value`), for the checks and the ids.
            let number = (v.kind == CifValueKind::Plain)
                .then(|| pdbtbx_value(v.text))
                .flatten();
            if let Some(kind) = numeric[c]
                && (!null(&v) || kind_needs_value(&columns[c]))
            {
                let Some((value, exact)) = number.filter(|&(n, _)| kind.holds(n)) else {
                    return bad(&format!("is not {}", kind.expected()));
                };
                if !exact {
                    return bad(&format!(
                        "has more digits than the mmCIF reader reads (it would read {value})"
                    ));
                }
                if columns[c].starts_with("Cartn_") && (value as f32).is_infinite() {
                    return bad("is beyond f32's range (3.4e38)");
                }
            }
            if Some(c) == auth_chain || Some(c) == label_chain {
                chain_given |= !null(&v);
            }
            if Some(c) == id_column {
                id = number.map_or(0, |(v, _)| v as usize);
                id_at = (line_no, token);
            }
            if Some(c) == type_column && pdbtbx::Element::from_symbol(token).is_none() {
                element = Some(symbol_case(token).ok_or_else(|| {
                    Located::at(
                        line_no,
                        format!("_atom_site.type_symbol is not an element symbol: `{token}`"),
                    )
                })?);
            }
            if Some(c) == model_column {
                model = number.map_or(1, |(v, _)| v as usize);
            }
            if c == columns.len() - 1 {
                let first_model = *loop_model.get_or_insert(model);
                read &= model == first_model;
                // A later loop that starts with another model would be read as that model
                // beside the first (pdbtbx then overlays them, or refuses the file without a
                // line when their atoms differ).
                let file_model = *self.first_model.get_or_insert(first_model);
                if first_model != file_model {
                    return Err(Located::at(
                        line_no,
                        format!(
                            "this _atom_site loop starts with model {first_model}, an earlier one \
                             with model {file_model}: the mmCIF reader would read both, where \
                             only the first model is drawn (put each model's rows in one loop)"
                        ),
                    ));
                }
                if read && let Some(first) = self.id_rows.insert(id, id_at.0) {
                    return Err(Located::at(
                        id_at.0,
                        format!(
                            "_atom_site.id `{}` is also the id of the row at line {first}{}: \
                             each row needs its own (the id is the atom's key)",
                            id_at.1,
                            model_column.map_or(String::new(), |_| format!(" (model {model})")),
                        ),
                    ));
                }
                if !chain_given {
                    return Err(Located::at(
                        line_no,
                        "the row has no chain (_atom_site.auth_asym_id or label_asym_id), \
                         which the mmCIF reader needs",
                    ));
                }
                if let Some(e) = element.take()
                    && read
                {
                    self.unknown.insert(id, e);
                }
                chain_given = false;
                model = 1;
            }
        }
        if !k.is_multiple_of(columns.len()) {
            // What ended the values, where it is a word (a tag, say, or a reserved word).
            lx.skip();
            let at = lx.i;
            let next = String::from_utf8_lossy(lx.word()).into_owned();
            lx.i = at;
            let before = if next.is_empty() {
                String::new()
            } else {
                format!(", before `{next}`")
            };
            return Err(Located::at(
                last_line,
                format!(
                    "the _atom_site loop ends inside a row ({} values for {} columns{before})",
                    k,
                    columns.len()
                ),
            ));
        }
        Ok(())
    }
}

/// `text` with the byte ranges of `edits` (in increasing order) replaced. The replacements hold
/// no line break, and no replaced range holds one, so every line keeps its number.
fn edited_text(text: &[u8], edits: &[(usize, usize, &'static str)]) -> Vec<u8> {
    let mut out = Vec::with_capacity(text.len());
    let mut at = 0;
    for &(start, end, value) in edits {
        out.extend_from_slice(&text[at..start]);
        out.extend_from_slice(value.as_bytes());
        at = end;
    }
    out.extend_from_slice(&text[at..]);
    out
}

/// Whether a numeric `_atom_site` column must hold a number in every row (the coordinates and
/// the id) rather than allowing `?` or `.`.
fn kind_needs_value(column: &str) -> bool {
    matches!(column, "id" | "Cartn_x" | "Cartn_y" | "Cartn_z")
}

/// The message for the non-ASCII byte at `at` of the file `b`, a byte of a token of the atom
/// loop: its column counts the characters of its line before it (as the scene file's messages
/// count them), so it names this byte even when the line has another non-ASCII character
/// before it, outside the loop (`_struct.title 'café' loop_ ...` on one line).
fn non_ascii_cif(b: &[u8], at: usize) -> String {
    let line_start = b[..at]
        .iter()
        .rposition(|&c| c == b'\n')
        .map_or(0, |k| k + 1);
    let line_end = b[at..]
        .iter()
        .position(|&c| c == b'\n')
        .map_or(b.len(), |k| at + k);
    // The bytes before `at` on its line end at an ASCII byte or at the token's start (after
    // whitespace), so they decode as a prefix of the whole line's decoding.
    let column = String::from_utf8_lossy(&b[line_start..at]).chars().count() + 1;
    let c = String::from_utf8_lossy(&b[at..line_end])
        .chars()
        .next()
        .unwrap_or(char::REPLACEMENT_CHARACTER);
    let what = if c == char::REPLACEMENT_CHARACTER {
        "a byte that is not UTF-8".to_string()
    } else {
        format!("a non-ASCII character `{c}`")
    };
    format!("{what} at column {column} in the _atom_site loop: mmCIF (CIF 1.1) is ASCII")
}

/// A `pdbtbx` error as `LINE: title: detail`, taking the line from its context.
fn pdb_error(e: &pdbtbx::PDBError, bytes: &[u8]) -> Located {
    use pdbtbx::Context;
    // An mmCIF data item outside the `_atom_site` loop (`_cell.length_a abc`) comes with only
    // its name (`Context::Show`): the message had been "Not a number", without the item or
    // its line. The item's first line in the file is found here, and named with its value.
    if let Context::Show { line: item } = e.context()
        && let Some((line, value)) = cif_item_line(bytes, item)
    {
        return Located::at(
            line,
            format!(
                "_{item} `{value}`: {}",
                e.short_description().to_lowercase()
            ),
        );
    }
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

/// The line of mmCIF data item `_item` (`cell.length_a` for `_cell.length_a`) and its value,
/// where the item is given by itself (`_cell.length_a 10.0`, or the value on the next line).
fn cif_item_line(bytes: &[u8], item: &str) -> Option<(usize, String)> {
    let text = String::from_utf8_lossy(bytes);
    let mut lines = text.lines().enumerate();
    while let Some((k, l)) = lines.next() {
        let Some(rest) = l
            .trim_start()
            .strip_prefix('_')
            .and_then(|r| r.strip_prefix(item))
        else {
            continue;
        };
        if !rest.is_empty() && !rest.starts_with(char::is_whitespace) {
            continue;
        }
        // A comment (`#` after whitespace) is not part of the value.
        let uncommented = |t: &str| {
            let cut = t
                .char_indices()
                .find(|&(i, c)| c == '#' && (i == 0 || t[..i].ends_with(char::is_whitespace)))
                .map_or(t.len(), |(i, _)| i);
            t[..cut].trim().to_string()
        };
        let value = uncommented(rest);
        if !value.is_empty() {
            return Some((k + 1, value));
        }
        let (mut k, mut next) = lines.next()?;
        // A text field (`;` at the start of a line, to the next such line): its first line of
        // text.
        if let Some(text) = next.strip_prefix(';') {
            if text.trim().is_empty() {
                (k, next) = lines.next()?;
            } else {
                next = text;
            }
            return Some((k + 1, next.trim().to_string()));
        }
        return Some((k + 1, uncommented(next)));
    }
    None
}

/// Atoms a particle file of `bytes` on disk may hold at most, for the memory budget before
/// reading: a gzipped file counts its inflated size from the gzip trailer (ISIZE, the size modulo
/// 2³²; clamped to [`MAX_INFLATED_BYTES`]). Also returns the bytes held while parsing: the text
/// (each of its [`Format::text_copies`]) and each atom's [`Format::parsed_bytes_per_atom`].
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
    let atoms = text / format.bytes_per_atom();
    let held = text
        .saturating_mul(format.text_copies())
        .saturating_add(atoms.saturating_mul(format.parsed_bytes_per_atom()));
    Some((atoms, held))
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

    fn cif(text: &str) -> std::result::Result<Atoms, String> {
        parse(text.as_bytes(), Format::Mmcif, "c.cif").map_err(|e| e.to_string())
    }

    /// An 78-column ATOM record (name in columns 13-16, element in 77-78).
    fn atom(serial: u32, name: &str, p: [f32; 3], element: &str) -> String {
        format!(
            "ATOM  {serial:>5} {name:<4} ALA A{serial:>4}    {:>8.3}{:>8.3}{:>8.3}  1.00 10.00          {element:>2}\n",
            p[0], p[1], p[2]
        )
    }

    /// Two atoms, N and C, after `head`.
    fn two_atoms(head: &str) -> String {
        format!(
            "{head}{}{}",
            atom(1, " N", [1.0, 2.0, 3.0], "N"),
            atom(2, " CA", [4.0, 5.0, 6.0], "C")
        )
    }

    #[test]
    fn pdb_records_the_tracer_does_not_read_are_skipped_unread() {
        // Each of these stopped pdbtbx: a caught panic about byte offsets, a read error without a
        // line, or a field error in a record the tracer has no use for.
        for head in [
            "REMARK   1 ab\u{fe} caf\u{e9}\n",
            "REMARK\u{fe}\n",
            "HEADER    \u{fe}\u{fe}\u{fe}\u{fe}\u{fe}\u{fe}\u{fe}\u{fe}\u{fe}\u{fe}\u{fe}\u{fe}\u{fe}\u{fe}\u{fe}\u{fe}\u{fe}\u{fe}\u{fe}\u{fe}\u{fe}\u{fe}\u{fe}\u{fe}\u{fe}\u{fe}\u{fe}\u{fe}\u{fe}\n",
            "CRYST1  abc\n",
            "CRYST1   10.000   10.000   10.000  90.00  90.00  90.00 Q 9\n",
            "SCALE1  1.0\n",
            "ORIGX2  1.0\n",
            "MTRIX1  1\n",
            "SEQADV 1ABC\n",
            "SSBOND   1\n",
            "MODRES 1\n",
            "ANISOU    1  N   ALA\n",
            "MASTER  1\n",
            "DBREF  1\n",
            "SEQRES   1 A\n",
            "HETNAM     \t\u{1}\n",
        ] {
            let a = pdb(&two_atoms(head)).unwrap_or_else(|e| panic!("{head:?}: {e}"));
            assert_eq!(a.position, [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]], "{head:?}");
            assert_eq!(a.symbols, ["N", "C"], "{head:?}");
        }
        // Not UTF-8 at all (Latin-1), in a remark.
        let mut bytes = b"REMARK   1 ab\xfe\n".to_vec();
        bytes.extend_from_slice(two_atoms("").as_bytes());
        assert_eq!(parse(&bytes, Format::Pdb, "p.pdb").unwrap().len(), 2);
    }

    #[test]
    fn pdb_atom_records_are_checked_with_line_and_column() {
        let good = atom(1, " N", [1.0, 2.0, 3.0], "N");
        let cases: Vec<(String, &str)> = vec![
            (
                good.replacen("ALA", "A\u{fe}A", 1),
                "p.pdb:2: ATOM record: a non-ASCII byte (0xC3) at column 19",
            ),
            (
                good.replacen(" ALA", "\tALA", 1),
                "p.pdb:2: ATOM record: a tab at column 17",
            ),
            (
                good.replacen("ALA", "A\u{1}A", 1),
                "p.pdb:2: ATOM record: a control character (0x01) at column 19",
            ),
            (
                good.replacen("ATOM  ", "ATOM\t ", 1),
                "p.pdb:2: `ATOM\\t ` is not a record name",
            ),
            (
                good.replacen("ATOM  ", "ATOM 1", 1),
                "p.pdb:2: `ATOM 1` is not a record name",
            ),
            ("ATOM\n".into(), "p.pdb:2: ATOM record is 4 columns long"),
            (
                good[..40].to_string() + "\n",
                "p.pdb:2: ATOM record is 40 columns long; its coordinates need columns 31-54",
            ),
            (
                good.replacen("  1.00 10.00", "  x.00 10.00", 1),
                "p.pdb:2: ATOM record: the occupancy (columns 55-60) is not a number: `x.00`",
            ),
            (
                good.replacen("  N\n", " 1+\n", 1),
                "p.pdb:2: ATOM record: the element (columns 77-78) is not an element symbol: `1+`",
            ),
            (
                good.replacen("   2.000", "    1e39", 1),
                "p.pdb:2: ATOM record: y (columns 39-46) is beyond the f32 range: `1e39`",
            ),
            (
                good.replacen(" N  ", " 12 ", 1)
                    .replacen("  N\n", "   \n", 1),
                "p.pdb:2: ATOM record: no element (columns 77-78), and the atom name (columns \
                 13-16) `12` gives none",
            ),
            (
                good.replacen("A   1", "A  1x", 1),
                "p.pdb:2: ATOM record: the residue number (columns 23-26) is not an integer: `1x`",
            ),
            (
                good.replacen("   1.000", "     inf", 1),
                "p.pdb:2: ATOM record: x (columns 31-38) is not a number: `inf`",
            ),
        ];
        for (record, want) in cases {
            let text = format!("REMARK   1\n{record}");
            let e = pdb(&text).expect_err(want);
            assert!(e.starts_with(want), "want {want:?}, got {e:?}");
        }
    }

    #[test]
    fn pdb_short_records_are_blank_filled_and_blank_fields_read() {
        let full = atom(1, " CA", [1.0, 2.0, 3.0], "C");
        // Cut after the temperature factor (66), after the occupancy (60) and after z (54), as
        // trailing-space trimming or older writers leave them; below 77 columns the element
        // comes from the name.
        for cut in [78, 76, 72, 66, 60, 54] {
            let a = pdb(&format!("{}\n", &full[..cut])).unwrap_or_else(|e| panic!("{cut}: {e}"));
            assert_eq!(a.position, [[1.0, 2.0, 3.0]], "{cut}");
            // ` CA ` is a C-alpha: carbon, not calcium.
            assert_eq!(a.symbols, ["C"], "{cut}");
        }
        // Blank serial, residue name and number: neutral values.
        let mut blank = full.clone().into_bytes();
        for columns in [6..11, 17..20, 22..26] {
            blank[columns].fill(b' ');
        }
        let blank = String::from_utf8(blank).unwrap();
        assert_eq!(pdb(&blank).unwrap().symbols, ["C"]);
        // CRLF line ends are fine.
        assert_eq!(pdb(&two_atoms("").replace('\n', "\r\n")).unwrap().len(), 2);
        // A name that is an element where its first letter is not: zinc.
        let zn = atom(1, "ZN", [0.0; 3], "").replacen(" ALA", " ZN ", 1);
        assert_eq!(pdb(&zn).unwrap().symbols, ["Zn"]);
        // The charge, which the tracer does not use, in any convention; so the serial number
        // (rewritten to count the records), here in hybrid-36 and overflowed.
        let charged = format!("{}+1\n", full.trim_end());
        assert_eq!(pdb(&charged).unwrap().len(), 1);
        for serial in ["A0000", "*****", "186a0", "     "] {
            let r = format!("ATOM  {serial}{}", &full[11..]);
            assert_eq!(pdb(&r).unwrap().symbols, ["C"], "{serial}");
        }
    }

    /// Hard case: alternate locations. pdbtbx copies a residue's atoms that have none into each
    /// of its conformers, so that its atom list holds them once per conformer; every record
    /// must become one sphere, the alternates (`OG` at A and at B) each once.
    #[test]
    fn alternate_locations_give_one_sphere_per_record() {
        let rec = |serial: u32, name: &str, alt: char, x: f32, element: &str| {
            format!(
                "ATOM  {serial:>5} {name:<4}{alt}SER A   1    {x:>8.3}{:>8.3}{:>8.3}  0.50 10.00          {element:>2}\n",
                0.0, 0.0
            )
        };
        let text = [
            rec(1, " N", ' ', 1.0, "N"),
            rec(2, " CA", ' ', 2.0, "C"),
            rec(3, " OG", 'A', 3.0, "O"),
            rec(4, " OG", 'B', 4.0, "O"),
        ]
        .concat();
        let xs = |a: Atoms| {
            let mut x: Vec<f32> = a.position.iter().map(|p| p[0]).collect();
            x.sort_by(f32::total_cmp);
            x
        };
        assert_eq!(xs(pdb(&text).unwrap()), [1.0, 2.0, 3.0, 4.0]);
        // The same residue in mmCIF, its alternates in `label_alt_id`.
        let head = CIF_HEAD.replacen(
            "_atom_site.label_atom_id\n",
            "_atom_site.label_atom_id\n_atom_site.label_alt_id\n",
            1,
        );
        let rows = "ATOM 1 N N . SER A 1 1.0 0.0 0.0\nATOM 2 C CA . SER A 1 2.0 0.0 0.0\n\
                    ATOM 3 O OG A SER A 1 3.0 0.0 0.0\nATOM 4 O OG B SER A 1 4.0 0.0 0.0\n";
        assert_eq!(
            xs(cif(&format!("{head}{rows}")).unwrap()),
            [1.0, 2.0, 3.0, 4.0]
        );
    }

    /// Hard case: many chains and residues, which pdbtbx groups in quadratic time (see
    /// `CIF_COLLAPSED`). Its copy of the file must hold every row in one chain and one residue,
    /// quoted values replaced with their quotes, and every other byte and line as it was, so
    /// that the lines its errors name are the file's; and the atoms come out in row order, each
    /// once, where pdbtbx's chains had grouped them (chain A's rows first).
    #[test]
    fn mmcif_rows_reach_pdbtbx_as_one_chain_and_one_residue() {
        let head = CIF_HEAD
            .replacen(
                "_atom_site.label_atom_id\n",
                "_atom_site.label_atom_id\n_atom_site.label_alt_id\n",
                1,
            )
            .replacen(
                "_atom_site.Cartn_z\n",
                "_atom_site.Cartn_z\n_atom_site.auth_seq_id\n_atom_site.auth_asym_id\n",
                1,
            );
        let rows = "ATOM 1 N N . SER A 1 1.0 0.0 0.0 7 A\n\
                    ATOM 2 C CA . GLY 'B C' 2 2.0 0.0 0.0 8 \"B C\"\n\
                    ATOM 3 O OG A SER A 3 3.0 0.0 0.0 9 A\n\
                    ATOM 4 O OG B SER A 3 4.0 0.0 0.0 9 A\n";
        let text = format!("{head}{rows}#\n_cell.length_a 10.0\n");
        let Ok(checked) = check_cif_atom_site(text.as_bytes()) else {
            panic!("the file is good")
        };
        let copy = String::from_utf8(checked.text.expect("rows to collapse")).unwrap();
        let expected = format!(
            "{head}ATOM 1 N N . X A 1 1.0 0.0 0.0 1 A\n\
             ATOM 2 C CA . X A 1 2.0 0.0 0.0 1 A\n\
             ATOM 3 O OG . X A 1 3.0 0.0 0.0 1 A\n\
             ATOM 4 O OG . X A 1 4.0 0.0 0.0 1 A\n#\n_cell.length_a 10.0\n"
        );
        assert_eq!(copy, expected);
        let xs: Vec<f32> = cif(&text).unwrap().position.iter().map(|p| p[0]).collect();
        assert_eq!(xs, [1.0, 2.0, 3.0, 4.0]);
        // Chains interleaved: A, B, A. Grouped by chain they had come out as 1, 3, 2.
        let rows = "ATOM 1 C CA . GLY A 1 1.0 0.0 0.0 1 A\n\
                    ATOM 2 C CA . GLY B 1 2.0 0.0 0.0 1 B\n\
                    ATOM 3 C CA . GLY A 2 3.0 0.0 0.0 2 A\n";
        let xs: Vec<f32> = cif(&format!("{head}{rows}"))
            .unwrap()
            .position
            .iter()
            .map(|p| p[0])
            .collect();
        assert_eq!(xs, [1.0, 2.0, 3.0]);
        // A loop pdbtbx reads with a comment after `loop_`, and a blank line and a comment
        // among its tags, is checked and collapsed as well (it was skipped: neither checked nor
        // collapsed, while the budget counts every file as collapsed).
        let loose = head.replacen("loop_\n", "loop_ # atoms\n\n", 1).replacen(
            "_atom_site.id\n",
            "_atom_site.id\n# the key\n",
            1,
        );
        let Ok(checked) = check_cif_atom_site(format!("{loose}{rows}").as_bytes()) else {
            panic!("the loose loop is good")
        };
        assert!(
            checked
                .text
                .is_some_and(|t| !String::from_utf8(t).unwrap().contains(" B 1 "))
        );
        // What pdbtbx refused in a collapsed column is refused here, with its line, as the copy
        // no longer holds it: a tag ends the loop's values (inside a row here), and a value
        // that runs into the next one would run into it in the copy too (`'C'D'` is two values
        // to pdbtbx, `C` and `D'`).
        let tag = rows.replacen(" GLY B ", " GLY _x ", 1);
        let e = cif(&format!("{head}{tag}")).unwrap_err();
        assert!(
            e.contains("c.cif:17: the _atom_site loop ends inside a row") && e.contains("`_x`"),
            "{e}"
        );
        let e = cif(&format!(
            "{head}{}",
            rows.replacen(" 1 A\n", " 1 'C'D'\n", 1)
        ))
        .unwrap_err();
        assert!(
            e.contains("c.cif:16: _atom_site.auth_asym_id `'C'D'`: a value that runs into"),
            "{e}"
        );
        // Tags and values anywhere on a line, as pdbtbx reads them: the loop on one line.
        let one_line = format!("{}{}", head.replace('\n', " "), rows.replace('\n', " "));
        let xs: Vec<f32> = cif(&one_line)
            .unwrap_or_else(|e| panic!("{e}"))
            .position
            .iter()
            .map(|p| p[0])
            .collect();
        assert_eq!(xs, [1.0, 2.0, 3.0]);
    }

    /// Hard case: `_atom_site` tags in another case. CIF tags are case-insensitive, pdbtbx
    /// matches them as written: the file gave "No Atoms". Now they are read in any case, and
    /// the copy pdbtbx reads spells them as it does.
    #[test]
    fn mmcif_tags_are_read_in_any_case() {
        let rows = "HETATM 1 O O HOH A 1 0.0 0.0 0.0\nHETATM 2 H H1 HOH B 2 0.757 0.5 0.0\n";
        let lower = cif(&format!("{CIF_HEAD}{rows}")).unwrap();
        let upper_head = CIF_HEAD.replace("_atom_site.", "_ATOM_SITE.");
        let mixed_head = CIF_HEAD
            .replace("_atom_site.Cartn_", "_Atom_Site.CARTN_")
            .replace("_atom_site.group_PDB", "_atom_site.GROUP_pdb");
        for head in [upper_head, mixed_head] {
            let text = format!("{head}{rows}");
            let got = cif(&text).unwrap_or_else(|e| panic!("{e}\n{text}"));
            assert_eq!(got.position, lower.position);
            assert_eq!(got.symbols, lower.symbols);
            let Ok(checked) = check_cif_atom_site(text.as_bytes()) else {
                panic!("the file is good")
            };
            let copy = String::from_utf8(checked.text.expect("rows to collapse")).unwrap();
            assert!(copy.starts_with(CIF_HEAD), "{copy}");
        }
        // Another category's tags in capitals stay what they are: not an atom loop.
        let other = CIF_HEAD.replace("_atom_site.", "_ATOM_SITE_ANISOTROP.");
        let e = cif(&format!("{other}{rows}")).unwrap_err();
        assert!(e.contains("No Atoms"), "{e}");
    }

    /// Hard cases around a loop's rows and text fields, each read as pdbtbx reads it:
    /// - a comment line among the rows, after which the rows were no longer checked (nor
    ///   collapsed): a bad value after it reached pdbtbx, which named no line;
    /// - a text field (`;` … `;`) holding `loop_` and `_atom_site` lines, which were read as a
    ///   loop (and refused for its missing columns), with the `;` first on its line or after a
    ///   tag;
    /// - a text field among the rows, which pdbtbx reads as a value: refused with its line;
    /// - a `loop_` without tags, on which pdbtbx panics (its values divided among no columns).
    #[test]
    fn mmcif_comment_lines_text_fields_and_empty_loops() {
        let rows =
            "HETATM 1 O O HOH A 1 0.0 0.0 0.0\n# water 2\n\nHETATM 2 H H1 HOH B 2 0.757 0.5 0.0\n";
        let text = format!("{CIF_HEAD}{rows}");
        assert_eq!(cif(&text).unwrap().len(), 2);
        let Ok(checked) = check_cif_atom_site(text.as_bytes()) else {
            panic!("the file is good")
        };
        let copy = String::from_utf8(checked.text.expect("rows to collapse")).unwrap();
        assert!(
            copy.ends_with("HETATM 2 H H1 X A 1 0.757 0.5 0.0\n"),
            "{copy}"
        );
        let e = cif(&format!(
            "{CIF_HEAD}{}",
            rows.replace("0.757 0.5", "0.757 zz")
        ))
        .unwrap_err();
        assert!(
            e.contains("c.cif:16: _atom_site.Cartn_y is not a number: `zz`"),
            "{e}"
        );

        let one = "HETATM 1 O O HOH A 1 0.0 0.0 0.0\n";
        let loop_text = ";\nloop_\n_atom_site.id\n1\n;\n";
        for title in [
            format!("_struct.title\n{loop_text}"),
            format!("_struct.title {loop_text}"),
        ] {
            let text = CIF_HEAD.replacen("data_W\n", &format!("data_W\n{title}"), 1) + one;
            assert_eq!(
                cif(&text).unwrap_or_else(|e| panic!("{e}\n{text}")).len(),
                1
            );
        }

        let in_rows = format!("{CIF_HEAD}{one}HETATM 2 O O HOH\n;\nA\n;\n1 0.0 0.0 0.0\n");
        let e = cif(&in_rows).unwrap_err();
        assert!(e.contains("c.cif:15: a text field"), "{e}");

        for empty in ["loop_\n1 2\n", "loop_\n", "loop_abc\n_x.y\n1\n"] {
            let e = cif(&format!("{CIF_HEAD}{one}#\n{empty}")).unwrap_err();
            assert!(
                e.contains("c.cif:15: a `loop_` without tags"),
                "{empty:?}: {e}"
            );
        }
    }

    /// Hard case: loops that pdbtbx read as the atoms but the line-by-line checker before this
    /// one did not see, so that their rows reached pdbtbx unchecked and uncollapsed (a bad
    /// value then came back without its line, and 20,000 chains behind one of them loaded in
    /// 0.62 s instead of 0.06 s). Found by a review: `loop_` after a data item's value on its
    /// line, or among another loop's values; a loop whose first tag is another category's, or
    /// that shares its line with one; text fields that the old reading opened or closed where
    /// pdbtbx did not (text after a closing `;`, a `;` inside quotes as pdbtbx closes them).
    /// Each file below ends in the atom loop, whose row holds `zz` for x.
    #[test]
    fn every_loop_pdbtbx_reads_as_the_atoms_is_checked() {
        let tags = &CIF_HEAD["data_W\nloop_\n".len()..];
        let bad_row = "HETATM 1 O O HOH A 1 zz 0.0 0.0\n";
        let atoms = format!("loop_\n{tags}{bad_row}");
        let cases = [
            format!("_struct.title foo {atoms}"),
            format!("loop_\n_foo.a\nx {atoms}"),
            format!("loop_ _foo.a\n{tags}7 {bad_row}"),
            format!("loop_\n_foo.a\n{tags}7 {bad_row}"),
            format!("loop_\n_foo.a\n;\nx\n; ;\ny\n;\n{atoms}"),
            format!("loop_\n_foo.a\n_foo.b\n'a'\"b' ;c\"\n{atoms}"),
            format!("loop_\n_foo.a\n_foo.b\n_foo.c\n'a'x ;b\nmore\n;\n{atoms}"),
        ];
        for body in cases {
            let text = format!("data_W\n{body}");
            let e = cif(&text).unwrap_err();
            let line = text.lines().position(|l| l.contains(" zz ")).unwrap() + 1;
            let want = format!("c.cif:{line}: _atom_site.Cartn_x is not a number: `zz`");
            assert!(e.contains(&want), "want {want:?}, got {e:?} for\n{text}");
        }
        // pdbtbx reads these as loops with tags: a comment after `loop_`, a tag right after it.
        let good = "HETATM 1 O O HOH A 1 0.0 0.0 0.0\n";
        for head in ["loop_#c\n", "loop_"] {
            assert_eq!(
                cif(&format!("data_W\n{head}{tags}{good}")).unwrap().len(),
                1,
                "{head}"
            );
        }
        // And these as loops without: a text field or a quoted word after `loop_`.
        for tagless in ["loop_ ;\ntext\n;\n", "loop_ '_x' 1 2\n"] {
            let e = cif(&format!("{CIF_HEAD}{good}{tagless}")).unwrap_err();
            assert!(
                e.contains("c.cif:14: a `loop_` without tags"),
                "{tagless:?}: {e}"
            );
        }
    }

    /// Hard cases found by a second review, each a value pdbtbx reads otherwise than the checker
    /// had, or refuses without a line (or reports as no atoms), or an atom it drops unsaid:
    /// - numbers as pdbtbx computes them, its integer part and exponent in a wrapping `u32`
    ///   (`4294967297` is 1 to it, `4294967296.5` is 0.5), its fraction a sum (`0.07e2` is no
    ///   integer), and an id beyond `usize` (`1e52`: it panicked);
    /// - a `group_PDB` that is neither ATOM nor HETATM, a formal charge that is no integer, a
    ///   control character in a name;
    /// - an id repeated in a second atom loop (pdbtbx reads both);
    /// - a run of `.` (pdbtbx takes quadratic time over it: 80,000 took 9 s);
    /// - an unknown element in a model pdbtbx does not read, which recoloured the first model's
    ///   atom of that id.
    #[test]
    fn mmcif_values_are_checked_as_pdbtbx_reads_them() {
        let rows = "HETATM 1 O O HOH A 1 0.0 0.0 0.0\nHETATM 2 H H1 HOH A 1 0.757 0.5 0.0\n";
        let good = format!("{CIF_HEAD}{rows}");
        let cases = [
            (
                good.replacen("HETATM 2 ", "HETATM 4294967297 ", 1),
                "c.cif:14: _atom_site.id has more digits than the mmCIF reader reads (it would read 1)",
            ),
            (
                good.replacen("0.757", "4294967296.5", 1),
                "c.cif:14: _atom_site.Cartn_x has more digits than the mmCIF reader reads (it would read 0.5)",
            ),
            (
                good.replacen("0.757", "1e-4294967295", 1),
                "c.cif:14: _atom_site.Cartn_x has more digits",
            ),
            (
                good.replacen("HETATM 2 ", "HETATM 0.07e2 ", 1),
                "c.cif:14: _atom_site.id is not a non-negative integer: `0.07e2`",
            ),
            (
                good.replacen("HETATM 2 ", "HETATM 1e52 ", 1),
                "c.cif:14: _atom_site.id is not a non-negative integer: `1e52`",
            ),
            (
                good.replacen("HETATM 2 ", "FOO 2 ", 1),
                "c.cif:14: _atom_site.group_PDB is neither ATOM nor HETATM: `FOO`",
            ),
            (
                good.replacen(" H1 ", " 'H\t1' ", 1),
                "c.cif:14: _atom_site.label_atom_id holds a control character (0x09)",
            ),
            (
                good.replacen(
                    "_atom_site.Cartn_z\n",
                    "_atom_site.Cartn_z\n_atom_site.pdbx_formal_charge\n",
                    1,
                )
                .replace(" 0.0\n", " 0.0 1+\n"),
                "c.cif:14: _atom_site.pdbx_formal_charge is not an integer: `1+`",
            ),
            (
                format!("{good}#\n{}{}", &CIF_HEAD["data_W\n".len()..], &rows[..33]),
                "c.cif:27: _atom_site.id `1` is also the id of the row at line 13",
            ),
        ];
        for (text, want) in cases {
            let e = cif(&text).expect_err(want);
            assert!(e.starts_with(want), "want {want:?}, got {e:?}");
        }
        let dots = format!("{good}loop_\n_foo.a\n{}\n", ".".repeat(80_000));
        let e = cif(&dots).unwrap_err();
        let want = format!(
            "c.cif:17: `{}…`: a value that starts with `.` and is no number",
            ".".repeat(20)
        );
        assert!(e.starts_with(&want), "{e}");
        let e = cif(&format!("{good}loop_\n_foo.a\n.x\n")).unwrap_err();
        assert!(e.contains("c.cif:17: `.x`: a value that starts with `.` and is no number, which the mmCIF reader splits into `.` and `x`"), "{e}");
        // Models as pdbtbx reads them (found by a third review): a row without a model number
        // is model 1; a loop is read up to its first row of another model, and no further; a
        // later atom loop that starts with another model is refused (pdbtbx would read it as a
        // second model beside the first).
        let with_model = |rows: &str| {
            CIF_HEAD.replacen(
                "_atom_site.Cartn_z\n",
                "_atom_site.Cartn_z\n_atom_site.pdbx_PDB_model_num\n",
                1,
            ) + rows
        };
        let e = cif(&with_model(
            "ATOM 1 O O HOH A 1 0.0 0.0 0.0 1\nATOM 1 N N HOH A 1 1.0 0.0 0.0 ?\n",
        ))
        .unwrap_err();
        assert!(
            e.contains("c.cif:15: _atom_site.id `1` is also the id of the row at line 14"),
            "{e}"
        );
        let back = with_model(
            "ATOM 1 O O HOH A 1 0.0 0.0 0.0 1\nATOM 1 Zz Zz HOH A 1 0.0 0.0 0.0 2\n\
                               ATOM 1 C C HOH A 1 0.0 0.0 0.0 1\n",
        );
        let atoms = cif(&back).unwrap();
        assert_eq!((atoms.len(), atoms.symbols), (1, vec!["O".to_string()]));
        let second = format!(
            "{}#\n{}ATOM 2 O O HOH A 1 0.0 0.0 0.0 2\n",
            with_model("ATOM 1 O O HOH A 1 0.0 0.0 0.0 1\n"),
            &with_model("")["data_W\n".len()..]
        );
        let e = cif(&second).unwrap_err();
        assert!(
            e.contains(
                "c.cif:28: this _atom_site loop starts with model 2, an earlier one with model 1"
            ),
            "{e}"
        );
        // A null group is ATOM to pdbtbx.
        assert_eq!(
            cif(&good.replacen("HETATM 2 ", "? 2 ", 1)).unwrap().len(),
            2
        );
        // Only the first model is read: its atoms keep their elements.
        let models = CIF_HEAD.replacen(
            "_atom_site.Cartn_z\n",
            "_atom_site.Cartn_z\n_atom_site.pdbx_PDB_model_num\n",
            1,
        ) + "HETATM 1 O O HOH A 1 0.0 0.0 0.0 1\nHETATM 2 O O HOH A 1 3.0 0.0 0.0 1\n\
               HETATM 1 Zz Zz HOH A 1 0.0 0.0 0.0 2\n";
        let atoms = cif(&models).unwrap();
        assert_eq!((atoms.len(), atoms.symbols), (2, vec!["O".to_string()]));
    }

    /// The characters the damage below inserts: CIF's delimiters, the starts of its reserved
    /// words and tags, number parts, a form feed, and a non-ASCII character's two bytes.
    const CIF_DAMAGE: &[u8] = b" \t\n\r;'\"#_.?()loop_data_save_stop_atom_site.Aa09+-e\x0c\xc3\xa9";

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig {
            cases: 4096,
            ..proptest::prelude::ProptestConfig::default()
        })]

        /// Hard case: mmCIF text damaged anywhere (bytes removed, inserted from [`CIF_DAMAGE`],
        /// runs cut out) around an atom loop, text fields, quotes, numbers, a save frame and a
        /// loop of another category. The checker never panics, and pdbtbx never gives up (panics)
        /// on a file the checker let through: it would have read an atom loop the checker did not
        /// check. (A million such files were tried once, 2026-12-25: none.)
        #[test]
        fn damaged_mmcif_never_reaches_pdbtbx_unchecked(
            seed in 0usize..2,
            damage in proptest::collection::vec(
                (proptest::prelude::any::<u16>(), 0u8..3, proptest::prelude::any::<u8>()),
                1..7,
            ),
        ) {
            let seeds = [
                format!("{CIF_HEAD}HETATM 1 O O HOH A 1 0.0 0.0 0.0\nHETATM 2 H H1 HOH B 2 0.757 0.5 0.0\n"),
                format!(
                    "data_W\n_struct.title ;x\nloop_\n;\nloop_ _foo.a 'a'b \"c\" ? . .5 1(2)\n{}\
                     HETATM 1 O O HOH A 1 0.0 0.0 0.0\n#c\nsave_f\n_x 1\nsave_\n",
                    &CIF_HEAD["data_W\nloop_\n".len()..]
                ),
            ];
            let mut t = seeds[seed].clone().into_bytes();
            for (at, kind, byte) in damage {
                let at = at as usize % (t.len() + 1);
                match kind {
                    0 if at < t.len() => _ = t.remove(at),
                    1 => t.insert(at, CIF_DAMAGE[byte as usize % CIF_DAMAGE.len()]),
                    _ => _ = t.drain(at..(at + byte as usize % 8).min(t.len())),
                }
            }
            if check_cif_atom_site(&t).is_ok()
                && let Err(e) = parse(&t, Format::Mmcif, "f.cif")
            {
                let e = e.to_string();
                proptest::prop_assert!(!e.contains("gave up"), "{e}\n{}", String::from_utf8_lossy(&t));
            }
        }
    }

    /// Hard case: a UTF-8 byte-order mark before the first line. The first PDB record was
    /// skipped unsaid (its record name read as `\u{feff}ATOM`), and an XYZ file refused for a
    /// count of `\u{feff}2`; mmCIF too takes the file as if the mark were not there.
    #[test]
    fn a_byte_order_mark_is_not_part_of_the_first_line() {
        let bom = "\u{feff}";
        let records =
            atom(1, " CA ", [1.0, 0.0, 0.0], "C") + &atom(2, " N  ", [2.0, 0.0, 0.0], "N");
        assert_eq!(pdb(&format!("{bom}{records}")).unwrap().symbols, ["C", "N"]);
        assert_eq!(pdb(&format!("{bom}{records}")).unwrap().len(), 2);
        assert_eq!(
            xyz(&format!("{bom}2\nc\nO 0 0 0\nH 1 0 0\n"))
                .unwrap()
                .len(),
            2
        );
        let rows = "HETATM 1 O O HOH A 1 0.0 0.0 0.0\nHETATM 2 H H1 HOH A 1 0.757 0.5 0.0\n";
        assert_eq!(cif(&format!("{bom}{CIF_HEAD}{rows}")).unwrap().len(), 2);
    }

    /// Hard case: ids that restart in each model. The id is the atom's key within its model
    /// (only the first model is drawn), so such a file is read; a repeat within one model is
    /// refused (see `mmcif_atom_site_is_checked_with_the_line` for a file without models).
    #[test]
    fn mmcif_ids_are_keys_within_their_model() {
        let head = CIF_HEAD.replacen(
            "_atom_site.Cartn_z\n",
            "_atom_site.Cartn_z\n_atom_site.pdbx_PDB_model_num\n",
            1,
        );
        let row = |id: u32, x: f32, model: u32| {
            format!("ATOM {id} C CA SER A 1 {x:.1} 0.0 0.0 {model}\n")
        };
        let restarted = [
            row(1, 1.0, 1),
            row(2, 2.0, 1),
            row(1, 3.0, 2),
            row(2, 4.0, 2),
        ]
        .concat();
        let a = cif(&format!("{head}{restarted}")).unwrap();
        assert_eq!(a.position, [[1.0, 0.0, 0.0], [2.0, 0.0, 0.0]]);
        let repeated = [row(1, 1.0, 1), row(2, 2.0, 1), row(1, 3.0, 1)].concat();
        let e = cif(&format!("{head}{repeated}")).unwrap_err();
        let want = "c.cif:16: _atom_site.id `1` is also the id of the row at line 14 (model 1)";
        assert!(e.starts_with(want), "{e}");
    }

    /// Hard case: records without an element column, whose element only the atom name's
    /// alignment gives. Taking the name's first letter first made iron fluorine, chlorine and
    /// calcium carbon, sodium nitrogen and mercury hydrogen.
    #[test]
    fn pdb_element_from_the_name_follows_its_alignment() {
        for (name, want) in [
            (" CA ", "C"), // C-alpha: column 13 blank, the element in column 14
            (" N  ", "N"),
            ("1HB ", "H"),  // an old-style hydrogen: a digit in column 13
            ("CA  ", "Ca"), // left-aligned: calcium
            ("FE  ", "Fe"),
            ("CL  ", "Cl"),
            ("NA  ", "Na"),
            ("HG  ", "Hg"),
            ("ZN  ", "Zn"),
            ("CL1 ", "Cl"), // a numbered ligand atom: the two letters of columns 13-14
            ("BR2 ", "Br"),
            ("HG21", "H"), // four-character hydrogen names start in column 13 too
            ("HO5'", "H"),
            ("C1' ", "C"), // no two-letter element in columns 13-14: the first letter
            (" X1 ", "X"), // no element at all: kept, drawn with the fallbacks
        ] {
            assert_eq!(
                element_from_name(name.as_bytes()).as_deref(),
                Some(want),
                "{name:?}"
            );
            let record =
                format!("HETATM    1 {name} HEM A   1       0.000   0.000   0.000  1.00 10.00\n");
            assert_eq!(pdb(&record).unwrap().symbols, [want], "{name:?}");
        }
        assert_eq!(element_from_name(b" 12 "), None);
    }

    /// Each atom pdbtbx returns names its record (through the rewritten serial numbers), past
    /// the 99999 that five columns hold, so each keeps the element the file gives it, including
    /// one pdbtbx does not know (`Zz`, which it would read as the carbon the name `C1` suggests).
    #[test]
    fn pdb_elements_are_the_records_own_past_99999_atoms() {
        let n = 100_005;
        let want = |k: usize| ["C", "Zz", "N"][k % 3];
        let mut text = String::with_capacity(n * 81);
        for k in 0..n {
            let (name, element) = match k % 3 {
                0 => (" CA ", " C"),
                1 => ("C1  ", "ZZ"),
                _ => (" N  ", "  "),
            };
            let (x, y) = ((k % 1000) as f32, (k / 1000) as f32);
            text.push_str(&format!(
                "HETATM*****{name:>5} DUM A{:>4}    {x:>8.3}{y:>8.3}{:>8.3}  1.00 10.00          {element}\n",
                k % 10_000,
                0.0
            ));
        }
        let a = pdb(&text).unwrap();
        assert_eq!(a.len(), n);
        for (p, &e) in a.position.iter().zip(&a.element) {
            let k = p[1] as usize * 1000 + p[0] as usize;
            assert_eq!(a.symbols[e as usize], want(k), "atom {k}");
        }
        let w = a.unknown_elements_warning("p.pdb").unwrap();
        assert!(w.contains("(Zz ×33335)"), "{w}");
    }

    #[test]
    fn pdb_models_are_split_by_any_model_record() {
        let model = |head: &str| {
            format!(
                "{head}\n{}ENDMDL\n{head}\n{}ENDMDL\n",
                atom(1, " N", [1.0, 0.0, 0.0], "N"),
                atom(1, " N", [2.0, 0.0, 0.0], "N")
            )
        };
        for head in ["MODEL        1", "MODEL", "MODEL x", "MODEL \u{fe}"] {
            let a = pdb(&model(head)).unwrap_or_else(|e| panic!("{head:?}: {e}"));
            assert_eq!(
                a.position,
                [[1.0, 0.0, 0.0]],
                "{head:?}: only the first model"
            );
        }
    }

    #[test]
    fn lone_carriage_returns_are_refused_with_the_line() {
        let text = two_atoms("REMARK   1\n").replace('\n', "\r");
        let e = pdb(&text).unwrap_err();
        assert!(
            e.starts_with("p.pdb:1: a carriage return (CR) at column 11 does not end the line"),
            "{e}"
        );
        let e = xyz("1\r\nc\nO 0 0 0\rH 0 0 0\n").unwrap_err();
        assert!(
            e.starts_with("w.xyz:3: a carriage return (CR) at column 8"),
            "{e}"
        );
        // Columns count characters, as the scene file's messages do: `Å` is two bytes.
        let e = xyz("1\nÅngström\rx\nO 0 0 0\n").unwrap_err();
        assert!(
            e.starts_with("w.xyz:2: a carriage return (CR) at column 9"),
            "{e}"
        );
    }

    const CIF_HEAD: &str = "data_W\nloop_\n_atom_site.group_PDB\n_atom_site.id\n\
        _atom_site.type_symbol\n_atom_site.label_atom_id\n_atom_site.label_comp_id\n\
        _atom_site.label_asym_id\n_atom_site.label_seq_id\n_atom_site.Cartn_x\n\
        _atom_site.Cartn_y\n_atom_site.Cartn_z\n";

    #[test]
    fn mmcif_atom_site_is_checked_with_the_line() {
        let rows = "HETATM 1 O O HOH A 1 0.0 0.0 0.0\nHETATM 2 H H1 HOH A 1 0.757 0.5 0.0\n";
        let good = format!("{CIF_HEAD}{rows}");
        assert_eq!(cif(&good).unwrap().symbols, ["O", "H"]);
        // Non-ASCII text the tracer does not read (a title), UTF-8 or not, is read as `?`.
        let titled = good.replacen(
            "data_W\n",
            "data_W\n_struct.title 'M\u{fc}ller \u{fe}'\n",
            1,
        );
        assert_eq!(cif(&titled).unwrap().len(), 2);
        let mut latin1 = b"data_W\n_struct.title 'M\xfcller'\n".to_vec();
        latin1.extend_from_slice(&good.as_bytes()[7..]);
        assert_eq!(parse(&latin1, Format::Mmcif, "c.cif").unwrap().len(), 2);
        let cases = [
            (
                good.replacen("H H1", "H H\u{fe}", 1),
                "c.cif:14: a non-ASCII character `\u{fe}` at column 13 in the _atom_site loop",
            ),
            // The column is the loop's byte's, not that of a non-ASCII character before it on
            // the same line, outside the loop (a title's value, with the loop after it).
            (
                format!(
                    "data_W\n_struct.title 'caf\u{e9}' loop_ {} {}\n",
                    CIF_HEAD["data_W\nloop_\n".len()..]
                        .trim_end()
                        .replace('\n', " "),
                    rows.trim_end()
                        .replace('\n', " ")
                        .replacen("H H1", "H H\u{fe}", 1),
                ),
                "c.cif:2: a non-ASCII character `\u{fe}` at column 287 in the _atom_site loop",
            ),
            (
                good.replacen("_atom_site.label_seq_id\n", "", 1)
                    .replace(" A 1 ", " A "),
                "c.cif:2: the _atom_site loop has no `_atom_site.label_seq_id` column",
            ),
            (
                good.replacen("_atom_site.group_PDB\n", "", 1)
                    .replace("HETATM ", ""),
                "c.cif:2: the _atom_site loop has no `_atom_site.group_PDB` column",
            ),
            (
                good.replacen("2 H H1", "2 ? H1", 1),
                "c.cif:14: _atom_site.type_symbol has no value",
            ),
            (
                good.replacen("HETATM 1 O", "HETATM . O", 1),
                "c.cif:13: _atom_site.id has no value",
            ),
            (
                good.replacen("H1 HOH", "H1 .", 1),
                "c.cif:14: _atom_site.label_comp_id has no value",
            ),
            (
                good.replacen("HOH A 1 0.757", "HOH ? 1 0.757", 1),
                "c.cif:14: the row has no chain",
            ),
            (
                good.replacen("HETATM 2", "HETATM 2.5", 1),
                "c.cif:14: _atom_site.id is not a non-negative integer: `2.5`",
            ),
            (
                good.replacen("A 1 0.757", "A x 0.757", 1),
                "c.cif:14: _atom_site.label_seq_id is not an integer: `x`",
            ),
            // A row cut short is named at its own line, not the one after the loop.
            (
                good.replacen(" 0.5 0.0\n", " 0.5\n", 1) + "#\n",
                "c.cif:14: the _atom_site loop ends inside a row (19 values for 10 columns)",
            ),
            (
                good.replacen(" 0.5 0.0\n", " 0.5\n", 1),
                "c.cif:14: the _atom_site loop ends inside a row",
            ),
            // Hard case: a repeated id. The id is the category's key, by which each record is
            // taken once (see `parse`): the repeat's atom would have been dropped unsaid.
            (
                good.replacen("HETATM 2", "HETATM 1", 1),
                "c.cif:14: _atom_site.id `1` is also the id of the row at line 13",
            ),
            (
                good.replacen("HETATM 2", "HETATM 01", 1),
                "c.cif:14: _atom_site.id `01` is also the id of the row at line 13",
            ),
            // A coordinate beyond f32, named with its line (it had been `atom 1: x must be
            // finite, got 1000000000000000100000000000000000000000`).
            (
                good.replacen("0.757 0.5 0.0", "1e39 0.5 0.0", 1),
                "c.cif:14: _atom_site.Cartn_x is beyond f32's range (3.4e38): `1e39`",
            ),
        ];
        for (text, want) in cases {
            let e = cif(&text).expect_err(want);
            assert!(e.starts_with(want), "want {want:?}, got {e:?}");
        }
        // A comment after a row's values is a comment to pdbtbx too (this checker had refused
        // it, on the belief that pdbtbx read its words as values).
        let commented = good.replacen("0.0 0.0 0.0\n", "0.0 0.0 0.0 # water\n", 1);
        assert_eq!(cif(&commented).unwrap().len(), 2);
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
        // The element column's symbol, not pdbtbx's guess from the name (`C1`: carbon).
        let a = pdb(&two_atoms("")
            .replacen("  N\n", " ZZ\n", 1)
            .replacen(" N  ", "C1  ", 1));
        assert_eq!(a.unwrap().symbols, ["Zz", "C"]);
        // mmCIF: the type symbol likewise; deuterium is hydrogen.
        let rows = "HETATM 1 Zz C1 HOH A 1 0.0 0.0 0.0\nHETATM 2 D D1 HOH A 1 1.0 0.0 0.0\n\
                    HETATM 3 FE FE HEM A 2 2.0 0.0 0.0\n";
        let a = cif(&format!("{CIF_HEAD}{rows}")).unwrap();
        assert_eq!(a.symbols, ["Zz", "H", "Fe"]);
        let e = cif(&format!("{CIF_HEAD}HETATM 1 Z1 C1 HOH A 1 0.0 0.0 0.0\n")).unwrap_err();
        assert!(
            e.starts_with("c.cif:13: _atom_site.type_symbol is not an element symbol: `Z1`"),
            "{e}"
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
        let (limit, why) = inflate_limit(Format::Pdb, Some(63 << 20));
        assert_eq!(limit, (63 << 20) * 54 / (54 + 1400 + 176));
        let why = why.unwrap();
        assert!(why.contains("--max-memory is 63.0 MiB"), "{why}");
        assert!(why.contains("each 54 B of PDB text"), "{why}");
        // Without --max-memory only the memory available limits it; never above 4 GiB.
        let (unset, _) = inflate_limit(Format::Pdb, None);
        assert!(unset > limit || budget::available_memory_bytes().is_some_and(|a| a < 64 << 20));
        let (big, why) = inflate_limit(Format::Xyz, Some(1 << 50));
        assert!(big <= MAX_INFLATED_BYTES);
        if big == MAX_INFLATED_BYTES {
            assert_eq!(why, None);
        }
    }

    #[test]
    fn particle_radii_are_held_to_the_sphere_limits() {
        assert_eq!(sphere_radius("C", 1.7, 2.0), Ok(3.4));
        let e = sphere_radius("C", 1.7, 1e30).unwrap_err();
        assert!(
            e.starts_with("the radius of C (1.7 × radius_scale 1e30 = 1.700e30) is too large"),
            "{e}"
        );
        assert!(e.contains("at or below 1e18"), "{e}");
        // 3e38 × 2 is infinite in f32 but not in the f64 product the check takes.
        assert!(
            sphere_radius("O", 3e38, 2.0)
                .unwrap_err()
                .contains("too large")
        );
        assert!(
            sphere_radius("O", 1e-30, 1e-20)
                .unwrap_err()
                .contains("must be positive")
        );
        assert_eq!(sphere_radius("H", 1e9, 1e9), Ok(1e18));

        // Centre plus radius must stay within MAX_COORDINATE (1e18) on every axis: the C atom at
        // 6e17 may have a radius of 4e17 but not 5e17, while the H atom near the origin may have
        // 9e17: each element is held to its own atoms' extent, not the whole file's.
        let a = xyz("2\nc\nC 6e17 0 0\nH 0 -5 0\n").unwrap();
        assert_eq!(check_bounds(&a, &[4e17, 9e17]), Ok(()));
        let e = check_bounds(&a, &[5e17, 1.0]).unwrap_err();
        assert!(e.starts_with("the C atoms: a sphere reaches"), "{e}");
        assert!(
            check_bounds(&a, &[1.0, 2e18])
                .unwrap_err()
                .contains("the H atoms")
        );
        // A centre beyond the limit is refused whatever its radius.
        let far = xyz("1\nc\nC 3.4028234e38 0 0\n").unwrap();
        assert!(check_bounds(&far, &[1.0]).is_err());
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
        // Finite but beyond f32, said briefly (the message had printed 1e300's 301 digits).
        let e = xyz("1\nc\nO 0 1e300 0\n").unwrap_err();
        assert!(
            e.contains("w.xyz:3: y = 1e300 is beyond f32's range (3.4e38)"),
            "{e}"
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
