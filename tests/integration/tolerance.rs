//! Every tolerance the equivalence tests allow, in one place, each with the reason it exists and
//! what was measured when it was chosen (shipped scenes at 128×72, million_spheres at 96×54).
//!
//! The packet path and the f32 scalar reference run the same formulas in the same order with no
//! FMA, on the same `Accel`, so every packet-versus-f32 tolerance is zero. f32 against the f64
//! ground truth differs by real rounding, so those tolerances are looser and say why.

// ----- packet path against the f32 scalar reference: bit-identical by design ---------------------

/// ULPs by which a packet lane's primary-hit `t` may differ from `closest1::<f32>`: `dir8` and
/// `dir1` build the same direction, and the slab, sphere and plane kernels share one operation
/// order. Measured: 0 on every pixel of every shipped scene.
pub const PRIMARY_T_ULPS: u32 = 0;

/// ULPs by which `closest8` and `closest1::<f32>` may disagree on `t` for any ray: random, aimed,
/// axis-aligned with ±0 components, on box faces, from inside spheres, shadow rays to just short
/// of and just past the closest hit, secondary rays from offset hit points. Measured: 0.
pub const QUERY_T_ULPS_PACKET_VS_F32: u32 = 0;

/// Pixels whose primary ray may hit another primitive in the packet path. Measured: 0.
pub const PRIMARY_ID_MISMATCHES_PACKET_VS_F32: usize = 0;

/// Largest linear-RGB channel difference between the packet and f32 reference images: shading
/// multiplies in the same order (`weight · (colour · Σ E·(N·L)/d²)`) and the offset is
/// `offset8` ≡ `offset1`. Measured: 0 on every shipped scene (also at 320×180).
pub const IMAGE_MAX_ABS_PACKET_VS_F32: f64 = 0.0;

/// Pixels whose 8-bit sRGB codes may differ between the packet and f32 images. Measured: 0.
pub const PIXELS_8BIT_DIFFER_PACKET_VS_F32: usize = 0;

// ----- f32 scalar reference against the f64 ground truth ---------------------------------------

/// A scene is "near the origin" when every camera coordinate is within this many units; the
/// f32-versus-f64 tolerances below differ by that. The f32 ulp, and with it the scaled offset of
/// `geometry::offset` (`OFFSET_ERROR_ULPS` = 4 ε of the hit's magnitude), grows with coordinate
/// magnitude: at 64 the ulp is 7.6e-6 and the offset 3.1e-5; at million_spheres' |z| ≈ 450 they
/// are 3.1e-5 and 2.1e-4 world units.
pub const NEAR_ORIGIN_EXTENT: f32 = 64.0;

/// Largest linear channel difference f32 vs f64, near the origin. f32 hit points are off by about
/// one ulp of their coordinates, normals by the same relative amount, and mirror chains amplify
/// that at every bounce; the two precisions' offsets also differ (4 f32 ε against 4 f64 ε of the
/// same magnitude). Measured: 2.4e-3 (hundred_spheres), 5.7e-4 (particles), 8.9e-5 (whitted); at 320×180
/// at most 9.4e-4.
pub const IMAGE_MAX_ABS_F32_VS_F64: f64 = 5e-3;

/// Largest linear channel difference f32 vs f64, far from the origin. There f32 hit points and
/// offset origins are off by ulps of ~3e-5 world units, so mirror chains between
/// neighbouring spheres diverge and a shadow ray or reflection target flips: the pixel changes by
/// its whole radiance. This bound only catches blow-ups (NaN, infinities, energy gain).
/// Measured: 0.57 (million_spheres, 96×54), 0.65 at 320×180.
pub const IMAGE_MAX_ABS_F32_VS_F64_FAR: f64 = 1.0;

/// Mean linear channel difference f32 vs f64, near the origin (reasons as for the max).
/// Measured: at most 4.6e-7 (hundred_spheres).
pub const IMAGE_MEAN_ABS_F32_VS_F64: f64 = 1e-5;

/// Mean linear channel difference f32 vs f64, far from the origin (reasons as for the max).
/// Measured: 4.1e-4 (million_spheres, 96×54), 4.9e-4 at 320×180.
pub const IMAGE_MEAN_ABS_F32_VS_F64_FAR: f64 = 2e-3;

/// Share of pixels whose 8-bit codes differ by more than 1, f32 vs f64, near the origin: a few
/// pixels where a mirror chain ends on another surface. Measured: 1 of 9216 (1.1e-4,
/// hundred_spheres), 0 elsewhere and 0 at 320×180.
pub const PIXELS_8BIT_OFF_BY_MORE_THAN_1_F32_VS_F64: f64 = 1e-3;

/// The same share far from the origin, where mirror chains diverge (see `_FAR` above).
/// Measured: 28 of 5184 (5.4e-3, million_spheres, 96×54), 4.7e-3 at 320×180.
pub const PIXELS_8BIT_OFF_BY_MORE_THAN_1_F32_VS_F64_FAR: f64 = 1e-2;

/// Share of pixels whose primary ray hits another primitive in f32 than in f64: only a pixel on a
/// silhouette, within rounding of grazing, may flip. Measured: 0 on every shipped scene.
pub const PRIMARY_ID_MISMATCH_SHARE_F32_VS_F64: f64 = 1e-3;
