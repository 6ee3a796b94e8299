//! The TOML scene format: deserialization into plain definitions, then validation and assembly of
//! a [`Scene`]. Every error is `Error::Input` and starts `FILE:LINE:COL:`; semantic errors then
//! name the item (`spheres[3]: radius must be positive, got -1`).

use std::collections::HashMap;
use std::ops::Range;
use std::path::{Component, Path};

use toml::Spanned;

mod shapes;
use shapes::*;

use super::budget::{self, Estimate};
use super::check::{self, Check, color3, finite, finite3, non_negative, positive, reflectance3};
use super::generate::{self, DenseFieldParams, FieldParams, GridParams};
use super::mesh::{self, MAX_ICOSPHERE_SUBDIVISIONS, MAX_TORUS_STEPS, MeshData, Transform};
use super::sphere_list;
use super::{
    Camera, Light, MAX_RESOLUTION, Material, MaterialKind, MeshInfo, Planes, Projection, Scene,
    Settings, Shading, Spheres, Triangles, elements, particles, prim_id,
};
use crate::error::{Error, Result};
use crate::render::policy::{KnobValues, Spelling};

/// `up` is rejected when the sine of its angle to the view direction is below this. The camera's
/// right vector is `normalize(cross(dir, up))`; at sin θ = 1e-3 the f32 cross product still keeps
/// ~13 good bits, below it the basis degenerates into rounding noise.
const PARALLEL_SINE: f64 = 1e-3;

/// The torus resolution when `segments` / `rings` are not given.
const TORUS_SEGMENTS: u32 = 32;
const TORUS_RINGS: u32 = 16;

/// Loads a scene from TOML text. `file_name` is used in messages; sphere-list paths resolve
/// against `base_dir`. Particle files inflate within the memory available, with no
/// `--max-memory` of their own ([`Parsed::build`]).
pub fn load_str(text: &str, file_name: &str, base_dir: &Path) -> Result<Scene> {
    parse(text, file_name)?.build(base_dir, None)
}

/// Parses scene text into its shapes (the one parse of a scene file), reporting a syntax or
/// type error with its location.
pub fn parse<'a>(text: &'a str, file_name: &'a str) -> Result<Parsed<'a>> {
    let def: SceneDef = toml::from_str(text).map_err(|e| syntax_error(text, file_name, &e))?;
    Ok(Parsed {
        text,
        file: file_name,
        def,
    })
}

/// A scene file parsed into its shapes but not yet validated or built: what it will cost can be
/// estimated before anything large is generated or read.
pub struct Parsed<'a> {
    text: &'a str,
    file: &'a str,
    def: SceneDef,
}

impl Parsed<'_> {
    /// Validates and assembles the scene; sphere-list, OBJ and particle paths resolve against
    /// `base_dir`. `max_memory` (`--max-memory`) caps what a gzipped particle file may inflate
    /// to ([`particles::inflate_limit`]).
    pub fn build(self, base_dir: &Path, max_memory: Option<u64>) -> Result<Scene> {
        Builder::new(self.text, self.file, base_dir, max_memory).build(self.def)
    }

    /// Spheres asked for by each inline sphere and generator (values the builder rejects count
    /// as nothing: this only has to be right for scenes that load).
    fn planned_spheres(&self) -> u64 {
        self.def
            .generators
            .iter()
            .map(|g| generator_count(g.get_ref()))
            .fold(self.def.spheres.len() as u64, u64::saturating_add)
    }

    /// Triangles the procedural meshes ask for.
    fn planned_triangles(&self) -> u64 {
        let count = |m: &MeshDef| match m.kind {
            Some(MeshKindDef::Icosphere) => match m.subdivisions.unwrap_or(0) {
                s if s <= MAX_ICOSPHERE_SUBDIVISIONS => 20u64 << (2 * s),
                _ => 0,
            },
            Some(MeshKindDef::Torus) => 2u64
                .saturating_mul(m.segments.unwrap_or(TORUS_SEGMENTS) as u64)
                .saturating_mul(m.rings.unwrap_or(TORUS_RINGS) as u64),
            None => 0,
        };
        self.def
            .meshes
            .iter()
            .map(|m| count(m.get_ref()))
            .fold(0, u64::saturating_add)
    }

    /// The `path` of every sphere list and the `obj` of every mesh, as written.
    pub fn input_paths(&self) -> (Vec<&Path>, Vec<&Path>) {
        let lists = self.def.sphere_lists.iter();
        let objs = self.def.meshes.iter();
        (
            lists.map(|l| l.get_ref().path.as_path()).collect(),
            objs.filter_map(|m| m.get_ref().obj.as_deref()).collect(),
        )
    }

    /// Every file the scene reads besides itself, as written, with what it is: sphere lists, OBJ
    /// meshes and particle files (for the refusal of an output that would overwrite one).
    pub fn read_paths(&self) -> Vec<(&Path, &'static str)> {
        let (lists, objs) = self.input_paths();
        let particles = self
            .def
            .particles
            .iter()
            .map(|p| p.get_ref().path.as_path());
        (lists
            .into_iter()
            .map(|p| (p, "a sphere list the scene reads")))
        .chain(objs.into_iter().map(|p| (p, "an OBJ mesh the scene reads")))
        .chain(particles.map(|p| (p, "a particle file the scene reads")))
        .collect()
    }

    /// Atoms of the `[[particles]]` files and the bytes held while reading the largest one (its
    /// text and `pdbtbx`'s structure), estimated from the files' sizes (`particles::estimate`).
    fn planned_particles(&self, base_dir: &Path) -> (u64, u64) {
        let mut atoms = 0u64;
        let mut held = 0u64;
        for p in &self.def.particles {
            if let Some((n, parse)) = particles::estimate(&base_dir.join(&p.get_ref().path)) {
                atoms = atoms.saturating_add(n);
                held = held.max(parse);
            }
        }
        (atoms, held)
    }

    /// What the scene will cost, before anything is generated or read: inline and generated
    /// primitives exactly, sphere lists and OBJ files from their sizes (`budget`), the pixels of
    /// a `width`×`height` image.
    pub fn estimate(&self, base_dir: &Path, width: u32, height: u32) -> Estimate {
        let size = |p: &&Path| std::fs::metadata(base_dir.join(p)).ok().map(|m| m.len());
        let (lists, objs) = self.input_paths();
        let list_bytes = lists.iter().filter_map(size).fold(0, u64::saturating_add);
        let obj_bytes = objs.iter().filter_map(size).fold(0, u64::saturating_add);
        // Particle files are read one at a time: the largest one's parse is the peak.
        let (atoms, particle_bytes) = self.planned_particles(base_dir);
        Estimate {
            spheres: self
                .planned_spheres()
                .saturating_add(list_bytes / budget::SPHERE_LIST_BYTES_PER_LINE)
                .saturating_add(atoms),
            list_bytes: list_bytes.max(particle_bytes),
            triangles: self
                .planned_triangles()
                .saturating_add(obj_bytes / budget::OBJ_BYTES_PER_TRIANGLE),
            pixels: width as u64 * height as u64,
            ..Estimate::default()
        }
    }

    /// The camera's image size as written (0 where it is absent or out of range).
    pub fn image_size(&self) -> (u32, u32) {
        let c = self.def.camera.get_ref();
        (c.width, c.height)
    }

    /// The generator with the largest sphere count, named as the builder names it
    /// (`generators[0] (field): count N`), for memory messages.
    pub fn largest_generator(&self) -> Option<(String, u64)> {
        let mut best: Option<(String, u64)> = None;
        for (i, g) in self.def.generators.iter().enumerate() {
            let n = generator_count(g.get_ref());
            if best.as_ref().is_none_or(|(_, b)| n > *b) {
                let kind = match g.get_ref() {
                    GeneratorDef::Field(_) => "field",
                    GeneratorDef::Grid(_) => "grid",
                    GeneratorDef::DenseField(_) => "dense_field",
                };
                best = Some((format!("generators[{i}] ({kind}): count {n}"), n));
            }
        }
        best
    }

    /// Whether a fuzz input is safe to load quickly: it generates at most
    /// `budget::MAX_FUZZ_SPHERES` spheres unless it asks for more than a primitive id can name
    /// (which the builder must refuse before allocating), at most `budget::MAX_FUZZ_TRIANGLES`
    /// triangles, and names no input file outside the base directory (so the fuzzer cannot read
    /// `/dev/zero` or the machine's files).
    pub fn is_fuzz_bounded(&self) -> bool {
        let n = self.planned_spheres();
        if n > budget::MAX_FUZZ_SPHERES && n <= prim_id::MAX_INDEX as u64 {
            return false;
        }
        if self.planned_triangles() > budget::MAX_FUZZ_TRIANGLES {
            return false;
        }
        let inside = |p: &&Path| {
            p.components()
                .all(|c| matches!(c, Component::Normal(_) | Component::CurDir))
        };
        let (lists, objs) = self.input_paths();
        let particle_files = self
            .def
            .particles
            .iter()
            .map(|p| p.get_ref().path.as_path());
        lists.iter().all(inside)
            && objs.iter().all(inside)
            && particle_files.collect::<Vec<_>>().iter().all(inside)
    }
}

/// Spheres a generator asks for, before validation.
fn generator_count(g: &GeneratorDef) -> u64 {
    match g {
        GeneratorDef::Field(f) => f.count,
        GeneratorDef::Grid(g) => g.counts.iter().map(|&c| c as u64).product(),
        GeneratorDef::DenseField(f) => f.count.saturating_add(f.ground_material.is_some() as u64),
    }
}

// ---------------------------------------------------------------------------------------------
// Locations.

/// 1-based line and column (in characters) of byte `offset` in `text`.
pub(crate) fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = &text[..text.floor_char_boundary(offset)];
    let line = before.bytes().filter(|&b| b == b'\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |p| p + 1);
    (line, before[line_start..].chars().count() + 1)
}

/// Characters of the offending line echoed on each side of the error's column: a generated scene
/// can put megabytes on one line, which must not all be copied to stderr.
const SNIPPET_CONTEXT: usize = 60;

/// The offending line with carets under the span, rustc style; a long line is cut to
/// [`SNIPPET_CONTEXT`] characters either side of the column, with `...` where it was cut.
fn snippet(text: &str, span: &Range<usize>) -> String {
    let start = text.floor_char_boundary(span.start.min(text.len()));
    let (line, col) = line_col(text, start);
    let line_start = text[..start].rfind('\n').map_or(0, |p| p + 1);
    let line_end = text[start..].find('\n').map_or(text.len(), |p| start + p);
    let source = text[line_start..line_end].trim_end_matches('\r');
    let end = text.floor_char_boundary(span.end.clamp(start, line_end));
    let width = text[start..end].chars().count().max(1);
    // The window of characters shown, in characters of `source`.
    let first = (col - 1).saturating_sub(SNIPPET_CONTEXT);
    let total = source.chars().count();
    let last = (col - 1 + SNIPPET_CONTEXT).min(total);
    let shown: String = source.chars().skip(first).take(last - first).collect();
    let (pre, post) = (
        if first > 0 { "..." } else { "" },
        if last < total { "..." } else { "" },
    );
    let width = width.min(last.saturating_sub(col - 1)).max(1);
    let gutter = " ".repeat(line.to_string().len());
    format!(
        "{gutter} |\n{line} | {pre}{shown}{post}\n{gutter} | {}{}",
        " ".repeat(col - 1 - first + pre.len()),
        "^".repeat(width)
    )
}

fn syntax_error(text: &str, file: &str, e: &toml::de::Error) -> Error {
    let mut message = e.message().trim_end().to_string();
    match e.span() {
        Some(span) => {
            // The toml crate hands serde a date-time as a map with one private key, so a date
            // where a number belongs reads "invalid type: map"; name what the user wrote.
            let is_datetime = text
                .get(span.clone())
                .is_some_and(|v| v.trim().parse::<toml::value::Datetime>().is_ok());
            if let (true, Some(rest)) = (is_datetime, message.strip_prefix("invalid type: map")) {
                message = format!("invalid type: date-time{rest}");
            }
            let written = text.get(span.clone()).unwrap_or("").trim_start();
            message = name_tables(&message, written, is_datetime);
            let (line, col) = line_col(text, span.start);
            Error::input(format!(
                "{file}:{line}:{col}: {message}\n{}",
                snippet(text, &span)
            ))
        }
        None => Error::input(format!("{file}: {message}")),
    }
}

/// serde's words for a table, as the user wrote it: the scene's table types are serde structs
/// (`RenderDef`), so a value where a table belongs read "expected struct RenderDef with 8
/// elements", a date-time there "unknown field `$__toml_private_datetime`", and an array of
/// tables (`[[render]]`) where one table belongs "invalid type: map, expected u32" (serde reads
/// a struct from an array field by field). `written`: the text the error's span covers.
fn name_tables(message: &str, written: &str, is_datetime: bool) -> String {
    if written.starts_with("[[") && message.starts_with("invalid type: map") {
        let header = written.lines().next().unwrap_or(written).trim_end();
        let name = header.trim_start_matches('[').trim_end_matches(']').trim();
        return format!(
            "`{header}` is an array of tables, where one table belongs: write `[{name}]`"
        );
    }
    if is_datetime && message.starts_with("unknown field `$__toml_private_datetime`") {
        return "invalid type: date-time, expected a table".into();
    }
    // "struct XDef" (and " with N elements") → "a table".
    let mut out = String::new();
    let mut rest = message;
    while let Some(at) = rest.find("struct ") {
        let after = &rest[at + "struct ".len()..];
        let ident = after
            .find(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
            .unwrap_or(after.len());
        if !after[..ident].ends_with("Def") {
            out.push_str(&rest[..at + "struct ".len()]);
            rest = after;
            continue;
        }
        out.push_str(&rest[..at]);
        out.push_str("a table");
        rest = &after[ident..];
        if let Some(tail) = rest.strip_prefix(" with ")
            && let Some(end) = tail.find(" elements")
            && tail[..end].bytes().all(|b| b.is_ascii_digit())
        {
            rest = &tail[end + " elements".len()..];
        }
    }
    out.push_str(rest);
    // An array where a table belongs reached serde as a sequence of the wrong length.
    if let Some(tail) = out.strip_prefix("invalid length ")
        && let Some((_, expected)) = tail.split_once(", expected a table")
        && written.starts_with('[')
    {
        return format!("invalid type: array, expected a table{expected}");
    }
    out
}

// ---------------------------------------------------------------------------------------------
// Field checks. They return a message without a location; the builder adds file and item.

fn sub(a: [f32; 3], b: [f32; 3]) -> [f64; 3] {
    [
        a[0] as f64 - b[0] as f64,
        a[1] as f64 - b[1] as f64,
        a[2] as f64 - b[2] as f64,
    ]
}

fn length(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

// ---------------------------------------------------------------------------------------------
// Assembly.

struct Builder<'a> {
    text: &'a str,
    file: &'a str,
    base_dir: &'a Path,
    /// `--max-memory`, for the particle files' inflation.
    max_memory: Option<u64>,
    material_count: usize,
    names: HashMap<String, u32>,
}

/// A generator after validation, ready to run.
enum Planned {
    Field(FieldParams, Option<u32>),
    Grid(GridParams),
    DenseField(DenseFieldParams),
}

impl Planned {
    fn count(&self) -> u64 {
        match self {
            Planned::Field(p, _) => p.count,
            Planned::Grid(p) => p.count(),
            Planned::DenseField(p) => p.total(),
        }
    }
}

impl<'a> Builder<'a> {
    fn new(text: &'a str, file: &'a str, base_dir: &'a Path, max_memory: Option<u64>) -> Self {
        Builder {
            text,
            file,
            base_dir,
            max_memory,
            material_count: 0,
            names: HashMap::new(),
        }
    }

    fn err(&self, span: &Range<usize>, item: &str, msg: impl std::fmt::Display) -> Error {
        let (line, col) = line_col(self.text, span.start);
        Error::input(format!("{}:{line}:{col}: {item}: {msg}", self.file))
    }

    fn resolve(&self, field: &str, r: &MaterialRef) -> Check<u32> {
        let n = self.material_count;
        let have = match n {
            0 => "the scene has no [[materials]]".to_string(),
            1 => "the scene has 1 material (index 0)".to_string(),
            _ => format!("the scene has {n} materials (indices 0 to {})", n - 1),
        };
        match r {
            MaterialRef::Index(i) if *i >= 0 && (*i as u64) < n as u64 => Ok(*i as u32),
            MaterialRef::Index(i) => Err(format!("{field}: material {i} does not exist: {have}")),
            MaterialRef::Name(name) => self.names.get(name).copied().ok_or_else(|| {
                let mut known: Vec<&str> = self.names.keys().map(|s| s.as_str()).collect();
                known.sort_unstable();
                let known = if known.is_empty() {
                    "no material has a name".to_string()
                } else {
                    let quoted: Vec<String> = known.iter().map(|k| format!("\"{k}\"")).collect();
                    format!("named materials are {}", quoted.join(", "))
                };
                format!("{field}: no material is named \"{name}\": {known}")
            }),
        }
    }

    fn resolve_list(&self, field: &str, refs: &[MaterialRef]) -> Check<Vec<u32>> {
        refs.iter()
            .enumerate()
            .map(|(i, r)| self.resolve(&format!("{field}[{i}]"), r))
            .collect()
    }

    fn build(mut self, def: SceneDef) -> Result<Scene> {
        let camera = self.camera(&def.camera)?;
        let settings = self.settings(def.render.as_ref())?;

        let mut materials = Vec::with_capacity(def.materials.len());
        for (i, m) in def.materials.iter().enumerate() {
            let item = format!("materials[{i}]");
            let span = m.span();
            let m = m.get_ref();
            let color = reflectance3("color", m.color).map_err(|e| self.err(&span, &item, e))?;
            let kind = match m.kind {
                KindDef::Diffuse => MaterialKind::Diffuse,
                KindDef::Mirror => MaterialKind::Mirror,
            };
            if let Some(name) = &m.name {
                if let Some(&first) = self.names.get(name) {
                    let msg = format!("name \"{name}\" is already used by materials[{first}]");
                    return Err(self.err(&span, &item, msg));
                }
                self.names.insert(name.clone(), i as u32);
            }
            materials.push(Material { kind, color });
        }
        self.material_count = materials.len();

        let mut lights = Vec::with_capacity(def.lights.len());
        for (i, l) in def.lights.iter().enumerate() {
            let span = l.span();
            let l = l.get_ref();
            let light = (|| {
                let light = Light {
                    position: check::point3("position", l.position)?,
                    color: color3("color", l.color)?,
                    intensity: non_negative("intensity", l.intensity)?,
                };
                let emission = l.color.map(|c| c * l.intensity);
                check::radiance3("color × intensity", emission)?;
                Ok(light)
            })()
            .map_err(|e: String| self.err(&span, &format!("lights[{i}]"), e))?;
            lights.push(light);
        }

        let mut spheres = Spheres::with_capacity(def.spheres.len());
        for (i, s) in def.spheres.iter().enumerate() {
            let span = s.span();
            let s = s.get_ref();
            let (center, radius, material) = (|| {
                let center = finite3("center", s.center)?;
                let radius = check::radius("radius", s.radius)?;
                check::sphere_bounds("the sphere", s.center, s.radius)?;
                Ok((center, radius, self.resolve("material", &s.material)?))
            })()
            .map_err(|e: String| self.err(&span, &format!("spheres[{i}]"), e))?;
            spheres.push(center, radius, material);
        }

        let mut planes = Planes::default();
        for (i, p) in def.planes.iter().enumerate() {
            let span = p.span();
            let p = p.get_ref();
            let (normal, d, material) = (|| {
                let n = finite3("normal", p.normal)?;
                let offset = finite("offset", p.offset)?;
                let len = length([n[0] as f64, n[1] as f64, n[2] as f64]);
                if len == 0.0 {
                    return Err("normal must not be zero-length".to_string());
                }
                // P·N + D = 0 is unchanged when N and D are divided by the same |N|.
                let unit = [n[0] as f64 / len, n[1] as f64 / len, n[2] as f64 / len];
                let d = finite("offset / |normal|", offset as f64 / len)?;
                // The plane's distance from the origin is |D| / |N|: held to the limit after the
                // division, or a short normal (`[0, 1e-20, 0]`, offset 1) put it at 1e20.
                if (d as f64).abs() > check::MAX_COORDINATE {
                    return Err(format!(
                        "offset = {} with a normal of length {} puts the plane {} from the \
                         origin: keep it within {:e}",
                        check::shown(p.offset),
                        check::shown(len),
                        check::shown((offset as f64 / len).abs()),
                        check::MAX_COORDINATE
                    ));
                }
                Ok((
                    [unit[0] as f32, unit[1] as f32, unit[2] as f32],
                    d,
                    self.resolve("material", &p.material)?,
                ))
            })()
            .map_err(|e: String| self.err(&span, &format!("planes[{i}]"), e))?;
            planes.push(normal, d, material);
        }

        // Validate every generator and check its memory budget before reading any sphere list,
        // so that an absurd count fails at once.
        let mut plan = Vec::with_capacity(def.generators.len());
        let mut planned_spheres = spheres.len();
        for (i, g) in def.generators.iter().enumerate() {
            let span = g.span();
            let (generator, item) = match g.get_ref() {
                GeneratorDef::Field(f) => {
                    let item = format!("generators[{i}] (field)");
                    (self.field(f).map_err(|e| self.err(&span, &item, e))?, item)
                }
                GeneratorDef::Grid(f) => {
                    let item = format!("generators[{i}] (grid)");
                    (self.grid(f).map_err(|e| self.err(&span, &item, e))?, item)
                }
                GeneratorDef::DenseField(f) => {
                    let item = format!("generators[{i}] (dense_field)");
                    (
                        self.dense_field(f).map_err(|e| self.err(&span, &item, e))?,
                        item,
                    )
                }
            };
            budget::check_sphere_budget(generator.count(), planned_spheres)
                .map_err(|e| self.err(&span, &item, e))?;
            planned_spheres += generator.count() as usize;
            plan.push((span, item, generator));
        }

        for (i, l) in def.sphere_lists.iter().enumerate() {
            let item = format!("sphere_lists[{i}]");
            let path = self.base_dir.join(&l.get_ref().path);
            sphere_list::load_sphere_list(&path, self.material_count, &mut spheres)
                .map_err(|e| self.err(&l.span(), &item, e))?;
            if spheres.len() > prim_id::MAX_INDEX {
                return Err(self.err(&l.span(), &item, too_many(spheres.len())));
            }
        }

        let mut cpk = HashMap::new();
        for (i, p) in def.particles.iter().enumerate() {
            let item = format!("particles[{i}]");
            self.particles(p.get_ref(), &mut materials, &mut cpk, &mut spheres)
                .map_err(|e| self.err(&p.span(), &item, e))?;
            if spheres.len() > prim_id::MAX_INDEX {
                return Err(self.err(&p.span(), &item, too_many(spheres.len())));
            }
        }

        for (span, item, generator) in &plan {
            match generator {
                Planned::Field(p, ground) => {
                    generate::field(p, &mut spheres).map_err(|e| self.err(span, item, e))?;
                    if let Some(m) = ground {
                        planes.push([0.0, 1.0, 0.0], 0.0, *m);
                    }
                }
                Planned::Grid(p) => {
                    generate::grid(p, &mut spheres).map_err(|e| self.err(span, item, e))?
                }
                Planned::DenseField(p) => {
                    generate::dense_field(p, &mut spheres).map_err(|e| self.err(span, item, e))?
                }
            }
        }
        if spheres.len() > prim_id::MAX_INDEX {
            return Err(Error::input(format!(
                "{}: {}",
                self.file,
                too_many(spheres.len())
            )));
        }

        let mut triangles = Triangles::default();
        for (i, m) in def.meshes.iter().enumerate() {
            let item = format!("meshes[{i}]");
            let span = m.span();
            self.mesh(m.get_ref(), &mut triangles)
                .map_err(|e| self.err(&span, &item, e))?;
            if triangles.len() > prim_id::MAX_INDEX {
                let msg = format!(
                    "the scene has {} triangles, more than the {} a primitive id can name",
                    triangles.len(),
                    prim_id::MAX_INDEX
                );
                return Err(self.err(&span, &item, msg));
            }
        }

        Ok(Scene {
            spheres,
            planes,
            triangles,
            materials,
            lights,
            camera,
            settings,
        })
    }

    /// Reads one `[[particles]]` file and appends a sphere per atom. An element's material is the
    /// one `materials` maps it to, else its CPK diffuse material, created on first use and shared
    /// by every particle file of the scene (`cpk`: symbol → material index).
    fn particles(
        &self,
        p: &ParticlesDef,
        materials: &mut Vec<Material>,
        cpk: &mut HashMap<String, u32>,
        out: &mut Spheres,
    ) -> Check<()> {
        let scale = positive("radius_scale", p.radius_scale)?;
        let key = |field: &str, k: &str| {
            elements::canonical_symbol(k)
                .ok_or_else(|| format!("{field}: `{k}` is not an element symbol"))
        };
        let mut radii = HashMap::new();
        for (k, &r) in &p.radii {
            let symbol = key("radii", k)?;
            radii.insert(symbol, check::radius(&format!("radii.{k}"), r)?);
        }
        let mut mapped = HashMap::new();
        for (k, m) in &p.materials {
            let symbol = key("materials", k)?;
            mapped.insert(symbol, self.resolve(&format!("materials.{k}"), m)?);
        }
        let atoms = particles::load(&self.base_dir.join(&p.path), self.max_memory)
            .map_err(|e| e.to_string())?;
        // Per element of the file: its radius and material.
        let mut per_element = Vec::with_capacity(atoms.symbols.len());
        for symbol in &atoms.symbols {
            let base = radii
                .get(symbol)
                .copied()
                .unwrap_or_else(|| elements::vdw_radius(symbol));
            let radius = particles::sphere_radius(symbol, base, scale)?;
            let hydrogen = symbol == "H";
            let material = match mapped.get(symbol) {
                Some(&m) => m,
                // Dropped atoms get no material (the index is never used).
                None if hydrogen && !p.hydrogens => u32::MAX,
                None => *cpk.entry(symbol.clone()).or_insert_with(|| {
                    materials.push(Material {
                        kind: MaterialKind::Diffuse,
                        color: elements::cpk_albedo(symbol),
                    });
                    (materials.len() - 1) as u32
                }),
            };
            per_element.push((radius, material, hydrogen));
        }
        let radius_of: Vec<f32> = per_element.iter().map(|&(r, _, _)| r).collect();
        particles::check_bounds(&atoms, &radius_of)?;
        out.cx.reserve(atoms.len());
        out.cy.reserve(atoms.len());
        out.cz.reserve(atoms.len());
        out.r.reserve(atoms.len());
        out.material.reserve(atoms.len());
        for (pos, &e) in atoms.position.iter().zip(&atoms.element) {
            let (radius, material, hydrogen) = per_element[e as usize];
            if hydrogen && !p.hydrogens {
                continue;
            }
            out.push(*pos, radius, material);
        }
        Ok(())
    }

    /// Validates, makes or loads, and appends one `[[meshes]]` entry.
    fn mesh(&self, m: &MeshDef, out: &mut Triangles) -> Check<()> {
        let material = self.resolve("material", &m.material)?;
        let shading = match m.shading {
            ShadingDef::Smooth => Shading::Smooth,
            ShadingDef::Flat => Shading::Flat,
        };
        let transform = Transform {
            translate: finite3("translate", m.translate)?.map(f64::from),
            scale: positive("scale", m.scale)? as f64,
            rotate_deg: finite3("rotate", m.rotate)?.map(f64::from),
        };
        let unused = |kind: &str, keys: &[(&str, bool)]| -> Check<()> {
            match keys.iter().find(|(_, given)| *given) {
                Some((key, _)) => Err(format!("`{key}` does not apply to {kind}")),
                None => Ok(()),
            }
        };
        let icosphere_keys = [
            ("subdivisions", m.subdivisions.is_some()),
            ("radius", m.radius.is_some()),
        ];
        let torus_keys = [
            ("major_radius", m.major_radius.is_some()),
            ("minor_radius", m.minor_radius.is_some()),
            ("segments", m.segments.is_some()),
            ("rings", m.rings.is_some()),
        ];
        let data: MeshData = match (&m.obj, m.kind) {
            (Some(_), Some(_)) => return Err("give either `obj` or `kind`, not both".into()),
            (None, None) => {
                return Err(
                    "expected `obj = \"file.obj\"` or `kind = \"icosphere\"` or \"torus\"".into(),
                );
            }
            (Some(path), None) => {
                unused("an OBJ mesh", &icosphere_keys)?;
                unused("an OBJ mesh", &torus_keys)?;
                mesh::load_obj(&self.base_dir.join(path), self.max_memory)?
            }
            (None, Some(MeshKindDef::Icosphere)) => {
                unused("an icosphere", &torus_keys)?;
                let s = m.subdivisions.unwrap_or(0);
                if s > MAX_ICOSPHERE_SUBDIVISIONS {
                    return Err(format!(
                        "subdivisions must be at most {MAX_ICOSPHERE_SUBDIVISIONS}, got {s}"
                    ));
                }
                let r = positive("radius", m.radius.unwrap_or(1.0))?;
                mesh::icosphere(s, r as f64)
            }
            (None, Some(MeshKindDef::Torus)) => {
                unused("a torus", &icosphere_keys)?;
                let major = positive("major_radius", m.major_radius.unwrap_or(1.0))?;
                let minor = positive("minor_radius", m.minor_radius.unwrap_or(0.25))?;
                let steps = |key: &str, v: Option<u32>, default: u32| {
                    let v = v.unwrap_or(default);
                    if (3..=MAX_TORUS_STEPS).contains(&v) {
                        Ok(v)
                    } else {
                        Err(format!("{key} must be 3 to {MAX_TORUS_STEPS}, got {v}"))
                    }
                };
                let segments = steps("segments", m.segments, 32)?;
                let rings = steps("rings", m.rings, 16)?;
                mesh::torus(major as f64, minor as f64, segments, rings)
            }
        };
        mesh::push(out, &data, &transform, MeshInfo { material, shading })
    }

    fn camera(&self, c: &Spanned<CameraDef>) -> Result<Camera> {
        let span = c.span();
        let c = c.get_ref();
        let check = || -> Check<Camera> {
            let position = check::point3("position", c.position)?;
            let look_at = check::point3("look_at", c.look_at)?;
            let up = finite3("up", c.up)?;
            let dir = sub(look_at, position);
            let dir_len = length(dir);
            if dir_len == 0.0 {
                return Err(format!(
                    "look_at equals position {position:?}: the view direction is undefined"
                ));
            }
            let up64 = [up[0] as f64, up[1] as f64, up[2] as f64];
            let up_len = length(up64);
            if up_len == 0.0 {
                return Err("up must not be zero-length".into());
            }
            if length(cross(dir, up64)) < PARALLEL_SINE * dir_len * up_len {
                return Err(format!(
                    "up {up:?} is parallel to the view direction (look_at - position)"
                ));
            }
            let vfov = match (c.vfov, c.projection) {
                (Some(v), _) => {
                    let vfov = finite("vfov", v)?;
                    if !(vfov > 0.0 && vfov < 180.0) {
                        let rounded = if v > 0.0 && v < 180.0 {
                            format!(", which is {vfov} in f32")
                        } else {
                            String::new()
                        };
                        return Err(format!(
                            "vfov must be in (0, 180) degrees, got {}{rounded}",
                            check::shown(v)
                        ));
                    }
                    vfov
                }
                (None, ProjectionDef::Perspective) => {
                    return Err(
                        "missing field `vfov`: a perspective camera needs its vertical \
                        field of view in degrees"
                            .into(),
                    );
                }
                // Not used by the orthographic projection; kept sensible for `info`.
                (None, ProjectionDef::Orthographic) => 40.0,
            };
            let projection = match (c.projection, c.view_height) {
                (ProjectionDef::Perspective, Some(_)) => {
                    return Err("view_height applies to projection = \"orthographic\" only".into());
                }
                (ProjectionDef::Perspective, None) => Projection::Perspective,
                (ProjectionDef::Orthographic, Some(h)) => Projection::Orthographic {
                    view_height: positive("view_height", h)?,
                },
                // `fit` sets it; 1 until then.
                (ProjectionDef::Orthographic, None) if c.fit => {
                    Projection::Orthographic { view_height: 1.0 }
                }
                (ProjectionDef::Orthographic, None) => {
                    return Err(
                        "an orthographic camera needs view_height (world units across \
                        the image height) or fit = true"
                            .into(),
                    );
                }
            };
            for (name, v) in [("width", c.width), ("height", c.height)] {
                if v == 0 || v > MAX_RESOLUTION {
                    return Err(format!("{name} must be in 1..={MAX_RESOLUTION}, got {v}"));
                }
            }
            // Normalized here in f64: the camera crosses `up` in f32, where a length of 1e20 or
            // 1e-30 changes the rounding of every pixel's basis, or underflows to a blank frame.
            let up = up64.map(|c| (c / up_len) as f32);
            Ok(Camera {
                position,
                look_at,
                up,
                vfov_deg: vfov,
                width: c.width,
                height: c.height,
                projection,
                fit: c.fit,
            })
        };
        check().map_err(|e| self.err(&span, "camera", e))
    }

    fn settings(&self, r: Option<&Spanned<RenderDef>>) -> Result<Settings> {
        let mut s = Settings::default();
        let Some(r) = r else { return Ok(s) };
        let span = r.span();
        let r = r.get_ref();
        let knobs = KnobValues {
            max_depth: r.max_depth,
            sphere_formula: r.sphere_formula,
            offset: r.offset,
            epsilon: r.epsilon,
            approx_math: r.approx_math,
            weight_cutoff: r.weight_cutoff,
            samples: r.samples,
        };
        let mut check = || -> Check<()> {
            if let Some(b) = r.background {
                s.background = color3("background", b)?;
                check::radiance3("background", s.background.map(f64::from))?;
            }
            s.apply(&knobs, Spelling::File)
        };
        check().map_err(|e| self.err(&span, "render", e))?;
        Ok(s)
    }

    fn field(&self, f: &FieldDef) -> Check<Planned> {
        let radius_min = f.radius_min.unwrap_or(0.2 * f.spacing);
        let radius_max = f.radius_max.unwrap_or(0.4 * f.spacing);
        for (name, v) in [
            ("spacing", f.spacing),
            ("radius_min", radius_min),
            ("radius_max", radius_max),
            ("mirror_fraction", f.mirror_fraction),
            ("center[0]", f.center[0]),
            ("center[1]", f.center[1]),
        ] {
            finite(name, v)?;
        }
        let p = FieldParams {
            count: f.count,
            seed: f.seed,
            spacing: f.spacing,
            radius_min,
            radius_max,
            mirror_fraction: f.mirror_fraction,
            diffuse_materials: self.resolve_list("diffuse_materials", &f.diffuse_materials)?,
            mirror_materials: self.resolve_list("mirror_materials", &f.mirror_materials)?,
            center: f.center,
        };
        p.validate()?;
        let ground = f
            .ground_material
            .as_ref()
            .map(|m| self.resolve("ground_material", m))
            .transpose()?;
        Ok(Planned::Field(p, ground))
    }

    fn dense_field(&self, f: &DenseFieldDef) -> Check<Planned> {
        let p = DenseFieldParams {
            count: f.count,
            seed: f.seed,
            diffuse_material: self.resolve("diffuse_material", &f.diffuse_material)?,
            mirror_material: self.resolve("mirror_material", &f.mirror_material)?,
            ground_material: f
                .ground_material
                .as_ref()
                .map(|m| self.resolve("ground_material", m))
                .transpose()?,
        };
        p.validate()?;
        Ok(Planned::DenseField(p))
    }

    fn grid(&self, g: &GridDef) -> Check<Planned> {
        finite("spacing", g.spacing)?;
        finite("radius", g.radius)?;
        finite3("origin", g.origin)?;
        let p = GridParams {
            counts: g.counts,
            spacing: g.spacing,
            radius: g.radius,
            origin: g.origin,
            materials: self.resolve_list("materials", &g.materials)?,
        };
        p.validate()?;
        Ok(Planned::Grid(p))
    }
}

fn too_many(n: usize) -> String {
    format!(
        "the scene has {n} spheres, more than the {} a primitive id can name",
        prim_id::MAX_INDEX
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::policy::{ApproxMath, DEFAULT_EPSILON, OffsetMode, SphereFormula};
    use crate::scene::load;

    /// Lines 1-6.
    const CAMERA: &str = "[camera]\nposition = [0.0, 2.0, -10.0]\nlook_at = [0.0, 1.0, 0.0]\nvfov = 40\nwidth = 64\nheight = 36\n";

    /// A valid scene with every kind of item; tests break one field at a time.
    fn base() -> String {
        format!(
            r#"{CAMERA}
[render]
max_depth = 7
background = [0.1, 0.2, 0.3]
sphere_formula = "naive"
offset = "epsilon"
epsilon = 1e-3
approx_math = "estimate-newton"
weight_cutoff = 0.01

[[materials]]
name = "red"
kind = "diffuse"
color = [0.8, 0.1, 0.1]

[[materials]]
name = "chrome"
kind = "mirror"
color = [0.9, 0.9, 0.9]

[[lights]]
position = [5.0, 10.0, -5.0]
intensity = 100.0

[[spheres]]
center = [0.0, 1.0, 0.0]
radius = 1.0
material = 0

[[spheres]]
center = [2.0, 1.0, 0.0]
radius = 0.5
material = "chrome"

[[planes]]
normal = [0.0, 2.0, 0.0]
offset = 3.0
material = "red"
"#
        )
    }

    fn load_text(text: &str) -> Result<Scene> {
        load_str(text, "t.toml", Path::new("/nonexistent"))
    }

    /// Loads `text`, expects an error, and checks that it contains every needle.
    #[track_caller]
    fn expect_err(text: &str, needles: &[&str]) -> String {
        let e = load_text(text)
            .expect_err("scene should have been rejected")
            .to_string();
        for n in needles {
            assert!(e.contains(n), "{n:?} not in:\n{e}");
        }
        e
    }

    #[track_caller]
    fn replace(from: &str, to: &str) -> String {
        let b = base();
        assert!(b.contains(from), "{from:?} not in base scene");
        b.replacen(from, to, 1)
    }

    #[test]
    fn base_scene_loads_with_every_setting() {
        let s = load_text(&base()).unwrap();
        assert_eq!(s.camera.position, [0.0, 2.0, -10.0]);
        assert_eq!(s.camera.up, [0.0, 1.0, 0.0]);
        assert_eq!(
            (s.camera.vfov_deg, s.camera.width, s.camera.height),
            (40.0, 64, 36)
        );
        assert_eq!(s.settings.max_depth, 7);
        assert_eq!(s.settings.background, [0.1, 0.2, 0.3]);
        assert_eq!(s.settings.sphere_formula, SphereFormula::Naive);
        assert_eq!(s.settings.offset, OffsetMode::Epsilon(1e-3));
        assert_eq!(s.settings.approx_math, ApproxMath::EstimateNewton);
        assert_eq!(s.settings.weight_cutoff, 0.01);
        assert_eq!(s.materials.len(), 2);
        assert_eq!(s.materials[1].kind, MaterialKind::Mirror);
        assert_eq!(s.lights[0].color, [1.0, 1.0, 1.0]);
        assert_eq!(s.lights[0].intensity, 100.0);
        assert_eq!(s.spheres.len(), 2);
        assert_eq!(s.spheres.material, vec![0, 1]);
        // The plane normal is normalized and D scaled by the same factor: 2y + 3 = 0 -> y + 1.5 = 0.
        assert_eq!(
            (
                s.planes.nx[0],
                s.planes.ny[0],
                s.planes.nz[0],
                s.planes.d[0]
            ),
            (0.0, 1.0, 0.0, 1.5)
        );
        assert_eq!(s.planes.material[0], 0);
    }

    #[test]
    fn render_table_is_optional_and_defaults_are_accurate() {
        let text = format!("{CAMERA}\n[[materials]]\nkind = \"diffuse\"\ncolor = [1, 1, 1]\n");
        let s = load_text(&text).unwrap();
        assert_eq!(s.settings, Settings::default());
        assert!(s.spheres.is_empty() && s.planes.is_empty() && s.lights.is_empty());
        let eps = format!("{CAMERA}[render]\noffset = \"epsilon\"\n");
        assert_eq!(
            load_text(&eps).unwrap().settings.offset,
            OffsetMode::Epsilon(DEFAULT_EPSILON)
        );
    }

    #[test]
    fn syntax_error_reports_line_and_column() {
        // Line 33 of the base scene is `radius = 1.0` of spheres[0].
        let text = replace("radius = 1.0\n", "radius = 1.0.0\n");
        assert_eq!(text.lines().nth(32), Some("radius = 1.0.0"));
        let e = expect_err(&text, &["radius = 1.0.0", "^"]);
        assert!(e.starts_with("t.toml:33:13: "), "{e}");
        let e = expect_err(&replace("[[planes]]", "[[planes]"), &[]);
        assert!(e.starts_with("t.toml:41:"), "{e}");
    }

    #[test]
    fn a_date_where_a_number_belongs_is_named_a_date_time() {
        // serde's names for the scene's tables (`struct RenderDef`) and an array of tables
        // where one table belongs are said in the file's words.
        for (text, want) in [
            (
                "render = []\n",
                "1:10: invalid type: array, expected a table\n",
            ),
            (
                "render = 5\n",
                "1:10: invalid type: integer `5`, expected a table\n",
            ),
            (
                "render = 1979-05-27\n",
                "1:10: invalid type: date-time, expected a table\n",
            ),
            (
                "[[render]]\nmax_depth = 3\n",
                "1:1: `[[render]]` is an array of tables, where one table belongs: write `[render]`\n",
            ),
        ] {
            let e = parse(text, "t.toml").map(|_| ()).unwrap_err().to_string();
            assert!(e.starts_with(&format!("t.toml:{want}")), "{text:?}: {e}");
        }
        // Hard case: TOML's date-times reach serde as maps, whose message would say "map".
        for date in ["1979-05-27", "07:32:00", "1979-05-27T07:32:00Z"] {
            let text = replace("radius = 1.0\n", &format!("radius = {date}\n"));
            let e = expect_err(&text, &["invalid type: date-time, expected", date]);
            assert!(!e.contains("map"), "{e}");
        }
        // A real table where a number belongs keeps its own word.
        expect_err(
            &replace("radius = 1.0\n", "radius = { a = 1 }\n"),
            &["invalid type: map"],
        );
    }

    #[test]
    fn column_counts_characters_not_bytes() {
        let text = format!("{CAMERA}[[materials]]\nname = \"rød\" x\n");
        let e = expect_err(&text, &[]);
        assert!(e.starts_with("t.toml:8:14: "), "{e}");
    }

    #[test]
    fn unknown_field_is_an_error_with_location() {
        let e = expect_err(
            &replace("radius = 0.5", "radus = 0.5"),
            &["unknown field `radus`", "expected one of"],
        );
        assert!(e.starts_with("t.toml:38:1: "), "{e}");
        expect_err(
            &replace("[render]\n", "[render]\nmax_dpeth = 3\n"),
            &["unknown field `max_dpeth`"],
        );
        expect_err(
            &replace("[camera]\n", "[camera]\nfov = 3\n"),
            &["unknown field `fov`"],
        );
        expect_err(
            &format!("{}\n[extra]\n", base()),
            &["unknown field `extra`"],
        );
    }

    #[test]
    fn missing_and_mistyped_fields_say_what_was_expected() {
        expect_err(&replace("vfov = 40\n", ""), &["missing field `vfov`"]);
        expect_err(
            &replace("width = 64", "width = -64"),
            &["t.toml:5:9:", "expected u32"],
        );
        expect_err(
            &replace("kind = \"mirror\"", "kind = \"glass\""),
            &["unknown variant `glass`", "`diffuse`"],
        );
        expect_err(
            &replace("\"naive\"", "\"fast\""),
            &["unknown variant `fast`"],
        );
        expect_err(
            &replace("material = 0", "material = 1.5"),
            &["material index"],
        );
        expect_err(
            &format!("{}[[generators]]\nkind = \"blob\"\n", base()),
            &["unknown variant `blob`"],
        );
    }

    #[test]
    fn sphere_item_errors_name_the_sphere() {
        let e = expect_err(
            &replace("radius = 0.5", "radius = -1"),
            &["spheres[1]: radius must be positive, got -1"],
        );
        assert!(e.starts_with("t.toml:36:1: spheres[1]"), "{e}");
        expect_err(
            &replace("radius = 0.5", "radius = 0"),
            &["spheres[1]: radius must be positive"],
        );
        expect_err(
            &replace("radius = 0.5", "radius = nan"),
            &["spheres[1]: radius must be finite, got NaN"],
        );
        let c = "center = [2.0, 1.0, 0.0]";
        expect_err(
            &replace(c, "center = [2.0, inf, 0.0]"),
            &["spheres[1]: center[1] must be finite, got inf"],
        );
        expect_err(
            &replace(c, "center = [2.0, 1e300, 0.0]"),
            &["spheres[1]: center[1]", "too large for f32"],
        );
    }

    #[test]
    fn unknown_material_index_or_name_is_an_error() {
        expect_err(
            &replace("material = 0", "material = 2"),
            &[
                "spheres[0]: material: material 2 does not exist",
                "2 materials",
            ],
        );
        expect_err(
            &replace("material = 0", "material = -1"),
            &["spheres[0]: material: material -1 does not exist"],
        );
        expect_err(
            &replace("material = \"chrome\"", "material = \"crome\""),
            &[
                "spheres[1]",
                "no material is named \"crome\"",
                "\"chrome\", \"red\"",
            ],
        );
        expect_err(
            &replace("material = \"red\"", "material = 9"),
            &["planes[0]: material"],
        );
        let no_materials =
            format!("{CAMERA}[[spheres]]\ncenter = [0, 0, 0]\nradius = 1\nmaterial = 0\n");
        expect_err(&no_materials, &["spheres[0]", "no [[materials]]"]);
    }

    #[test]
    fn duplicate_material_name_is_an_error() {
        expect_err(
            &replace("name = \"chrome\"", "name = \"red\""),
            &["materials[1]: name \"red\" is already used by materials[0]"],
        );
    }

    #[test]
    fn material_and_light_values_are_checked() {
        expect_err(
            &replace("color = [0.8, 0.1, 0.1]", "color = [0.8, -0.1, 0.1]"),
            &["materials[0]: color[1] must be >= 0"],
        );
        expect_err(
            &replace("color = [0.9, 0.9, 0.9]", "color = [0.9, nan, 0.9]"),
            &["materials[1]: color[1] must be finite"],
        );
        expect_err(
            &replace("intensity = 100.0", "intensity = -1"),
            &["lights[0]: intensity must be >= 0"],
        );
        expect_err(
            &replace("intensity = 100.0", "intensity = inf"),
            &["lights[0]: intensity must be finite"],
        );
        let p = "position = [5.0, 10.0, -5.0]";
        expect_err(
            &replace(p, "position = [5.0, -nan, -5.0]"),
            &["lights[0]: position[1] must be finite"],
        );
    }

    #[test]
    fn camera_errors_name_the_camera() {
        expect_err(
            &replace("look_at = [0.0, 1.0, 0.0]", "look_at = [0.0, 2.0, -10.0]"),
            &["camera: look_at equals position"],
        );
        expect_err(
            &replace("vfov = 40", "vfov = 40\nup = [0, 0, 0]"),
            &["camera: up must not be zero-length"],
        );
        expect_err(
            &replace("vfov = 40", "vfov = 40\nup = [0, nan, 0]"),
            &["camera: up[1] must be finite"],
        );
        expect_err(
            &replace("vfov = 40", "vfov = 40\nup = [0.0, 1.0, -10.0]"),
            &["camera: up", "parallel to the view direction"],
        );
        expect_err(
            &replace("vfov = 40", "vfov = 180"),
            &["camera: vfov must be in (0, 180)"],
        );
        expect_err(
            &replace("vfov = 40", "vfov = 0"),
            &["camera: vfov must be in (0, 180)"],
        );
        expect_err(
            &replace("vfov = 40", "vfov = -nan"),
            &["camera: vfov must be finite"],
        );
        expect_err(
            &replace("width = 64", "width = 0"),
            &["camera: width must be in 1..=16384, got 0"],
        );
        expect_err(
            &replace("height = 36", "height = 16385"),
            &["camera: height must be in 1..=16384, got 16385"],
        );
        let p = "position = [0.0, 2.0, -10.0]";
        expect_err(
            &replace(p, "position = [0.0, inf, -10.0]"),
            &["camera: position[1] must be finite"],
        );
        // A slightly tilted up is fine.
        assert!(load_text(&replace("vfov = 40", "vfov = 40\nup = [0.1, 1.0, 0.0]")).is_ok());
    }

    #[test]
    fn render_errors_name_render() {
        expect_err(
            &replace("max_depth = 7", "max_depth = 65"),
            &["render: max_depth must be at most 64, got 65"],
        );
        assert_eq!(
            load_text(&replace("max_depth = 7", "max_depth = 64"))
                .unwrap()
                .settings
                .max_depth,
            64
        );
        expect_err(
            &replace("epsilon = 1e-3", "epsilon = 0"),
            &["render: epsilon must be positive"],
        );
        expect_err(
            &replace("epsilon = 1e-3", "epsilon = inf"),
            &["render: epsilon must be finite"],
        );
        expect_err(
            &replace("weight_cutoff = 0.01", "weight_cutoff = -0.5"),
            &["render: weight_cutoff must be >= 0"],
        );
        expect_err(
            &replace("weight_cutoff = 0.01", "weight_cutoff = nan"),
            &["render: weight_cutoff must be finite"],
        );
        let b = "background = [0.1, 0.2, 0.3]";
        expect_err(
            &replace(b, "background = [0.1, inf, 0.3]"),
            &["render: background[1]"],
        );
    }

    #[test]
    fn plane_errors_name_the_plane() {
        let n = "normal = [0.0, 2.0, 0.0]";
        expect_err(
            &replace(n, "normal = [0.0, 0.0, 0.0]"),
            &["planes[0]: normal must not be zero-length"],
        );
        expect_err(
            &replace(n, "normal = [0.0, nan, 0.0]"),
            &["planes[0]: normal[1] must be finite"],
        );
        expect_err(
            &replace("offset = 3.0", "offset = inf"),
            &["planes[0]: offset must be finite"],
        );
        // A normal of 1e-40 is valid (an f32 subnormal), but D / |N| overflows f32.
        expect_err(
            &replace(n, "normal = [0.0, 1e-40, 0.0]"),
            &["planes[0]: offset / |normal|"],
        );
        // Hard case: a short normal. The limit is on the plane's distance, |D| / |N|: offset 3
        // with |N| = 1e-20 is 3e20 from the origin (it had been checked before the division).
        expect_err(
            &replace(n, "normal = [0.0, 1e-20, 0.0]"),
            &["planes[0]: offset = 3 with a normal of length 1e-20 puts the plane 3e20"],
        );
        expect_err(
            &replace("offset = 3.0", "offset = 3e18"),
            &["planes[0]: offset = 3e18 with a normal of length 2 puts the plane 1.5e18"],
        );
    }

    const FIELD: &str = "[[generators]]\nkind = \"field\"\ncount = 400\nseed = 3\nmirror_fraction = 0.5\n\
        diffuse_materials = [\"red\"]\nmirror_materials = [1]\nground_material = \"red\"\n";

    #[test]
    fn field_generator_appends_after_inline_spheres_and_adds_ground() {
        let s = load_text(&format!("{}{FIELD}", base())).unwrap();
        assert_eq!(s.spheres.len(), 402);
        assert_eq!(s.spheres.center(0), [0.0, 1.0, 0.0]);
        assert_eq!(s.planes.len(), 2);
        assert_eq!(
            (s.planes.ny[1], s.planes.d[1], s.planes.material[1]),
            (1.0, 0.0, 0)
        );
        assert!(s.spheres.material[2..].iter().all(|&m| m < 2));
        assert!(s.spheres.material[2..].contains(&1));
        // Same file, same spheres.
        assert_eq!(s, load_text(&format!("{}{FIELD}", base())).unwrap());
    }

    #[test]
    fn field_generator_errors_name_the_generator() {
        let with = |from: &str, to: &str| format!("{}{}", base(), FIELD.replacen(from, to, 1));
        let g = "generators[0] (field): ";
        expect_err(
            &with("count = 400", "count = 0"),
            &[&format!("{g}count must be at least 1")],
        );
        let e = expect_err(
            &with("count = 400", "count = 5000000000"),
            &[&format!("{g}count 5000000000")],
        );
        assert!(
            e.contains("would need about") || e.contains("primitive id"),
            "{e}"
        );
        let mf = "mirror_fraction = 0.5";
        expect_err(
            &with(mf, "mirror_fraction = 1.5"),
            &[&format!("{g}mirror_fraction must be in [0, 1]")],
        );
        expect_err(
            &with(mf, "mirror_fraction = nan"),
            &[&format!("{g}mirror_fraction must be finite")],
        );
        let mm = "mirror_materials = [1]";
        expect_err(
            &with(mm, "mirror_materials = []"),
            &[&format!("{g}mirror_materials must not be empty")],
        );
        expect_err(
            &with(mm, "mirror_materials = [7]"),
            &[&format!(
                "{g}mirror_materials[0]: material 7 does not exist"
            )],
        );
        let gm = "ground_material = \"red\"";
        expect_err(
            &with(gm, "ground_material = \"floor\""),
            &[&format!("{g}ground_material"), "\"floor\""],
        );
        let seed = "seed = 3";
        expect_err(
            &with(seed, "seed = 3\nradius_max = 0.6"),
            &[&format!("{g}radius_max must be below spacing/2")],
        );
        expect_err(
            &with(seed, "seed = 3\nradius_min = 0.3\nradius_max = 0.25"),
            &[&format!("{g}radius_max must be at least radius_min")],
        );
        expect_err(
            &with(seed, "seed = 3\nspacing = -1"),
            &[&format!("{g}spacing must be finite and positive")],
        );
        expect_err(
            &with(seed, "seed = 3\ncenter = [inf, 0]"),
            &[&format!("{g}center[0] must be finite")],
        );
        expect_err(&with(seed, "seed = 3\nsize = 3"), &["unknown field `size`"]);
        // The radius defaults scale with spacing.
        let s = load_text(&with(seed, "seed = 3\nspacing = 10.0")).unwrap();
        assert!(s.spheres.r[2..].iter().all(|&r| (2.0..=4.0).contains(&r)));
    }

    #[test]
    fn too_many_spheres_in_total_is_an_error() {
        // Two generators each under the id limit, together over it.
        let half = prim_id::MAX_INDEX as u64 / 2 + 1;
        let big = FIELD.replace("count = 400", &format!("count = {half}"));
        let text = format!("{}{big}{big}", base());
        // Either the memory budget or the id limit stops it before anything is allocated.
        let e = expect_err(&text, &["generators["]);
        assert!(
            e.contains("would need about") || e.contains("primitive id can name"),
            "{e}"
        );
    }

    #[test]
    fn grid_generator_builds_lattice() {
        let grid = "[[generators]]\nkind = \"grid\"\ncounts = [4, 1, 3]\nspacing = 2.0\nradius = 0.5\n\
            origin = [1, 0.5, 0]\nmaterials = [\"red\", \"chrome\"]\n";
        let s = load_text(&format!("{}{grid}", base())).unwrap();
        assert_eq!(s.spheres.len(), 14);
        assert_eq!(s.spheres.center(2), [1.0, 0.5, 0.0]);
        assert_eq!(s.spheres.center(13), [7.0, 0.5, 4.0]);
        let bad_radius = format!(
            "{}{}",
            base(),
            grid.replace("radius = 0.5", "radius = -0.5")
        );
        expect_err(
            &bad_radius,
            &["generators[0] (grid): radius must be finite and positive"],
        );
        expect_err(
            &format!("{}{}", base(), grid.replace("[4, 1, 3]", "[4, 0, 3]")),
            &["generators[0] (grid): counts"],
        );
    }

    #[test]
    fn sphere_lists_resolve_against_base_dir_in_order() {
        let dir = std::env::temp_dir().join(format!("wavetrace-scene-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(
            dir.join("a.txt"),
            "# two spheres\n1 2 3 0.5 1\n\n4 5 6 0.25 0 # trailing\n",
        )
        .unwrap();
        std::fs::write(dir.join("bad.txt"), "1 2 3 0.5 1\n1 2 3 0.5 2\n").unwrap();
        let list = "[[sphere_lists]]\npath = \"a.txt\"\n";
        let text = format!("{}{FIELD}{list}", base());
        let s = load_str(&text, "t.toml", &dir).unwrap();
        // Inline spheres, then lists, then generators.
        assert_eq!(s.spheres.len(), 2 + 2 + 400);
        assert_eq!(s.spheres.center(2), [1.0, 2.0, 3.0]);
        assert_eq!(s.spheres.center(3), [4.0, 5.0, 6.0]);
        assert_eq!(s.spheres.material[2..4], [1, 0]);

        let bad = format!("{}[[sphere_lists]]\npath = \"bad.txt\"\n", base());
        let e = load_str(&bad, "t.toml", &dir).unwrap_err().to_string();
        assert!(
            e.contains("sphere_lists[0]")
                && e.contains("bad.txt:2: material index 2 is out of range"),
            "{e}"
        );
        let missing = format!("{}[[sphere_lists]]\npath = \"nope.txt\"\n", base());
        let e = load_str(&missing, "t.toml", &dir).unwrap_err().to_string();
        assert!(
            e.contains("sphere_lists[0]")
                && e.contains(&dir.join("nope.txt").display().to_string()),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn load_reads_file_and_names_missing_path() {
        let dir = std::env::temp_dir().join(format!("wavetrace-load-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("list.txt"), "0 0 0 1 0\n").unwrap();
        let path = dir.join("s.toml");
        std::fs::write(
            &path,
            format!("{}[[sphere_lists]]\npath = \"list.txt\"\n", base()),
        )
        .unwrap();
        assert_eq!(load(&path).unwrap().spheres.len(), 3);
        std::fs::write(&path, replace("radius = 0.5", "radius = -2")).unwrap();
        let e = load(&path).unwrap_err().to_string();
        assert!(
            e.starts_with(&format!("{}:36:1: spheres[1]", path.display())),
            "{e}"
        );
        let e = load(&dir.join("absent.toml")).unwrap_err();
        assert_eq!(e.exit_code(), 2);
        assert!(
            e.to_string().contains("cannot read scene file")
                && e.to_string().contains("absent.toml"),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn shipped_scenes_load() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes");
        for name in [
            "whitted.toml",
            "hundred_spheres.toml",
            "examples/particles.toml",
        ] {
            let s = load(&dir.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert!(!s.spheres.is_empty(), "{name}");
        }
    }
}
