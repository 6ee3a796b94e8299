//! The scalar reference renderer (the oracle): one ray per pixel, the Whitted model of DESIGN.md,
//! generic over precision. The f64 form is the ground truth of every accuracy report; the f32
//! form uses the packet path's formulas in the same order, so the two can be compared bit for bit.
//!
//! A diffuse/mirror Whitted path never branches (a mirror has no direct light), so `Trace` is a
//! loop that carries the product of mirror colours as a weight: `c1·(c2·L)` becomes `(c1·c2)·L`,
//! which is also the order in which the packet path's reflection wave multiplies.

use super::camera::{CENTER, CameraBasis, sample_offset};
use super::stats::Stats;
use super::{Framebuffer, TILE};
use crate::accel::Accel;
use crate::geometry::offset::shadow_tmax1;
use crate::geometry::{Ray1, plane, sphere, triangle};
use crate::real::{Real, Vec3R};
use crate::scene::{MaterialKind, prim_id};
use rayon::prelude::*;

/// The radiance of pixel `(x, y)` at precision `R`: its one primary ray through the centre, or
/// the box-filtered mean of `samples` rays on the `sample_offset` pattern, summed in sample order
/// and divided by the count, as the packet path does.
pub fn trace_pixel<R: Real>(
    accel: &Accel,
    cam: &CameraBasis<R>,
    x: u32,
    y: u32,
    stats: &mut Stats,
) -> R::V {
    let n = accel.scene.settings.samples.max(1);
    if n == 1 {
        return trace1(accel, primary(cam, x, y, CENTER), stats);
    }
    let mut sum = R::v(R::ZERO, R::ZERO, R::ZERO);
    for s in 0..n {
        sum = sum + trace1(accel, primary(cam, x, y, sample_offset(s, n)), stats);
    }
    let nf = R::from_f64(n as f64);
    R::v(sum.x() / nf, sum.y() / nf, sum.z() / nf)
}

/// The primary ray through the point `off` of pixel `(x, y)`.
fn primary<R: Real>(cam: &CameraBasis<R>, x: u32, y: u32, off: [f32; 2]) -> Ray1<R> {
    let (origin, dir) = cam.primary1(x, y, off);
    Ray1 {
        origin,
        dir,
        tmax: R::INFINITY,
    }
}

/// Receives every ray the reference casts, with its wave (bounce) number; used to record the
/// ray sets the benchmarks replay. `()` records nothing and compiles away.
pub trait RayLog<R: Real> {
    /// A closest-hit ray: primary (depth 0) or reflection (depth >= 1).
    fn closest(&mut self, _depth: usize, _ray: &Ray1<R>) {}
    /// A shadow ray cast from a hit of wave `depth`.
    fn shadow(&mut self, _depth: usize, _ray: &Ray1<R>) {}
}

impl<R: Real> RayLog<R> for () {}

/// `Trace(ray)` of the lecture, for a primary ray (depth 0).
pub fn trace1<R: Real>(accel: &Accel, ray: Ray1<R>, stats: &mut Stats) -> R::V {
    trace1_logged(accel, ray, stats, &mut ())
}

/// `trace1`, handing every ray it casts to `log`.
pub fn trace1_logged<R: Real>(
    accel: &Accel,
    mut ray: Ray1<R>,
    stats: &mut Stats,
    log: &mut impl RayLog<R>,
) -> R::V {
    let scene = &accel.scene;
    let settings = &scene.settings;
    let zero = R::v(R::ZERO, R::ZERO, R::ZERO);
    let mut weight = R::v(R::ONE, R::ONE, R::ONE);
    let cutoff = R::from_f32(settings.weight_cutoff);
    for depth in 0..=settings.max_depth as usize {
        stats.rays[depth] += 1;
        log.closest(depth, &ray);
        let hit = accel.closest1(&ray, &mut stats.queries);
        if !hit.is_hit() {
            return weight * R::v_f32(settings.background);
        }
        let index = (hit.prim & prim_id::INDEX_MASK) as usize;
        // `normal` shades; `geo`, the geometric normal, places secondary-ray origins. They differ
        // only on smooth triangles. Sphere and plane normals face the incoming ray.
        let (p, normal, geo, material) = match hit.prim & !prim_id::INDEX_MASK {
            prim_id::SPHERE => {
                let formula = accel.kernels.sphere_formula;
                let (p, n) = sphere::surface1(&ray, &scene.spheres, index, hit.t, formula);
                (p, n, n, scene.spheres.material[index])
            }
            prim_id::TRIANGLE => {
                let (n, g) = triangle::normals1(&ray, &scene.triangles, index);
                let p = ray.origin + ray.dir * hit.t;
                (p, n, g, scene.triangles.material(index))
            }
            _ => {
                let n = plane::facing1::<R>(plane::normal1::<R>(&scene.planes, index), ray.dir);
                let p = ray.origin + ray.dir * hit.t;
                (p, n, n, scene.planes.material[index])
            }
        };
        let scale = crate::geometry::offset::hit_scale1(&accel.scene, &ray, &hit);
        let material_index = material;
        let material = &scene.materials[material_index as usize];
        let color = R::v_f32(match hit.prim & !prim_id::INDEX_MASK {
            prim_id::SPHERE => scene.spheres.tint(index, material.color),
            _ => material.color,
        });
        match material.kind {
            MaterialKind::Diffuse => {
                let mut sum = zero;
                for light in &scene.lights {
                    let to_light = R::v_f32(light.position) - p;
                    let d2 = R::dot(to_light, to_light);
                    let d = d2.sqrt();
                    let l = R::v(to_light.x() / d, to_light.y() / d, to_light.z() / d);
                    let ndl = R::dot(normal, l);
                    // The lecture casts no shadow ray towards a light behind the surface.
                    if !(ndl > R::ZERO) {
                        continue;
                    }
                    stats.shadow_rays[depth] += 1;
                    // Off the side of the geometric surface the shadow ray leaves by.
                    let out = if R::dot(geo, l) < R::ZERO { -geo } else { geo };
                    let origin = accel.kernels.offset1::<R>(p, out, scale);
                    let shadow = Ray1 {
                        origin,
                        dir: l,
                        tmax: shadow_tmax1::<R>(origin, l, d),
                    };
                    log.shadow(depth, &shadow);
                    if !accel.occluded1(&shadow, &mut stats.queries) {
                        sum = sum + R::v_f32(light.emission()) * (ndl / d2);
                    }
                }
                return weight * (color * sum);
            }
            MaterialKind::Mirror => {
                if depth == settings.max_depth as usize {
                    return zero;
                }
                weight = weight * color;
                if weight.x().max(weight.y()).max(weight.z()) < cutoff {
                    return zero;
                }
                // R = D − 2(D·N)N, not renormalized; it leaves on the side the ray came from.
                let dn = R::dot(ray.dir, normal);
                let facing = if R::dot(ray.dir, geo) > R::ZERO {
                    -geo
                } else {
                    geo
                };
                ray = Ray1 {
                    origin: accel.kernels.offset1::<R>(p, facing, scale),
                    dir: ray.dir - normal * (R::from_f32(2.0) * dn),
                    tmax: R::INFINITY,
                };
            }
        }
    }
    zero
}

/// Renders the whole frame with the scalar reference at precision `R`, bands of `TILE` rows in
/// parallel. `progress` is called once per finished band.
pub fn render<R: Real>(accel: &Accel, progress: &(dyn Fn() + Sync)) -> (Framebuffer, Stats) {
    let cam = CameraBasis::<R>::new(&accel.scene.camera);
    let (w, h) = (accel.scene.camera.width, accel.scene.camera.height);
    Framebuffer::render_bands(
        w,
        h,
        || (),
        |_, band, rows| {
            let mut stats = Stats::default();
            for (k, px) in rows.iter_mut().enumerate() {
                let x = (k % w as usize) as u32;
                let y = (band * TILE + k / w as usize) as u32;
                let c = trace_pixel(accel, &cam, x, y, &mut stats);
                *px = [c.x().to_f32(), c.y().to_f32(), c.z().to_f32()];
            }
            progress();
            stats
        },
    )
}

/// The primitive id hit by every pixel's primary ray (`prim_id::MISS` where it misses).
pub fn primary_ids<R: Real>(accel: &Accel) -> Vec<u32> {
    let cam = CameraBasis::<R>::new(&accel.scene.camera);
    let w = accel.scene.camera.width as usize;
    let n = w * accel.scene.camera.height as usize;
    (0..n)
        .into_par_iter()
        .map(|k| {
            let ray = primary(&cam, (k % w) as u32, (k / w) as u32, CENTER);
            accel
                .closest1(&ray, &mut crate::accel::QueryStats::default())
                .prim
        })
        .collect()
}

/// Every ray one f32 reference frame casts, by class, in pixel order: what the benchmarks replay
/// through both the scalar and the packet queries.
#[derive(Clone, Debug, Default)]
pub struct RaySets {
    /// `closest[0]` primary rays, `closest[k]` reflection rays of bounce `k`.
    pub closest: Vec<Vec<Ray1<f32>>>,
    /// All shadow rays, whatever wave cast them.
    pub shadow: Vec<Ray1<f32>>,
}

impl RayLog<f32> for RaySets {
    fn closest(&mut self, depth: usize, ray: &Ray1<f32>) {
        if self.closest.len() <= depth {
            self.closest.resize(depth + 1, Vec::new());
        }
        self.closest[depth].push(*ray);
    }

    fn shadow(&mut self, _depth: usize, ray: &Ray1<f32>) {
        self.shadow.push(*ray);
    }
}

/// Records the rays of one f32 reference frame (single-threaded, row-major pixel order). The
/// primary rays are stored in the packet path's 4×2 block order instead, so that eight
/// consecutive primary rays form the packet the packet path would trace.
pub fn record_rays(accel: &Accel) -> RaySets {
    let cam = CameraBasis::<f32>::new(&accel.scene.camera);
    let (w, h) = (accel.scene.camera.width, accel.scene.camera.height);
    let mut sets = RaySets::default();
    let mut stats = Stats::default();
    for y in 0..h {
        for x in 0..w {
            let ray = primary(&cam, x, y, CENTER);
            trace1_logged(accel, ray, &mut stats, &mut sets);
        }
    }
    let mut blocked = Vec::with_capacity((w * h) as usize);
    for by in (0..h).step_by(2) {
        for bx in (0..w).step_by(4) {
            for lane in 0..8 {
                let (x, y) = (bx + lane % 4, by + lane / 4);
                if x < w && y < h {
                    blocked.push(primary(&cam, x, y, CENTER));
                }
            }
        }
    }
    if let Some(primary) = sets.closest.first_mut() {
        *primary = blocked;
    }
    sets
}
