//! The in-memory scene: SoA geometry, materials, lights, camera and render settings.
//!
//! `load` is the one loading path: it reads and parses a file once (`file`: the TOML shapes and
//! their builder), checks the memory `budget`, and builds with `generate` (procedural sets),
//! `sphere_list` (plain-text particle files) and `mesh`. Everything here is already validated:
//! finite, positive radii, material indices in range, unit plane normals.

pub mod budget;
pub(crate) mod check;
pub mod elements;
pub mod file;
pub mod generate;
pub mod light_check;
pub mod load;
pub mod mesh;
pub mod particles;
pub mod sphere_list;

pub use file::load_str;
pub use load::load;
// A scene carries its render settings; the knobs themselves are defined in `render::policy`.
pub use crate::render::policy::{ApproxMath, OffsetMode, Settings, SphereFormula};

/// Reads a whole input file, refusing anything that is not a regular file (a FIFO or a device
/// such as /dev/zero would otherwise be read forever). `what` names the file in messages.
pub(crate) fn read_input_file(path: &std::path::Path, what: &str) -> crate::error::Result<Vec<u8>> {
    read_regular_file(path).map_err(|e| {
        crate::error::Error::input(format!("cannot read {what} {}: {e}", path.display()))
    })
}

/// The bytes of the regular file at `path`, at most as many as its size says: the memory budget
/// was checked against that size, so a file that holds more (one in /proc, whose size reads as
/// 0: `/proc/self/pagemap` holds about 256 GB) is refused once it has, instead of read on.
/// The error is the reason alone; the caller names the file.
pub(crate) fn read_regular_file(path: &std::path::Path) -> Result<Vec<u8>, String> {
    use std::io::Read;
    let meta = std::fs::metadata(path).map_err(|e| e.to_string())?;
    if !meta.is_file() {
        return Err("not a regular file".into());
    }
    let size = meta.len();
    let mut bytes = Vec::with_capacity(usize::try_from(size).unwrap_or(0));
    std::fs::File::open(path)
        .and_then(|f| f.take(size.saturating_add(1)).read_to_end(&mut bytes))
        .map_err(|e| e.to_string())?;
    if bytes.len() as u64 > size {
        return Err(format!(
            "it holds more than the {size} bytes its size says (a file whose size is not known \
             beforehand, such as one in /proc, cannot be read)"
        ));
    }
    Ok(bytes)
}

/// The largest accepted image side, in pixels.
pub const MAX_RESOLUTION: u32 = 16384;

/// Primitive ids carry their kind in the top two bits, so one `u32` names any primitive.
pub mod prim_id {
    pub const KIND_SHIFT: u32 = 30;
    pub const INDEX_MASK: u32 = (1 << KIND_SHIFT) - 1;
    pub const SPHERE: u32 = 0;
    pub const PLANE: u32 = 1 << KIND_SHIFT;
    pub const TRIANGLE: u32 = 2 << KIND_SHIFT;
    /// No primitive: the ray missed.
    pub const MISS: u32 = u32::MAX;
    /// The most primitives of one kind an id can name.
    pub const MAX_INDEX: usize = INDEX_MASK as usize;
}

/// Spheres as structure-of-arrays. After the BVH build they are in leaf order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Spheres {
    pub cx: Vec<f32>,
    pub cy: Vec<f32>,
    pub cz: Vec<f32>,
    pub r: Vec<f32>,
    pub material: Vec<u32>,
    /// Per-sphere colour (red, green, blue), multiplying the material's colour; empty unless some
    /// sphere has one (then a sphere without one holds 1, 1, 1, which leaves its material as is).
    pub rgb: [Vec<f32>; 3],
}

impl Spheres {
    pub fn len(&self) -> usize {
        self.r.len()
    }

    pub fn is_empty(&self) -> bool {
        self.r.is_empty()
    }

    pub fn with_capacity(n: usize) -> Self {
        Spheres {
            cx: Vec::with_capacity(n),
            cy: Vec::with_capacity(n),
            cz: Vec::with_capacity(n),
            r: Vec::with_capacity(n),
            material: Vec::with_capacity(n),
            rgb: Default::default(),
        }
    }

    pub fn push(&mut self, center: [f32; 3], radius: f32, material: u32) {
        if self.has_colors() {
            for c in &mut self.rgb {
                c.push(1.0);
            }
        }
        self.cx.push(center[0]);
        self.cy.push(center[1]);
        self.cz.push(center[2]);
        self.r.push(radius);
        self.material.push(material);
    }

    /// `push` with a per-sphere colour; the first one creates the colour arrays, white (the
    /// identity) for the spheres before it.
    pub fn push_colored(&mut self, center: [f32; 3], radius: f32, material: u32, rgb: [f32; 3]) {
        for k in 0..3 {
            self.rgb[k].resize(self.r.len(), 1.0);
            self.rgb[k].push(rgb[k]);
        }
        self.cx.push(center[0]);
        self.cy.push(center[1]);
        self.cz.push(center[2]);
        self.r.push(radius);
        self.material.push(material);
    }

    /// Whether the spheres carry per-sphere colours.
    #[inline]
    pub fn has_colors(&self) -> bool {
        !self.rgb[0].is_empty()
    }

    /// The colour sphere `i` is shaded with: its material's colour `base`, times its own colour if
    /// it has one. In f32, so that the packet and reference paths share the product bit for bit.
    #[inline]
    pub fn tint(&self, i: usize, base: [f32; 3]) -> [f32; 3] {
        if self.has_colors() {
            [
                base[0] * self.rgb[0][i],
                base[1] * self.rgb[1][i],
                base[2] * self.rgb[2][i],
            ]
        } else {
            base
        }
    }

    pub fn center(&self, i: usize) -> [f32; 3] {
        [self.cx[i], self.cy[i], self.cz[i]]
    }

    pub fn append(&mut self, other: &mut Spheres) {
        if other.has_colors() || self.has_colors() {
            for k in 0..3 {
                // A side without colours is white.
                self.rgb[k].resize(self.r.len(), 1.0);
                other.rgb[k].resize(other.r.len(), 1.0);
                self.rgb[k].append(&mut other.rgb[k]);
            }
        }
        self.cx.append(&mut other.cx);
        self.cy.append(&mut other.cy);
        self.cz.append(&mut other.cz);
        self.r.append(&mut other.r);
        self.material.append(&mut other.material);
    }

    /// The spheres reordered: new index `k` holds old index `order[k]`.
    pub fn permuted(&self, order: &[u32]) -> Spheres {
        debug_assert_eq!(order.len(), self.len());
        // In parallel: the gathers are random reads (about one cache miss each), and part of
        // the BVH build's time. Dense field 1M, 2 threads, alternating with the serial gathers:
        // 21.8 → 19.7 ms and 21.8 → 13.9 ms (medians of 3 and 4 rounds, two sessions).
        // One fused pass over `order` for the five arrays (each task gathering all five for its
        // chunk of 16,384 spheres) was slower: 2 threads, three alternating rounds, medians of
        // seven: 17.5/33.2/27.0 → 20.6/36.3/32.2 ms (2026-12-21; one array per pass reads a
        // 4 MB source at random, where the fused pass reads five at once).
        fn gather<T: Copy + Send + Sync>(v: &[T], order: &[u32]) -> Vec<T> {
            use rayon::prelude::*;
            order.par_iter().map(|&i| v[i as usize]).collect()
        }
        let rgb = if self.has_colors() {
            self.rgb.each_ref().map(|c| gather(c, order))
        } else {
            Default::default()
        };
        Spheres {
            cx: gather(&self.cx, order),
            cy: gather(&self.cy, order),
            cz: gather(&self.cz, order),
            r: gather(&self.r, order),
            material: gather(&self.material, order),
            rgb,
        }
    }

    /// Bytes held by the SoA arrays (not counting spare capacity): 20 per sphere, 32 with colours.
    pub fn bytes(&self) -> usize {
        self.len() * (4 * 4 + 4) + self.rgb.iter().map(|c| c.len() * 4).sum::<usize>()
    }
}

/// Infinite planes `P·N + D = 0` as structure-of-arrays; `N` is unit length.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Planes {
    pub nx: Vec<f32>,
    pub ny: Vec<f32>,
    pub nz: Vec<f32>,
    pub d: Vec<f32>,
    pub material: Vec<u32>,
}

impl Planes {
    pub fn len(&self) -> usize {
        self.d.len()
    }

    pub fn is_empty(&self) -> bool {
        self.d.is_empty()
    }

    pub fn push(&mut self, normal: [f32; 3], d: f32, material: u32) {
        self.nx.push(normal[0]);
        self.ny.push(normal[1]);
        self.nz.push(normal[2]);
        self.d.push(d);
        self.material.push(material);
    }

    pub fn bytes(&self) -> usize {
        self.len() * (4 * 4 + 4)
    }
}

/// How a mesh's shading normal is made.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Shading {
    /// The barycentric interpolation of the vertex normals, normalized (the lecture's cow).
    #[default]
    Smooth,
    /// The geometric (face) normal.
    Flat,
}

/// What one mesh shares across its faces.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeshInfo {
    pub material: u32,
    pub shading: Shading,
}

/// Triangle meshes as structure-of-arrays. Vertices are shared by all meshes (faces index into
/// them with absolute indices); after the BVH build the *faces* are in leaf order, the vertices
/// stay where they are.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Triangles {
    pub px: Vec<f32>,
    pub py: Vec<f32>,
    pub pz: Vec<f32>,
    /// Unit vertex normals, one per vertex, or empty when no mesh is smooth. The vertices of a
    /// flat mesh hold zeros here (never read).
    pub nx: Vec<f32>,
    pub ny: Vec<f32>,
    pub nz: Vec<f32>,
    pub v0: Vec<u32>,
    pub v1: Vec<u32>,
    pub v2: Vec<u32>,
    /// Index into `meshes` of each face.
    pub mesh: Vec<u32>,
    pub meshes: Vec<MeshInfo>,
}

impl Triangles {
    /// Faces.
    pub fn len(&self) -> usize {
        self.v0.len()
    }

    pub fn is_empty(&self) -> bool {
        self.v0.is_empty()
    }

    pub fn vertex_count(&self) -> usize {
        self.px.len()
    }

    pub fn position(&self, v: u32) -> [f32; 3] {
        let v = v as usize;
        [self.px[v], self.py[v], self.pz[v]]
    }

    pub fn normal(&self, v: u32) -> [f32; 3] {
        let v = v as usize;
        [self.nx[v], self.ny[v], self.nz[v]]
    }

    /// The three vertex positions of face `i`.
    pub fn corners(&self, i: usize) -> [[f32; 3]; 3] {
        [
            self.position(self.v0[i]),
            self.position(self.v1[i]),
            self.position(self.v2[i]),
        ]
    }

    /// Appends one mesh: `positions`, optional unit `normals` (one per position, used when
    /// `info.shading` is smooth) and `faces` indexing `positions`. The caller has validated
    /// them (finite, indices in range).
    pub fn push_mesh(
        &mut self,
        positions: &[[f32; 3]],
        normals: Option<&[[f32; 3]]>,
        faces: &[[u32; 3]],
        info: MeshInfo,
    ) {
        let base = self.vertex_count() as u32;
        let mesh = self.meshes.len() as u32;
        self.meshes.push(info);
        let want_normals = normals.is_some() || !self.nx.is_empty();
        if want_normals && self.nx.is_empty() {
            self.nx.resize(self.px.len(), 0.0);
            self.ny.resize(self.px.len(), 0.0);
            self.nz.resize(self.px.len(), 0.0);
        }
        for (k, p) in positions.iter().enumerate() {
            self.px.push(p[0]);
            self.py.push(p[1]);
            self.pz.push(p[2]);
            if want_normals {
                let n = normals.map_or([0.0; 3], |n| n[k]);
                self.nx.push(n[0]);
                self.ny.push(n[1]);
                self.nz.push(n[2]);
            }
        }
        for f in faces {
            self.v0.push(base + f[0]);
            self.v1.push(base + f[1]);
            self.v2.push(base + f[2]);
            self.mesh.push(mesh);
        }
    }

    /// Reorders the faces so that new face `k` is old face `order[k]`.
    pub fn permute(&mut self, order: &[u32]) {
        debug_assert_eq!(order.len(), self.len());
        fn gather(v: &[u32], order: &[u32]) -> Vec<u32> {
            order.iter().map(|&i| v[i as usize]).collect()
        }
        self.v0 = gather(&self.v0, order);
        self.v1 = gather(&self.v1, order);
        self.v2 = gather(&self.v2, order);
        self.mesh = gather(&self.mesh, order);
    }

    pub fn material(&self, i: usize) -> u32 {
        self.meshes[self.mesh[i] as usize].material
    }

    pub fn shading(&self, i: usize) -> Shading {
        self.meshes[self.mesh[i] as usize].shading
    }

    /// Bytes held by the SoA arrays (not counting spare capacity).
    pub fn bytes(&self) -> usize {
        (self.px.len() + self.nx.len()) * 3 * 4
            + self.len() * 4 * 4
            + self.meshes.len() * std::mem::size_of::<MeshInfo>()
    }
}

/// What a surface does with light.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MaterialKind {
    /// Lambertian: albedo times the sum of unshadowed point-light contributions.
    Diffuse,
    /// Perfect mirror: colour (the absorption) times the reflected radiance; no direct light.
    Mirror,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Material {
    pub kind: MaterialKind,
    pub color: [f32; 3],
}

/// A point light. Its irradiance at distance `d` is `color * intensity / d²`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Light {
    pub position: [f32; 3],
    pub color: [f32; 3],
    pub intensity: f32,
}

impl Light {
    /// `E` of the lecture: the light's colour scaled by its intensity.
    pub fn emission(&self) -> [f32; 3] {
        [
            self.color[0] * self.intensity,
            self.color[1] * self.intensity,
            self.color[2] * self.intensity,
        ]
    }
}

/// How the camera maps pixels to rays.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Projection {
    /// A pinhole at `position`, with the vertical field of view `vfov_deg`.
    #[default]
    Perspective,
    /// Parallel rays along the view direction from a plane through `position`, `view_height`
    /// world units tall (the field of view is not used).
    Orthographic { view_height: f32 },
}

/// The camera: a pinhole (or an orthographic view) from `position` towards `look_at`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    pub position: [f32; 3],
    pub look_at: [f32; 3],
    pub up: [f32; 3],
    pub vfov_deg: f32,
    pub width: u32,
    pub height: u32,
    pub projection: Projection,
    /// Move the camera to frame the geometry (`fit = true`, `--fit`); done by the loading path
    /// once the resolution is final, see `render::camera::fit`.
    pub fit: bool,
}

/// A validated scene, ready to render.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    pub spheres: Spheres,
    pub planes: Planes,
    pub triangles: Triangles,
    pub materials: Vec<Material>,
    pub lights: Vec<Light>,
    pub camera: Camera,
    pub settings: Settings,
}

impl Scene {
    /// Bytes of geometry, materials and lights (not counting an acceleration structure).
    pub fn bytes(&self) -> usize {
        self.spheres.bytes()
            + self.planes.bytes()
            + self.triangles.bytes()
            + self.materials.len() * std::mem::size_of::<Material>()
            + self.lights.len() * std::mem::size_of::<Light>()
    }

    pub fn has_mirrors(&self) -> bool {
        self.materials
            .iter()
            .any(|m| m.kind == MaterialKind::Mirror)
    }
}
