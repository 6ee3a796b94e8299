//! Every knob of a render, in one place: the settings, their limits and defaults, their one
//! translation from the scene file's `[render]` table or the command line (`Settings::apply`),
//! and the `KernelConfig` the kernels read them from (the only place the knobs are matched on).

use std::path::Path;

use clap::Args;

use crate::accel::{Accel, SphereSearch};
use crate::bvh::BuildParams;
use crate::error::{Error, Result};
use crate::geometry::offset;
use crate::real::Real;
use crate::scene::check::{self, Check};
use crate::scene::load::LoadOptions;
use crate::scene::{MAX_RESOLUTION, Scene};
use crate::simd::{self, F8, Vec3x8};

/// The deepest `max_depth` accepted. A mirror chain this deep already weighs colours to nothing,
/// and a cap keeps an absurd value from turning into an unbounded render. `Stats` keeps one slot
/// per depth, `0..=MAX_DEPTH_LIMIT`.
pub const MAX_DEPTH_LIMIT: u32 = 64;

/// The fixed offset used by `offset = "epsilon"` when `epsilon` is not given, in world units.
pub const DEFAULT_EPSILON: f32 = 1e-4;

/// Ray/sphere formula: a speed-against-error knob.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum SphereFormula {
    /// `b² − c` and `(−b ± √disc)`: cancels for small spheres far away and near huge spheres.
    Naive,
    /// Hearn & Baker discriminant and the `q`, `c/q` roots (Ray Tracing Gems, ch. 7).
    #[default]
    Robust,
}

/// The offset kind as the file and the command line name it; `OffsetMode` adds the distance.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum OffsetKind {
    /// An error bound that grows with coordinate magnitude (see `geometry::offset`).
    Scaled,
    /// A fixed distance, `epsilon`.
    Epsilon,
}

/// How secondary-ray origins are pushed off the surface.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum OffsetMode {
    /// A fixed distance along the normal, in world units.
    Epsilon(f32),
    /// An error bound proportional to the hit's coordinate magnitude (see `geometry::offset`).
    #[default]
    Scaled,
}

/// Exact or estimated reciprocal and square root in the packet kernels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum ApproxMath {
    #[default]
    Exact,
    /// The hardware estimate (about 12 bits) as it comes.
    Estimate,
    /// The estimate refined by one Newton–Raphson step (about 22 bits).
    EstimateNewton,
}

/// Render settings, including the speed-against-error knobs. The defaults are the accurate ones.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
    /// The deepest reflection ray traced; primary rays are depth 0.
    pub max_depth: u32,
    /// Radiance of a ray that hits nothing.
    pub background: [f32; 3],
    pub sphere_formula: SphereFormula,
    pub offset: OffsetMode,
    pub approx_math: ApproxMath,
    /// Reflection rays whose largest colour-weight component is below this are dropped (0 = keep all).
    pub weight_cutoff: f32,
    /// Samples per pixel (1 = the pixel centre), on `render::camera::sample_offset`'s pattern.
    pub samples: u32,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            max_depth: 5,
            background: [0.0; 3],
            sphere_formula: SphereFormula::Robust,
            offset: OffsetMode::Scaled,
            approx_math: ApproxMath::Exact,
            weight_cutoff: 0.0,
            samples: 1,
        }
    }
}

/// The knobs as a user wrote them, before validation: the `[render]` table or the flags. `None`
/// leaves a setting as it is.
#[derive(Debug, Clone, Copy, Default)]
pub struct KnobValues {
    pub max_depth: Option<u32>,
    pub sphere_formula: Option<SphereFormula>,
    pub offset: Option<OffsetKind>,
    pub epsilon: Option<f64>,
    pub approx_math: Option<ApproxMath>,
    pub weight_cutoff: Option<f64>,
    pub samples: Option<u32>,
}

/// How a knob is named in messages: the file's key (`max_depth`) or the flag (`--max-depth`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Spelling {
    File,
    Flag,
}

impl Spelling {
    fn name(self, key: &str) -> String {
        match self {
            Spelling::File => key.to_string(),
            Spelling::Flag => format!("--{}", key.replace('_', "-")),
        }
    }
}

impl Settings {
    /// Validates `k` and applies it: the one translation of the knobs, for the file and the CLI.
    ///
    /// The offset: `scaled` selects the error bound; `epsilon` a fixed distance, `epsilon` if
    /// given, else the current fixed distance, else `DEFAULT_EPSILON`; an `epsilon` alone changes
    /// the distance only when the mode is already fixed.
    pub fn apply(&mut self, k: &KnobValues, spelling: Spelling) -> Check<()> {
        let name = |key: &str| spelling.name(key);
        if let Some(d) = k.max_depth {
            if d > MAX_DEPTH_LIMIT {
                return Err(format!(
                    "{} must be at most {MAX_DEPTH_LIMIT}, got {d}",
                    name("max_depth")
                ));
            }
            self.max_depth = d;
        }
        if let Some(f) = k.sphere_formula {
            self.sphere_formula = f;
        }
        let epsilon = k
            .epsilon
            .map(|e| check::positive(&name("epsilon"), e))
            .transpose()?;
        self.offset = match (k.offset, epsilon, self.offset) {
            (Some(OffsetKind::Scaled), _, _) => OffsetMode::Scaled,
            (Some(OffsetKind::Epsilon), Some(e), _) => OffsetMode::Epsilon(e),
            (Some(OffsetKind::Epsilon), None, OffsetMode::Epsilon(e)) => OffsetMode::Epsilon(e),
            (Some(OffsetKind::Epsilon), None, OffsetMode::Scaled) => {
                OffsetMode::Epsilon(DEFAULT_EPSILON)
            }
            (None, Some(e), OffsetMode::Epsilon(_)) => OffsetMode::Epsilon(e),
            (None, _, current) => current,
        };
        if let Some(a) = k.approx_math {
            self.approx_math = a;
        }
        if let Some(w) = k.weight_cutoff {
            self.weight_cutoff = check::non_negative(&name("weight_cutoff"), w)?;
        }
        if let Some(n) = k.samples {
            let max = crate::render::camera::MAX_SAMPLES;
            if n == 0 || n > max {
                return Err(format!("{} must be in 1..={max}, got {n}", name("samples")));
            }
            self.samples = n;
        }
        Ok(())
    }

    /// The knobs the kernels read.
    pub fn kernels(&self) -> KernelConfig {
        KernelConfig {
            sphere_formula: self.sphere_formula,
            offset: self.offset,
            approx_math: self.approx_math,
        }
    }
}

/// The kernel-level knobs, resolved once per render from `Settings`. Its methods are the only
/// place the knobs are matched on, so every kernel makes the same choice.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct KernelConfig {
    pub sphere_formula: SphereFormula,
    pub offset: OffsetMode,
    /// Packet path only (slab-test reciprocals, primary-ray and light-vector normalization); the
    /// scalar reference is always exact.
    pub approx_math: ApproxMath,
}

impl KernelConfig {
    /// The reciprocal of a direction component for the slab test (`simd::safe_rcp` when exact).
    #[inline]
    pub fn rcp8(&self, x: F8) -> F8 {
        match self.approx_math {
            ApproxMath::Exact => simd::safe_rcp(x),
            ApproxMath::Estimate => simd::safe_rcp_estimate(x),
            ApproxMath::EstimateNewton => simd::safe_rcp_newton(x),
        }
    }

    /// `v / |v|`; with approximate math `v · rsqrt(v·v)` from the hardware estimate (and one
    /// Newton step for `EstimateNewton`). Exact is bit-identical to `Real::normalize`.
    ///
    /// (Exact with one division and three multiplies, `v · (1/|v|)`, here and in
    /// `length_and_unit8`, timed on the packet path alone, 2026-12-24, AMD EPYC, in-process
    /// pairs of 21, 2 threads: million_spheres frame 0.995, dense field 1M 0.990. Too little to
    /// change the reference's values with it, and every accuracy figure measured so far.)
    #[inline]
    pub fn normalize8(&self, v: Vec3x8) -> Vec3x8 {
        match self.approx_math {
            ApproxMath::Exact => v.normalize(),
            ApproxMath::Estimate => v.normalize_approx(false),
            ApproxMath::EstimateNewton => v.normalize_approx(true),
        }
    }

    /// `(|v|, v / |v|)` given `d2 = v·v`. Exact: `d = √d2`, `v / d`, as the scalar reference
    /// computes them. Approximate: `1/d` from the rsqrt estimate, then `d = d2·(1/d)`, `v·(1/d)`.
    #[inline]
    pub fn length_and_unit8(&self, v: Vec3x8, d2: F8) -> (F8, Vec3x8) {
        match self.approx_math {
            ApproxMath::Exact => {
                let d = simd::sqrt(d2);
                (d, v.div_s(d))
            }
            ApproxMath::Estimate => {
                let inv = simd::rsqrt_estimate(d2);
                (d2 * inv, v * inv)
            }
            ApproxMath::EstimateNewton => {
                let inv = simd::rsqrt_newton(d2);
                (d2 * inv, v * inv)
            }
        }
    }

    /// `p` pushed off the surface along `n` by the configured offset (`geometry::offset`).
    #[inline]
    pub fn offset1<R: Real>(&self, p: R::V, n: R::V, scale: R) -> R::V {
        offset::offset1::<R>(p, n, scale, self.offset)
    }

    /// The 8-wide `offset1::<f32>`.
    #[inline]
    pub fn offset8(&self, p: Vec3x8, n: Vec3x8, scale: F8) -> Vec3x8 {
        offset::offset8(p, n, scale, self.offset)
    }
}

/// The knobs a command line can set on top of a scene file: the render settings (translated by
/// `Settings::apply`, as the file's are), the image size, the memory limit, and the tuning of
/// the acceleration structure.
#[derive(Args, Debug, Clone, Default)]
pub struct SceneOverrides {
    /// Image width in pixels (1..=16384).
    #[arg(long)]
    pub width: Option<u32>,
    /// Image height in pixels (1..=16384).
    #[arg(long)]
    pub height: Option<u32>,
    /// Deepest reflection bounce (0..=64); primary rays are depth 0.
    #[arg(long)]
    pub max_depth: Option<u32>,
    /// Ray/sphere formula.
    #[arg(long, value_enum)]
    pub sphere_formula: Option<SphereFormula>,
    /// Secondary-ray offset: `scaled` (an error bound that grows with coordinate magnitude) or
    /// `epsilon` (a fixed distance, see --epsilon).
    #[arg(long, value_enum)]
    pub offset: Option<OffsetKind>,
    /// The fixed offset distance for `--offset epsilon`.
    #[arg(long, allow_negative_numbers = true)]
    pub epsilon: Option<f64>,
    /// Reciprocal/rsqrt in the packet kernels: exact, estimate, or estimate-newton.
    #[arg(long, value_enum)]
    pub approx_math: Option<ApproxMath>,
    /// Drop reflection rays whose largest colour-weight component falls below this.
    #[arg(long, allow_negative_numbers = true)]
    pub weight_cutoff: Option<f64>,
    /// Search spheres by brute force instead of the BVH (for testing the BVH).
    #[arg(long, hide = true)]
    pub brute_force: bool,
    /// SAH cost of a node visit relative to one primitive test (BVH tuning).
    #[arg(long, hide = true)]
    pub bvh_traversal_cost: Option<f32>,
    /// Most primitives per BVH leaf (BVH tuning).
    #[arg(long, hide = true)]
    pub bvh_max_leaf: Option<usize>,
    /// Refuse a scene whose estimated memory exceeds this: bytes, or with a binary suffix
    /// (512M, 2G). The memory the machine has available is always a limit.
    #[arg(long, value_name = "SIZE", value_parser = crate::scene::budget::parse_size)]
    pub max_memory: Option<u64>,
    /// Trace packets with at most this many active lanes one ray at a time (tuning).
    #[arg(long, hide = true)]
    pub single_ray_max_lanes: Option<u32>,
    /// Regroup reflection waves by direction octant before tracing them (tuning).
    #[arg(long, hide = true)]
    pub sort_waves: bool,
    /// Never walk a sphere grid: the packet queries use the BVH even where the grid rule would
    /// build a grid (to compare the two).
    #[arg(long)]
    pub no_grid: bool,
    /// Move the camera (keeping its direction and field of view) so that all spheres and
    /// triangles fill the frame with a small margin, as `[camera] fit = true`.
    #[arg(long)]
    pub fit: bool,
    /// Samples per pixel (1..=256), stratified, box-filtered; as `[render] samples`.
    #[arg(long)]
    pub samples: Option<u32>,
}

impl SceneOverrides {
    /// The render knobs among the overrides.
    pub fn knobs(&self) -> KnobValues {
        KnobValues {
            max_depth: self.max_depth,
            sphere_formula: self.sphere_formula,
            offset: self.offset,
            epsilon: self.epsilon,
            approx_math: self.approx_math,
            weight_cutoff: self.weight_cutoff,
            samples: self.samples,
        }
    }

    /// Refuses an image size outside the limits the scene file has.
    fn check_size(&self) -> Result<()> {
        for (name, v) in [("--width", self.width), ("--height", self.height)] {
            if let Some(v) = v
                && (v == 0 || v > MAX_RESOLUTION)
            {
                return Err(Error::input(format!(
                    "{name} {v}: must be between 1 and {MAX_RESOLUTION}"
                )));
            }
        }
        Ok(())
    }

    /// Applies the overrides, with the same limits the scene file has.
    pub fn apply(&self, scene: &mut Scene) -> Result<()> {
        self.check_size()?;
        if let Some(w) = self.width {
            scene.camera.width = w;
        }
        if let Some(h) = self.height {
            scene.camera.height = h;
        }
        if self.fit {
            scene.camera.fit = true;
        }
        scene
            .settings
            .apply(&self.knobs(), Spelling::Flag)
            .map_err(Error::input)
    }

    /// The BVH build parameters, with any tuning overrides.
    pub fn build_params(&self) -> BuildParams {
        let mut p = BuildParams::default();
        if let Some(c) = self.bvh_traversal_cost {
            p.traversal_cost = c;
        }
        if let Some(m) = self.bvh_max_leaf {
            p.max_leaf = m.max(1);
        }
        p
    }

    pub fn search(&self) -> SphereSearch {
        if self.brute_force {
            SphereSearch::BruteForce
        } else if self.no_grid {
            SphereSearch::BvhOnly
        } else {
            SphereSearch::Bvh
        }
    }

    /// Builds the acceleration structure for `scene` with the build and traversal overrides.
    pub fn accel(&self, scene: Scene) -> Accel {
        let mut accel = Accel::new(scene, self.search(), self.build_params());
        if let Some(n) = self.single_ray_max_lanes {
            accel.single_ray_max_lanes = n.min(8);
            if n > 0 {
                accel.build_wide();
            }
        }
        if self.sort_waves {
            accel.sort_waves = true;
        }
        accel
    }

    /// Loads the scene at `path` through the one loading path (which checks the memory budget
    /// for the overridden image size), then applies the overrides.
    pub fn load(&self, path: &Path) -> Result<Scene> {
        self.load_writing(path, &[])
    }

    /// As [`SceneOverrides::load`], for a command that will write `outputs`: refused when one
    /// is the scene or a file the scene reads.
    pub fn load_writing(&self, path: &Path, outputs: &[&Path]) -> Result<Scene> {
        self.check_size()?;
        let opts = LoadOptions {
            max_memory: self.max_memory,
            width: self.width,
            height: self.height,
            outputs,
        };
        let mut scene = crate::scene::load::load_with(path, &opts)?;
        self.apply(&mut scene)?;
        // After the overrides: the frame's aspect is final.
        if scene.camera.fit {
            crate::render::camera::fit(&mut scene)
                .map_err(|e| Error::input(format!("{}: camera: {e}", path.display())))?;
        }
        Ok(scene)
    }
}
