//! Triangle meshes before they enter the scene: procedural icospheres and tori, Wavefront OBJ
//! files (through `tobj`), the scene-file transform, validation and vertex normals.
//!
//! Everything is computed in f64 and rounded to f32 once, when the mesh is pushed.

use std::path::Path;

use super::budget;
use super::check::{MAX_COORDINATE, shown};
use super::{MeshInfo, Shading, Triangles};

/// The most subdivisions of an icosphere: 20·4⁸ ≈ 1.3 million faces.
pub const MAX_ICOSPHERE_SUBDIVISIONS: u32 = 8;

/// The most segments or rings of a torus (2·4096² ≈ 33 million faces at most).
pub const MAX_TORUS_STEPS: u32 = 4096;

/// A mesh in f64: positions, optional per-vertex normals, faces.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MeshData {
    pub positions: Vec<[f64; 3]>,
    pub normals: Option<Vec<[f64; 3]>>,
    pub faces: Vec<[u32; 3]>,
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn length(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

fn scaled(v: [f64; 3], s: f64) -> [f64; 3] {
    [v[0] * s, v[1] * s, v[2] * s]
}

/// `v / |v|`, or `None` when `v` has no (finite, nonzero) length.
fn unit(v: [f64; 3]) -> Option<[f64; 3]> {
    let len = length(v);
    (len > 0.0 && len.is_finite()).then(|| scaled(v, 1.0 / len))
}

/// The unit face normal of `f`, or `None` for a degenerate (zero-area) face.
pub fn face_normal(positions: &[[f64; 3]], f: [u32; 3]) -> Option<[f64; 3]> {
    let p = f.map(|i| positions[i as usize]);
    unit(cross(sub(p[1], p[0]), sub(p[2], p[0])))
}

/// Vertex normals as the lecture makes them: the normalized average of the unit normals of the
/// faces around each vertex. Degenerate faces contribute nothing; a vertex with no contribution
/// (or whose contributions cancel) gets `None`.
pub fn averaged_normals(positions: &[[f64; 3]], faces: &[[u32; 3]]) -> Vec<Option<[f64; 3]>> {
    let mut sum = vec![[0.0f64; 3]; positions.len()];
    for &f in faces {
        if let Some(n) = face_normal(positions, f) {
            for v in f {
                let s = &mut sum[v as usize];
                for k in 0..3 {
                    s[k] += n[k];
                }
            }
        }
    }
    sum.into_iter().map(unit).collect()
}

/// An icosphere of `radius` about the origin: the icosahedron, each face split into four
/// `subdivisions` times, vertices pushed onto the sphere. Its normals are the exact sphere
/// normals.
pub fn icosphere(subdivisions: u32, radius: f64) -> MeshData {
    let g = (1.0 + 5f64.sqrt()) / 2.0;
    let mut pos: Vec<[f64; 3]> = [
        [-1.0, g, 0.0],
        [1.0, g, 0.0],
        [-1.0, -g, 0.0],
        [1.0, -g, 0.0],
        [0.0, -1.0, g],
        [0.0, 1.0, g],
        [0.0, -1.0, -g],
        [0.0, 1.0, -g],
        [g, 0.0, -1.0],
        [g, 0.0, 1.0],
        [-g, 0.0, -1.0],
        [-g, 0.0, 1.0],
    ]
    .iter()
    .map(|&p| unit(p).expect("icosahedron vertex"))
    .collect();
    let mut faces: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..subdivisions {
        // Each edge's midpoint is made once, so neighbouring faces share it (a closed mesh).
        let mut midpoints = std::collections::HashMap::new();
        let mut mid = |a: u32, b: u32, pos: &mut Vec<[f64; 3]>| {
            *midpoints.entry((a.min(b), a.max(b))).or_insert_with(|| {
                let (pa, pb) = (pos[a as usize], pos[b as usize]);
                let m = [
                    (pa[0] + pb[0]) / 2.0,
                    (pa[1] + pb[1]) / 2.0,
                    (pa[2] + pb[2]) / 2.0,
                ];
                pos.push(unit(m).expect("midpoint of a unit sphere chord"));
                (pos.len() - 1) as u32
            })
        };
        let mut next = Vec::with_capacity(faces.len() * 4);
        for [a, b, c] in faces {
            let ab = mid(a, b, &mut pos);
            let bc = mid(b, c, &mut pos);
            let ca = mid(c, a, &mut pos);
            next.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        faces = next;
    }
    MeshData {
        normals: Some(pos.clone()),
        positions: pos.iter().map(|&p| scaled(p, radius)).collect(),
        faces,
    }
}

/// A torus about the y axis: `segments` steps around the ring of `major_radius`, `rings` steps
/// around the tube of `minor_radius`. Its normals are the exact torus normals.
pub fn torus(major_radius: f64, minor_radius: f64, segments: u32, rings: u32) -> MeshData {
    let tau = std::f64::consts::TAU;
    let mut positions = Vec::with_capacity((segments * rings) as usize);
    let mut normals = Vec::with_capacity(positions.capacity());
    for i in 0..segments {
        let u = tau * i as f64 / segments as f64;
        for j in 0..rings {
            let v = tau * j as f64 / rings as f64;
            let n = [v.cos() * u.cos(), v.sin(), v.cos() * u.sin()];
            let c = [major_radius * u.cos(), 0.0, major_radius * u.sin()];
            positions.push([
                c[0] + minor_radius * n[0],
                minor_radius * n[1],
                c[2] + minor_radius * n[2],
            ]);
            normals.push(n);
        }
    }
    let idx = |i: u32, j: u32| (i % segments) * rings + (j % rings);
    let mut faces = Vec::with_capacity(2 * positions.len());
    for i in 0..segments {
        for j in 0..rings {
            let (a, b, c, d) = (idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1));
            faces.push([a, c, b]);
            faces.push([a, d, c]);
        }
    }
    MeshData {
        positions,
        normals: Some(normals),
        faces,
    }
}

/// Reads a Wavefront OBJ file, triangulating polygons. Every object in the file becomes part of
/// the one mesh. Materials (`mtllib`) are ignored: the scene file gives the material.
pub fn load_obj(path: &Path, max_memory: Option<u64>) -> Result<MeshData, String> {
    // Only regular files, at most their size (`read_regular_file`): a FIFO or a device such as
    // /dev/zero would be read forever.
    let bytes = super::read_regular_file(path)
        .map_err(|e| format!("cannot read OBJ file {}: {e}", path.display()))?;
    parse_obj_within(&bytes, &path.display().to_string(), max_memory)
}

/// Peak bytes `tobj` and the loader hold per triangle while an OBJ file is parsed, beside its
/// text and before the triangles' own [`budget::BYTES_PER_TRIANGLE`]: the indices (`tobj`'s and
/// the mesh's faces) and the vertices. Measured (2026-12-25, AMD EPYC, peak RSS): an OBJ of
/// 49.8 M triangles in long polygon faces reached 1.9 GB before the after-build check refused
/// it, about 38 B a triangle.
pub const OBJ_PARSE_BYTES_PER_TRIANGLE: u64 = 48;

/// Parses OBJ text (what `load_obj` reads); `name` is used in messages. Fuzzed by `fuzz/obj`.
pub fn parse_obj(bytes: &[u8], name: &str) -> Result<MeshData, String> {
    parse_obj_within(bytes, name, None)
}

/// `parse_obj`, refusing a file whose triangles, counted exactly from its face lines before
/// `tobj` reads it, exceed the memory budget (`max_memory`: `--max-memory`). The estimate before
/// reading takes a triangle per [`budget::OBJ_BYTES_PER_TRIANGLE`] bytes of the file, but a long
/// polygon face (`f 1 2 3 1 2 3 …`) makes one per 2 bytes: a 100 MB file of them held 49.8 M
/// triangles where 6.25 M were estimated, and under `ulimit -v` ended in an allocation failure.
fn parse_obj_within(bytes: &[u8], name: &str, max_memory: Option<u64>) -> Result<MeshData, String> {
    // A UTF-8 byte-order mark: `tobj` read `\u{feff}v` as an unknown keyword and dropped the
    // first vertex, shifting every index after it.
    let bytes = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
    let ObjLines { triangles, rewrite } = check_lines(bytes, name)?;
    // The text as `tobj` must see it (`obj_text`): a copy, held beside the file's, where the
    // file's lines need rewriting (`ObjLines::rewrite`). The budget counts both texts (as at
    // most the file's size each) before the copy is made.
    let copies = if rewrite { 2 } else { 1 };
    let need = copies * bytes.len() as u128
        + u128::from(triangles)
            * u128::from(OBJ_PARSE_BYTES_PER_TRIANGLE + budget::BYTES_PER_TRIANGLE);
    if let Some((limit, which)) = budget::budget(max_memory)
        && need > u128::from(limit)
    {
        return Err(format!(
            "OBJ file {name}: its {triangles} triangles would need about {} to read and render \
             ({} B each, beside the file's text), but {which}",
            budget::format_bytes(need),
            OBJ_PARSE_BYTES_PER_TRIANGLE + budget::BYTES_PER_TRIANGLE
        ));
    }
    let copy = rewrite.then(|| obj_text(bytes));
    let bytes = copy.as_deref().unwrap_or(bytes);
    let options = tobj::LoadOptions {
        triangulate: true,
        single_index: true,
        ..Default::default()
    };
    let (models, _materials) =
        tobj::load_obj_buf(&mut std::io::Cursor::new(bytes), &options, |_| {
            Err(tobj::LoadError::OpenFileFailed)
        })
        .map_err(|e| format!("malformed OBJ file {}: {e}", name))?;
    let mut out = MeshData::default();
    let mut normals = Vec::new();
    let mut all_have_normals = true;
    for m in &models {
        let mesh = &m.mesh;
        let base = out.positions.len();
        let count = mesh.positions.len() / 3;
        for k in 0..count {
            let p = &mesh.positions[3 * k..3 * k + 3];
            out.positions.push([p[0] as f64, p[1] as f64, p[2] as f64]);
        }
        if mesh.normals.len() == mesh.positions.len() {
            for k in 0..count {
                let n = &mesh.normals[3 * k..3 * k + 3];
                normals.push([n[0] as f64, n[1] as f64, n[2] as f64]);
            }
        } else {
            all_have_normals = false;
        }
        for (f, tri) in mesh.indices.chunks(3).enumerate() {
            if tri.len() != 3 {
                return Err(format!(
                    "OBJ file {}: object \"{}\" has a face with {} vertices after triangulation",
                    name,
                    m.name,
                    tri.len()
                ));
            }
            let mut face = [0u32; 3];
            for (k, &v) in tri.iter().enumerate() {
                if v as usize >= count {
                    return Err(format!(
                        "OBJ file {}: face {f} of object \"{}\" uses vertex {} but the object has {count}",
                        name,
                        m.name,
                        v as u64 + 1,
                    ));
                }
                face[k] = (base + v as usize) as u32;
            }
            out.faces.push(face);
        }
    }
    if out.faces.is_empty() {
        return Err(format!("OBJ file {} has no faces", name));
    }
    if all_have_normals {
        out.normals = Some(normals);
    }
    Ok(out)
}

/// Refuses, naming its line, what `tobj` would refuse without a line (its messages are "face
/// parse error", "position parse error", "read error" and the like), and what it would read
/// without complaint but the tracer cannot draw:
/// - a line that is not UTF-8 (`tobj`: "read error");
/// - a vertex (`v`) without three numbers, or with a count of values OBJ does not have (three,
///   four with `w`, or six with a colour), a `w` of 0, a texture coordinate (`vt`) without two
///   numbers, a normal (`vn`) without three;
/// - a vertex or normal coordinate that is not a finite f32 (`nan`, `inf`, or `1e39`, which
///   `tobj` reads as inf; a vertex's after its division by `w`);
/// - a face (`f`) word that is not a vertex reference (`v`, `v/vt`, `v//vn`, `v/vt/vn`), a
///   vertex index of 0, an index that counts back past the start of its list, or a positive
///   one past the end of its list when its object ends (`tobj` resolves them then); texture
///   and normal indices only where `tobj` uses them;
/// - a face with fewer than three vertices (`tobj` turns `f 1 2` into a triangle with a
///   repeated vertex, which renders as nothing).
///
/// Reads the lines as `tobj` reads the text it is given (`obj_text`, `obj_lines`): a comment
/// (`#` to the end of the line) cut off, a vertex's colour, polylines and material lines left
/// out.
fn check_lines(bytes: &[u8], name: &str) -> Result<ObjLines, String> {
    let mut rewrite = cr_only(bytes);
    // Per list (positions, texture coordinates, normals): entries so far, and the largest
    // positive index the current object's faces use, with its line.
    let mut counts = [0usize; 3];
    let mut used: [Option<(usize, usize)>; 3] = [None; 3];
    // Per list, the first negative index of the object that counts back past the list's start
    // (its line, how far back, and the entries before it): an error for positions at once, for
    // texture coordinates and normals where the file has some when the object ends.
    let mut back: [Option<(usize, usize, usize)>; 3] = [None; 3];
    let mut object_has_faces = false;
    let mut triangles = 0u64;
    // Positive indices are resolved against the lists as they stand when the object ends.
    let what = ["vertex", "texture coordinate", "normal"];
    let check_used = |used: &mut [Option<(usize, usize)>; 3],
                      back: &mut [Option<(usize, usize, usize)>; 3],
                      counts: &[usize; 3]| {
        for list in 0..3 {
            let n = counts[list];
            // `tobj` ignores texture and normal indices where the file has none of them.
            let (u, b) = (used[list].take(), back[list].take());
            if list > 0 && n == 0 {
                continue;
            }
            if let Some((index, line)) = u
                && index > n
            {
                return Err(format!(
                    "OBJ file {name}:{line}: a face refers to {} {index}, but there are {n} by \
                     the end of its object",
                    what[list]
                ));
            }
            if let Some((line, steps, before)) = b {
                return Err(format!(
                    "OBJ file {name}:{line}: a face counts back {steps} {}s, but {before} \
                     precede it",
                    what[list]
                ));
            }
        }
        Ok(())
    };
    for (k, line) in obj_lines(bytes).enumerate() {
        let at = k + 1;
        let Ok(text) = std::str::from_utf8(line) else {
            return Err(format!("OBJ file {name}:{at}: the line is not UTF-8 text"));
        };
        let line_text = text;
        let (text, comment) = match text.split_once('#') {
            Some((text, _)) => (text, true),
            None => (text, false),
        };
        rewrite |= comment && !text.trim().is_empty();
        let mut words = text.split_whitespace();
        let keyword = words.next();
        let values: Vec<&str> = words.collect();
        let numbers = |what: &str, n: usize| -> Result<Vec<f32>, String> {
            let parsed: Vec<f32> = values
                .iter()
                .take(n)
                .map_while(|w| w.parse().ok())
                .collect();
            if parsed.len() < n {
                return Err(format!(
                    "OBJ file {name}:{at}: a {what} needs {n} numbers, found `{}`",
                    values.join(" ")
                ));
            }
            Ok(parsed)
        };
        let finite = |what: &str, coordinates: &[f32], words: &[&str]| -> Result<(), String> {
            match coordinates.iter().position(|c| !c.is_finite()) {
                Some(i) => Err(format!(
                    "OBJ file {name}:{at}: a {what} coordinate is not a finite number within \
                     f32 range: `{}`",
                    words[i.min(words.len() - 1)]
                )),
                None => Ok(()),
            }
        };
        match keyword {
            Some("v") => {
                let xyz = numbers("vertex", 3)?;
                finite("vertex", &xyz, &values)?;
                match values.len() {
                    3 => {}
                    6 => rewrite = true,
                    4 => {
                        let w: f32 = values[3].parse().map_err(|_| {
                            format!(
                                "OBJ file {name}:{at}: a vertex's w is not a number: `{}`",
                                values[3]
                            )
                        })?;
                        if w == 0.0 {
                            return Err(format!("OBJ file {name}:{at}: a vertex's w is 0"));
                        }
                        if !w.is_finite() {
                            return Err(format!(
                                "OBJ file {name}:{at}: a vertex's w is not a finite number: `{}`",
                                values[3]
                            ));
                        }
                        // `tobj` divides the coordinates by `w`.
                        if xyz.iter().any(|c| !(c / w).is_finite()) {
                            return Err(format!(
                                "OBJ file {name}:{at}: a vertex coordinate divided by its w \
                                 (`{}`) is beyond f32's range",
                                values[3]
                            ));
                        }
                    }
                    n => {
                        return Err(format!(
                            "OBJ file {name}:{at}: a vertex has {n} values; OBJ's are x y z, \
                             x y z w, or x y z r g b"
                        ));
                    }
                }
                counts[0] += 1;
            }
            Some("vt") => {
                numbers("texture coordinate", 2)?;
                counts[1] += 1;
            }
            Some("vn") => {
                let n = numbers("normal", 3)?;
                finite("normal", &n, &values)?;
                counts[2] += 1;
            }
            Some("f") => {
                for word in &values {
                    let bad = |why: &str| {
                        format!("OBJ file {name}:{at}: `{word}` is not a vertex reference: {why}")
                    };
                    let parts: Vec<&str> = word.split('/').collect();
                    // `tobj` skips empty parts, so `1/1/1/` is `1/1/1`.
                    if parts.iter().skip(3).any(|p| !p.is_empty()) {
                        return Err(bad("it has more than v/vt/vn"));
                    }
                    if parts[0].is_empty() {
                        return Err(bad("it has no vertex index"));
                    }
                    for (list, part) in parts.iter().enumerate().take(3) {
                        if part.is_empty() {
                            continue;
                        }
                        let index: isize = part.parse().map_err(|_| {
                            let digits = part.trim_start_matches(['+', '-']);
                            if !digits.is_empty() && digits.bytes().all(|b| b.is_ascii_digit()) {
                                bad("the index is too large")
                            } else {
                                bad("its indices must be whole numbers (v, v/vt, v//vn or v/vt/vn)")
                            }
                        })?;
                        // `tobj` resolves an index `i` to `i − 1`, and a negative one to the
                        // list's length so far plus `i`. Where that is −1 (an index of 0, or
                        // one that counts back one past the start) it is its "no index": an
                        // error for a vertex, ignored for a texture coordinate or normal.
                        let resolved = if index < 0 {
                            counts[list] as isize + index
                        } else {
                            index - 1
                        };
                        if list == 0 && index == 0 {
                            return Err(bad("OBJ counts from 1 (or from −1 backwards)"));
                        }
                        if resolved == -1 && list > 0 {
                            continue;
                        }
                        if resolved < 0 {
                            let steps = index.unsigned_abs();
                            if list == 0 {
                                return Err(format!(
                                    "OBJ file {name}:{at}: a face counts back {steps} vertices, \
                                     but {} precede it",
                                    counts[0]
                                ));
                            }
                            if back[list].is_none() {
                                back[list] = Some((at, steps, counts[list]));
                            }
                        } else if used[list].is_none_or(|(u, _)| index as usize > u) {
                            used[list] = Some((index as usize, at));
                        }
                    }
                }
                if values.len() < 3 {
                    return Err(format!(
                        "OBJ file {name}:{at}: a face needs at least 3 vertices, found {}",
                        values.len()
                    ));
                }
                triangles += values.len() as u64 - 2;
                object_has_faces = true;
            }
            // A polyline has no surface: left out of the text `tobj` is given, which made
            // `l 1 2 3 4` a filled quad and refused `l` alone ("invalid polygon").
            Some("l") => rewrite = true,
            // Materials come from the scene file: `usemtl` and `mtllib` are left out where a
            // `usemtl` has no name by `tobj`'s reading (the text after its first space), which
            // it refuses ("material parse error": `usemtl`, `usemtl\tred`).
            Some("usemtl")
                if line_text
                    .split_once(' ')
                    .is_none_or(|(_, m)| m.trim().is_empty()) =>
            {
                rewrite = true;
            }
            // A new object or group ends the one before, if it has faces (as `tobj` does).
            Some("o" | "g") if object_has_faces => {
                check_used(&mut used, &mut back, &counts)?;
                object_has_faces = false;
            }
            _ => {}
        }
    }
    check_used(&mut used, &mut back, &counts)?;
    Ok(ObjLines { triangles, rewrite })
}

/// What `check_lines` found in an OBJ file's lines.
struct ObjLines {
    /// The triangles its faces make (a face of `n` vertices makes `n − 2`).
    triangles: u64,
    /// Whether `tobj` must be given other text than the file's (`obj_text`): some line has a
    /// comment after its first word (`f 1 2 3 # a face`: `tobj` takes it for more values, "face
    /// parse error", or for a vertex "color parse error"); the lines end in CR alone
    /// (`cr_only`); a vertex has a colour (`v x y z r g b`: `tobj` refuses a file where some
    /// vertices have one and others not, "face vertex color index out of bounds", and the
    /// tracer does not use them; the scene file gives the material); or the file has a
    /// polyline (`l`) or a `usemtl` without a name. Whole-line comments `tobj` skips itself.
    rewrite: bool,
}

/// The lines of OBJ text, as `tobj` reads them: split at `\n` (a `\r` before it is whitespace
/// to `tobj`, as to us). A file without any `\n` but with a `\r` (old Mac files, which `tobj`
/// read as one line: "color parse error") is split at `\r` instead, and rewritten for `tobj`
/// (`ObjLines::rewrite`).
fn obj_lines(bytes: &[u8]) -> std::slice::Split<'_, u8, impl FnMut(&u8) -> bool> {
    let end = if cr_only(bytes) { b'\r' } else { b'\n' };
    bytes.split(move |&b| b == end)
}

/// Whether OBJ text has its lines ended by CR alone: a `\r` and no `\n` (see `obj_lines`).
fn cr_only(bytes: &[u8]) -> bool {
    !bytes.contains(&b'\n') && bytes.contains(&b'\r')
}

/// The file's text as `tobj` is given it where `ObjLines::rewrite` says so: every comment cut
/// off, every vertex's colour left out, polylines (`l`) and material lines (`usemtl`,
/// `mtllib`) left out (as empty lines, so that the lines keep their numbers), and every line
/// ended by `\n`. Words are split as `tobj` splits them (`str::split_whitespace`).
fn obj_text(bytes: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(bytes.len());
    for (k, line) in obj_lines(bytes).enumerate() {
        if k > 0 {
            out.push(b'\n');
        }
        let line = String::from_utf8_lossy(line);
        let line = line.split('#').next().unwrap_or("");
        let words: Vec<&str> = line.split_whitespace().collect();
        match words.first().copied() {
            Some("v") if words.len() == 7 => out.extend_from_slice(words[..4].join(" ").as_bytes()),
            Some("l" | "usemtl" | "mtllib") => {}
            _ => out.extend_from_slice(line.as_bytes()),
        }
    }
    out
}

/// The scene file's transform: uniform `scale`, then `rotate` (degrees about x, then y, then z,
/// so `R = Rz·Ry·Rx`), then `translate`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transform {
    pub translate: [f64; 3],
    pub scale: f64,
    pub rotate_deg: [f64; 3],
}

impl Transform {
    fn rotate(&self, v: [f64; 3]) -> [f64; 3] {
        let [rx, ry, rz] = self.rotate_deg.map(f64::to_radians);
        let (s, c) = rx.sin_cos();
        let v = [v[0], c * v[1] - s * v[2], s * v[1] + c * v[2]];
        let (s, c) = ry.sin_cos();
        let v = [c * v[0] + s * v[2], v[1], -s * v[0] + c * v[2]];
        let (s, c) = rz.sin_cos();
        [c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]]
    }

    fn point(&self, p: [f64; 3]) -> [f64; 3] {
        let r = self.rotate(scaled(p, self.scale));
        [
            r[0] + self.translate[0],
            r[1] + self.translate[1],
            r[2] + self.translate[2],
        ]
    }
}

/// Validates `mesh`, transforms it, makes its vertex normals (smooth shading) and appends it to
/// `out`. Errors name the offending vertex or face; the caller adds the file and item.
pub fn push(
    out: &mut Triangles,
    mesh: &MeshData,
    transform: &Transform,
    info: MeshInfo,
) -> Result<(), String> {
    let n = mesh.positions.len();
    for (f, face) in mesh.faces.iter().enumerate() {
        if let Some(&v) = face.iter().find(|&&v| v as usize >= n) {
            return Err(format!(
                "face {f} uses vertex index {v}, but the mesh has {n} vertices"
            ));
        }
    }
    let mut positions = Vec::with_capacity(n);
    for (k, &p) in mesh.positions.iter().enumerate() {
        if p.iter().any(|c| !c.is_finite()) {
            return Err(format!("vertex {k} is not finite: {p:?}"));
        }
        let q = transform.point(p);
        // The limit every point of a scene has (`check::MAX_COORDINATE`): beyond it the kernels'
        // squares overflow f32 and the triangle vanishes from the packet path.
        if let Some(c) = q.iter().find(|c| !(c.abs() <= MAX_COORDINATE)) {
            return Err(format!(
                "vertex {k} reaches {} after the transform: the tracer squares distances in \
                 f32, so keep every vertex within {MAX_COORDINATE:e} of the origin",
                shown(*c)
            ));
        }
        positions.push(q.map(|c| c as f32));
    }
    let normals = match info.shading {
        Shading::Flat => None,
        Shading::Smooth => {
            let world: Vec<[f64; 3]> = positions.iter().map(|p| p.map(|c| c as f64)).collect();
            let averaged = averaged_normals(&world, &mesh.faces);
            let mut normals = Vec::with_capacity(n);
            for k in 0..n {
                let given = match &mesh.normals {
                    Some(given) => {
                        let g = given[k];
                        if g.iter().any(|c| !c.is_finite()) {
                            return Err(format!("vertex normal {k} is not finite: {g:?}"));
                        }
                        unit(transform.rotate(g))
                    }
                    None => None,
                };
                // A zero-length given normal, or none, falls back to the averaged one; a vertex
                // of degenerate faces only gets +z (never read by a face with area).
                let v = given.or(averaged[k]).unwrap_or([0.0, 0.0, 1.0]);
                normals.push(v.map(|c| c as f32));
            }
            Some(normals)
        }
    };
    out.push_mesh(&positions, normals.as_deref(), &mesh.faces, info);
    Ok(())
}

impl Transform {
    pub const IDENTITY: Transform = Transform {
        translate: [0.0; 3],
        scale: 1.0,
        rotate_deg: [0.0; 3],
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every OBJ line `tobj` refuses without a line ("face parse error", "position parse
    /// error", "read error", "face vertex out of bounds", …) is refused here with its line.
    #[test]
    fn malformed_obj_lines_are_refused_with_their_line() {
        let tri = "v 0 0 0\nv 1 0 0\nv 0 1 0\n";
        for (tail, want) in [
            ("f 1 2 zero\n", "m.obj:4: `zero` is not a vertex reference"),
            (
                "f 1 2 0\n",
                "m.obj:4: `0` is not a vertex reference: OBJ counts from 1",
            ),
            (
                "f 1/1/1/1 2 3\n",
                "m.obj:4: `1/1/1/1` is not a vertex reference: it has more",
            ),
            (
                "f //1 2 3\n",
                "m.obj:4: `//1` is not a vertex reference: it has no vertex index",
            ),
            (
                "f 1 2 7\n",
                "m.obj:4: a face refers to vertex 7, but there are 3 by the end",
            ),
            (
                "f -1 -2 -4\n",
                "m.obj:4: a face counts back 4 vertices, but 3 precede it",
            ),
            (
                "vt 0 0\nf 1/2 2/1 3/1\n",
                "m.obj:5: a face refers to texture coordinate 2",
            ),
            // −2 with one normal would be `tobj`'s "no index" (ignored); −3 is out of bounds.
            (
                "vn 0 0 1\nf 1//-3 2//1 3//1\n",
                "m.obj:5: a face counts back 3 normals",
            ),
            (
                "v 1 2\nf 1 2 3\n",
                "m.obj:4: a vertex needs 3 numbers, found `1 2`",
            ),
            ("v 1 2 3 4 5\nf 1 2 3\n", "m.obj:4: a vertex has 5 values"),
            ("v 1 2 3 0\nf 1 2 3\n", "m.obj:4: a vertex's w is 0"),
            (
                "v 1 2 3 w\nf 1 2 3\n",
                "m.obj:4: a vertex's w is not a number: `w`",
            ),
            (
                "v 3e38 0 0 0.1\nf 1 2 3\n",
                "m.obj:4: a vertex coordinate divided by its w",
            ),
            (
                "vt 0.5\nf 1 2 3\n",
                "m.obj:4: a texture coordinate needs 2 numbers",
            ),
            (
                "vn 0 1\nf 1 2 3\n",
                "m.obj:4: a normal needs 3 numbers, found `0 1`",
            ),
            (
                "f 1 2\n",
                "m.obj:4: a face needs at least 3 vertices, found 2",
            ),
            (
                "v 1 2 3 nan\nf 1 2 3\n",
                "m.obj:4: a vertex's w is not a finite number: `nan`",
            ),
            (
                "f 1 2 99999999999999999999\n",
                "is not a vertex reference: the index is too large",
            ),
            (
                "vt 0 0\nf 1/-3 2/1 3/1\n",
                "m.obj:5: a face counts back 3 texture coordinates",
            ),
        ] {
            let e = parse_obj(format!("{tri}{tail}").as_bytes(), "m.obj").expect_err(want);
            assert!(e.contains(want), "{want:?} not in {e:?}");
        }
        let e = parse_obj(b"v 0 0 0\nv 1 0 0\nv 0 1 0\n\xe9\nf 1 2 3\n", "m.obj").unwrap_err();
        assert!(e.contains("m.obj:4: the line is not UTF-8 text"), "{e}");
    }

    /// `tobj` resolves a face's positive indices when its object ends, so a face may use a
    /// vertex given after it in the same object, but not one of a later object.
    #[test]
    fn obj_indices_are_resolved_when_their_object_ends() {
        let later = parse_obj(b"v 0 0 0\nv 1 0 0\nf 1 2 3\nv 0 1 0\n", "m.obj").unwrap();
        assert_eq!(later.faces, vec![[0, 1, 2]]);
        let e = parse_obj(
            b"o a\nv 0 0 0\nv 1 0 0\nf 1 2 3\no b\nv 0 1 0\nf 1 2 3\n",
            "m.obj",
        )
        .unwrap_err();
        assert!(
            e.contains("m.obj:4: a face refers to vertex 3, but there are 2"),
            "{e}"
        );
        // Texture and normal indices are not used where the file has none of them, nor where
        // `tobj` resolves them to its "no index" (0, or one back past the start), and empty
        // parts are skipped (`1/1/1/`).
        for faces in [
            "f 1/9 2/-9 3//9",
            "f 1/0 2/0 3/0",
            "vt 0 0\nf 1/0/0 2/0/0 3/0/0",
            "vt 0 0\nf 1/-2 2/-2 3/-2",
            "vt 0 0\nvn 0 0 1\nf 1/1/1/ 2/1/1/ 3/1/1/",
            "f 1/// 2/// 3///",
        ] {
            let text = format!("v 0 0 0\nv 1 0 0\nv 0 1 0\n{faces}\n");
            let m = parse_obj(text.as_bytes(), "m.obj").unwrap_or_else(|e| panic!("{faces}: {e}"));
            assert_eq!(m.faces, vec![[0, 1, 2]], "{faces}");
        }
    }

    /// The same mesh with CR-only line ends (old Mac files, which `tobj` read as one line:
    /// "color parse error"), CRLF ends, trailing comments, a colour on some vertices (which
    /// `tobj` refused as "face vertex color index out of bounds"; the tracer uses none), a
    /// byte-order mark, polylines, and material lines without a name.
    #[test]
    fn obj_line_ends_comments_and_vertex_colours_read_as_plain_lines() {
        let plain = parse_obj(b"v 0 0 0\nv 2 0 0\nv 0 2 0\nv 2 2 0\nf 1 2 3 4\n", "m.obj").unwrap();
        for text in [
            &b"v 0 0 0\rv 2 0 0\rv 0 2 0\rv 2 2 0\rf 1 2 3 4\r"[..],
            b"v 0 0 0\r\nv 2 0 0\r\nv 0 2 0\r\nv 2 2 0\r\nf 1 2 3 4\r\n",
            b"v 0 0 0 # o\nv 2 0 0\nv 0 2 0\nv 2 2 0\nf 1 2 3 4 # quad\n",
            b"v 0 0 0 1 0 0\nv 2 0 0\nv 0 2 0 0 1 0\nv 2 2 0\nf 1 2 3 4\n",
            b"v 0 0 0 1\nv 4 0 0 2\nv 0 2 0\nv 2 2 0\nf 1 2 3 4\n",
            // Vertex colours split by a vertical tab (whitespace to `tobj` too).
            b"v 0 0 0 1 0 0\nv 2 0 0\nv 0 2 0 0.5\x0b0.5\x0b0.5\nv 2 2 0\nf 1 2 3 4\n",
            // A byte-order mark (`tobj` took `\u{feff}v` for an unknown keyword).
            b"\xEF\xBB\xBFv 0 0 0\nv 2 0 0\nv 0 2 0\nv 2 2 0\nf 1 2 3 4\n",
            // Polylines have no surface (`tobj` had made `l 1 2 3 4` a filled quad).
            b"v 0 0 0\nv 2 0 0\nv 0 2 0\nv 2 2 0\nl 1 2 3 4\nl\nf 1 2 3 4\n",
            // Material lines are the scene file's business, named or not.
            b"mtllib m.mtl\nv 0 0 0\nv 2 0 0\nv 0 2 0\nv 2 2 0\nusemtl\nusemtl\tred\nf 1 2 3 4\n",
        ] {
            let m = parse_obj(text, "m.obj").unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(
                m.positions,
                plain.positions,
                "{}",
                String::from_utf8_lossy(text)
            );
            assert_eq!(m.faces, plain.faces);
        }
        // A CR-only file's lines are numbered as an editor shows them, and so are those of a
        // file whose lines end in CR CR LF (as `grep -n` counts them).
        for text in [
            &b"v 0 0 0\rv 2 0 0\rv 0 2 0\rf 1 2\r"[..],
            b"v 0 0 0\r\r\nv 2 0 0\r\r\nv 0 2 0\r\r\nf 1 2\r\r\n",
        ] {
            let e = parse_obj(text, "m.obj").unwrap_err();
            assert!(
                e.contains("m.obj:4: a face needs at least 3 vertices"),
                "{e}"
            );
        }
    }

    /// The memory budget counts the rewritten copy of a file (`obj_text`) beside its text.
    #[test]
    fn obj_budget_counts_the_rewritten_copy() {
        let blank = "\n".repeat(100_000);
        let plain = format!("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n{blank}");
        let commented = format!("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3 #\n{blank}");
        let once = plain.len() as u64
            + OBJ_PARSE_BYTES_PER_TRIANGLE
            + super::super::budget::BYTES_PER_TRIANGLE;
        // Without a comment the file's text is held once, and fits.
        assert!(parse_obj_within(plain.as_bytes(), "m.obj", Some(once + 1000)).is_ok());
        let e = parse_obj_within(commented.as_bytes(), "m.obj", Some(once + 1000)).unwrap_err();
        assert!(e.contains("--max-memory"), "{e}");
    }

    #[test]
    fn icosphere_is_closed_every_edge_shared_by_two_faces() {
        for s in 0..3 {
            let m = icosphere(s, 1.0);
            assert_eq!(m.faces.len(), 20 * 4usize.pow(s));
            let mut edges = std::collections::HashMap::new();
            for f in &m.faces {
                for k in 0..3 {
                    let (a, b) = (f[k], f[(k + 1) % 3]);
                    *edges.entry((a.min(b), a.max(b))).or_insert(0) += 1;
                }
            }
            assert!(edges.values().all(|&c| c == 2), "subdivisions {s}");
        }
    }

    #[test]
    fn icosphere_faces_wind_outwards() {
        let m = icosphere(1, 2.0);
        for &f in &m.faces {
            let n = face_normal(&m.positions, f).unwrap();
            let c = m.positions[f[0] as usize];
            assert!(n[0] * c[0] + n[1] * c[1] + n[2] * c[2] > 0.0);
        }
    }

    #[test]
    fn averaged_normals_skip_degenerate_faces_and_never_nan() {
        let pos = vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [2.0, 0.0, 0.0],
        ];
        // Face 1 is degenerate (collinear); vertex 3 only belongs to it.
        let n = averaged_normals(&pos, &[[0, 1, 2], [0, 1, 3]]);
        assert_eq!(n[0], Some([0.0, 0.0, 1.0]));
        assert_eq!(n[3], None);
        let mut t = Triangles::default();
        let info = MeshInfo {
            material: 0,
            shading: Shading::Smooth,
        };
        let mesh = MeshData {
            positions: pos,
            normals: None,
            faces: vec![[0, 1, 2], [0, 1, 3]],
        };
        push(&mut t, &mesh, &Transform::IDENTITY, info).unwrap();
        assert!(t.nx.iter().chain(&t.ny).chain(&t.nz).all(|c| c.is_finite()));
    }

    #[test]
    fn transform_scales_then_rotates_x_y_z_then_translates() {
        let t = Transform {
            translate: [1.0, 2.0, 3.0],
            scale: 2.0,
            rotate_deg: [90.0, 90.0, 0.0],
        };
        // (1,0,0)·2 = (2,0,0); Rx(90) keeps it; Ry(90) maps x to −z.
        let p = t.point([1.0, 0.0, 0.0]);
        let want = [1.0, 2.0, 1.0];
        for k in 0..3 {
            assert!((p[k] - want[k]).abs() < 1e-12, "{p:?}");
        }
        // (0,1,0): Rx(90) maps y to z; Ry(90) maps z to x.
        let q = t.point([0.0, 1.0, 0.0]);
        let want = [3.0, 2.0, 3.0];
        for k in 0..3 {
            assert!((q[k] - want[k]).abs() < 1e-12, "{q:?}");
        }
    }
}
