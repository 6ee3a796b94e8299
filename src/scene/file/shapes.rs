//! The scene file as written: the TOML shapes that `serde` reads, before any validation. Floats
//! are read as f64 so that overflow of f32 can be reported; every item is `Spanned` so that its
//! errors can name a line.

use std::collections::BTreeMap;
use std::path::PathBuf;

use serde::Deserialize;
use serde::de::{self, Deserializer, Visitor};
use toml::Spanned;

use crate::render::policy::{ApproxMath, OffsetKind, SphereFormula};

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct SceneDef {
    pub(super) camera: Spanned<CameraDef>,
    pub(super) render: Option<Spanned<RenderDef>>,
    #[serde(default)]
    pub(super) materials: Vec<Spanned<MaterialDef>>,
    #[serde(default)]
    pub(super) lights: Vec<Spanned<LightDef>>,
    #[serde(default)]
    pub(super) spheres: Vec<Spanned<SphereDef>>,
    #[serde(default)]
    pub(super) planes: Vec<Spanned<PlaneDef>>,
    #[serde(default)]
    pub(super) sphere_lists: Vec<Spanned<SphereListDef>>,
    #[serde(default)]
    pub(super) generators: Vec<Spanned<GeneratorDef>>,
    #[serde(default)]
    pub(super) meshes: Vec<Spanned<MeshDef>>,
    #[serde(default)]
    pub(super) particles: Vec<Spanned<ParticlesDef>>,
}

/// `[[particles]]`: a PDB, mmCIF or XYZ file (optionally gzipped), one sphere per atom.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ParticlesDef {
    pub(super) path: PathBuf,
    /// Multiplies every radius (after `radii`).
    #[serde(default = "one")]
    pub(super) radius_scale: f64,
    /// Element → radius in Å, replacing Bondi's.
    #[serde(default)]
    pub(super) radii: BTreeMap<String, f64>,
    /// Element → a scene material, replacing the element's CPK diffuse material.
    #[serde(default)]
    pub(super) materials: BTreeMap<String, MaterialRef>,
    /// `false` drops hydrogen (and deuterium) atoms.
    #[serde(default = "yes")]
    pub(super) hydrogens: bool,
}

pub(super) fn yes() -> bool {
    true
}

/// `[[meshes]]`: `obj = "file.obj"` or `kind = "icosphere" | "torus"` with its parameters.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct MeshDef {
    pub(super) obj: Option<PathBuf>,
    pub(super) kind: Option<MeshKindDef>,
    pub(super) subdivisions: Option<u32>,
    pub(super) radius: Option<f64>,
    pub(super) major_radius: Option<f64>,
    pub(super) minor_radius: Option<f64>,
    pub(super) segments: Option<u32>,
    pub(super) rings: Option<u32>,
    #[serde(default, deserialize_with = "exact")]
    pub(super) translate: [f64; 3],
    #[serde(default = "one")]
    pub(super) scale: f64,
    #[serde(default, deserialize_with = "exact")]
    pub(super) rotate: [f64; 3],
    pub(super) material: MaterialRef,
    #[serde(default)]
    pub(super) shading: ShadingDef,
}

#[derive(Deserialize, Clone, Copy, PartialEq)]
#[serde(rename_all = "lowercase")]
pub(super) enum MeshKindDef {
    Icosphere,
    Torus,
}

#[derive(Deserialize, Clone, Copy, Default)]
#[serde(rename_all = "lowercase")]
pub(super) enum ShadingDef {
    #[default]
    Smooth,
    Flat,
}

pub(super) fn default_up() -> [f64; 3] {
    [0.0, 1.0, 0.0]
}

pub(super) fn white() -> [f64; 3] {
    [1.0, 1.0, 1.0]
}

pub(super) fn one() -> f64 {
    1.0
}

pub(super) fn one_u64() -> u64 {
    1
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct CameraDef {
    #[serde(deserialize_with = "exact")]
    pub(super) position: [f64; 3],
    #[serde(deserialize_with = "exact")]
    pub(super) look_at: [f64; 3],
    #[serde(default = "default_up", deserialize_with = "exact")]
    pub(super) up: [f64; 3],
    /// Required by the perspective projection.
    pub(super) vfov: Option<f64>,
    pub(super) width: u32,
    pub(super) height: u32,
    #[serde(default)]
    pub(super) projection: ProjectionDef,
    /// Orthographic: world units across the image height (optional with `fit`).
    pub(super) view_height: Option<f64>,
    #[serde(default)]
    pub(super) fit: bool,
}

#[derive(Deserialize, Clone, Copy, Default, PartialEq)]
#[serde(rename_all = "lowercase")]
pub(super) enum ProjectionDef {
    #[default]
    Perspective,
    Orthographic,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RenderDef {
    pub(super) max_depth: Option<u32>,
    #[serde(default, deserialize_with = "exact_opt")]
    pub(super) background: Option<[f64; 3]>,
    pub(super) sphere_formula: Option<SphereFormula>,
    pub(super) offset: Option<OffsetKind>,
    pub(super) epsilon: Option<f64>,
    pub(super) approx_math: Option<ApproxMath>,
    pub(super) weight_cutoff: Option<f64>,
    pub(super) samples: Option<u32>,
}

#[derive(Deserialize, Clone, Copy)]
#[serde(rename_all = "lowercase")]
pub(super) enum KindDef {
    Diffuse,
    Mirror,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct MaterialDef {
    pub(super) name: Option<String>,
    pub(super) kind: KindDef,
    #[serde(deserialize_with = "exact")]
    pub(super) color: [f64; 3],
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct LightDef {
    #[serde(deserialize_with = "exact")]
    pub(super) position: [f64; 3],
    #[serde(default = "white", deserialize_with = "exact")]
    pub(super) color: [f64; 3],
    pub(super) intensity: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct SphereDef {
    #[serde(deserialize_with = "exact")]
    pub(super) center: [f64; 3],
    pub(super) radius: f64,
    pub(super) material: MaterialRef,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct PlaneDef {
    #[serde(deserialize_with = "exact")]
    pub(super) normal: [f64; 3],
    #[serde(default)]
    pub(super) offset: f64,
    pub(super) material: MaterialRef,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct SphereListDef {
    pub(super) path: PathBuf,
}

#[derive(Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub(super) enum GeneratorDef {
    Field(FieldDef),
    Grid(GridDef),
    #[serde(rename = "dense_field")]
    DenseField(DenseFieldDef),
}

/// `kind = "dense_field"`: SCENE.md's anchor field (`generate::dense_field`).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct DenseFieldDef {
    pub(super) count: u64,
    #[serde(default = "one_u64")]
    pub(super) seed: u64,
    pub(super) diffuse_material: MaterialRef,
    pub(super) mirror_material: MaterialRef,
    /// Omitted: no ground sphere (SCENE.md's no-ground variant).
    pub(super) ground_material: Option<MaterialRef>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct FieldDef {
    pub(super) count: u64,
    #[serde(default = "one_u64")]
    pub(super) seed: u64,
    #[serde(default = "one")]
    pub(super) spacing: f64,
    pub(super) radius_min: Option<f64>,
    pub(super) radius_max: Option<f64>,
    pub(super) mirror_fraction: f64,
    #[serde(default)]
    pub(super) diffuse_materials: Vec<MaterialRef>,
    #[serde(default)]
    pub(super) mirror_materials: Vec<MaterialRef>,
    pub(super) ground_material: Option<MaterialRef>,
    #[serde(default, deserialize_with = "exact")]
    pub(super) center: [f64; 2],
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct GridDef {
    #[serde(deserialize_with = "exact")]
    pub(super) counts: [u32; 3],
    #[serde(default = "one")]
    pub(super) spacing: f64,
    pub(super) radius: f64,
    #[serde(default, deserialize_with = "exact")]
    pub(super) origin: [f64; 3],
    pub(super) materials: Vec<MaterialRef>,
}

/// A material named by index (`material = 0`) or by name (`material = "red"`).
#[derive(Debug, Clone, PartialEq)]
pub(super) enum MaterialRef {
    Index(i64),
    Name(String),
}

impl<'de> Deserialize<'de> for MaterialRef {
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        struct V;
        impl Visitor<'_> for V {
            type Value = MaterialRef;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a material index (0, 1, ...) or a material name string")
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> std::result::Result<MaterialRef, E> {
                Ok(MaterialRef::Index(v))
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> std::result::Result<MaterialRef, E> {
                Ok(MaterialRef::Index(i64::try_from(v).unwrap_or(i64::MAX)))
            }
            fn visit_str<E: de::Error>(self, v: &str) -> std::result::Result<MaterialRef, E> {
                Ok(MaterialRef::Name(v.to_owned()))
            }
        }
        d.deserialize_any(V)
    }
}

/// Reads an array of exactly `N` elements: `serde`'s own `[T; N]` refuses too few but silently
/// drops extra ones (`center = [1, 2, 3, 99]`, `color = [0.8, 0.1, 0.1, nan]`), so a typo or a
/// misplaced value would be ignored.
pub(super) fn exact<'de, D, T, const N: usize>(d: D) -> std::result::Result<[T; N], D::Error>
where
    D: Deserializer<'de>,
    T: Deserialize<'de>,
{
    struct V<T, const N: usize>(std::marker::PhantomData<T>);
    impl<'de, T: Deserialize<'de>, const N: usize> Visitor<'de> for V<T, N> {
        type Value = [T; N];
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            write!(f, "an array of exactly {N} numbers")
        }
        fn visit_seq<A: de::SeqAccess<'de>>(
            self,
            mut seq: A,
        ) -> std::result::Result<[T; N], A::Error> {
            let mut items = Vec::with_capacity(N);
            while items.len() < N {
                match seq.next_element()? {
                    Some(x) => items.push(x),
                    None => return Err(de::Error::invalid_length(items.len(), &self)),
                }
            }
            let mut extra = 0;
            while seq.next_element::<de::IgnoredAny>()?.is_some() {
                extra += 1;
            }
            if extra > 0 {
                return Err(de::Error::invalid_length(N + extra, &self));
            }
            Ok(items
                .try_into()
                .unwrap_or_else(|_| unreachable!("exactly N items were read")))
        }
    }
    d.deserialize_seq(V::<T, N>(std::marker::PhantomData))
}

/// [`exact`] for an optional field (used with `#[serde(default)]`).
pub(super) fn exact_opt<'de, D, T, const N: usize>(
    d: D,
) -> std::result::Result<Option<[T; N]>, D::Error>
where
    D: Deserializer<'de>,
    T: Deserialize<'de>,
{
    exact(d).map(Some)
}
