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
    let triangles = check_lines(bytes, name)?;
    // `tobj` reads a comment after a line's values (`f 1 2 3 # a face`) as more values: "face
    // parse error", or for a vertex "color parse error". Such comments are cut off first (in a
    // copy, made only when there are any); whole-line comments `tobj` skips itself.
    let uncommented;
    let bytes = if has_trailing_comments(bytes) {
        uncommented = without_comments(bytes);
        &uncommented[..]
    } else {
        bytes
    };
    let need = bytes.len() as u128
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

/// Refuses, naming its line, what `tobj` would read without complaint but the tracer cannot
/// draw: a face line (`f ...`) with fewer than three vertices (`tobj` turns `f 1 2` into a
/// triangle with a repeated vertex, which renders as nothing), and a vertex or normal (`v`, `vn`)
/// coordinate that is not a finite f32 (`nan`, `inf`, or `1e39`, which `tobj` reads as inf).
///
/// Returns the triangles the face lines make (a face of `n` vertices makes `n − 2`).
fn check_lines(bytes: &[u8], name: &str) -> Result<u64, String> {
    let mut triangles = 0u64;
    for (k, line) in bytes.split(|&b| b == b'\n').enumerate() {
        let mut words = line
            .split(|b| b.is_ascii_whitespace())
            .filter(|w| !w.is_empty())
            .take_while(|w| w[0] != b'#');
        let keyword = words.next();
        if keyword == Some(b"f".as_slice()) {
            let vertices = words.count();
            if vertices < 3 {
                return Err(format!(
                    "OBJ file {name}:{}: a face needs at least 3 vertices, found {vertices}",
                    k + 1
                ));
            }
            triangles += vertices as u64 - 2;
        } else if keyword == Some(b"v".as_slice()) || keyword == Some(b"vn".as_slice()) {
            // A word that is not a number at all is `tobj`'s to refuse.
            let what = if keyword == Some(b"v".as_slice()) {
                "vertex"
            } else {
                "normal"
            };
            for w in words.take(3) {
                let x = std::str::from_utf8(w)
                    .ok()
                    .and_then(|t| t.parse::<f64>().ok());
                if x.is_some_and(|x| !(x as f32).is_finite()) {
                    return Err(format!(
                        "OBJ file {name}:{}: a {what} coordinate is not a finite number within \
                         f32 range: `{}`",
                        k + 1,
                        String::from_utf8_lossy(w)
                    ));
                }
            }
        }
    }
    Ok(triangles)
}

/// Whether some line of OBJ text has a `#` after its first word.
fn has_trailing_comments(bytes: &[u8]) -> bool {
    bytes.split(|&b| b == b'\n').any(|line| {
        let start = line.iter().position(|b| !b.is_ascii_whitespace());
        start.is_some_and(|i| line[i] != b'#' && line[i..].contains(&b'#'))
    })
}

/// OBJ text with every comment (`#` to the end of its line) removed, the lines kept.
fn without_comments(bytes: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(bytes.len());
    for (k, line) in bytes.split(|&b| b == b'\n').enumerate() {
        if k > 0 {
            out.push(b'\n');
        }
        let end = line.iter().position(|&b| b == b'#').unwrap_or(line.len());
        out.extend_from_slice(&line[..end]);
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
