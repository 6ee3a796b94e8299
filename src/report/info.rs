//! `wavetrace info`: what a scene holds, what it costs in memory, and how its BVH came out.

use std::path::PathBuf;
use std::time::Instant;

use clap::Args;

use crate::error::Result;
use crate::render::policy::SceneOverrides;
use crate::report::timing::ms;
use crate::scene::{MaterialKind, Scene};

#[derive(Args, Debug)]
pub struct InfoArgs {
    /// The scene file (TOML).
    pub scene: PathBuf,
    #[command(flatten)]
    pub overrides: SceneOverrides,
}

pub fn counts_line(scene: &Scene) -> String {
    let triangles = match scene.triangles.len() {
        0 => String::new(),
        n => format!(", {n} triangles"),
    };
    format!(
        "{} spheres, {} planes{triangles}, {} materials, {} lights",
        scene.spheres.len(),
        scene.planes.len(),
        scene.materials.len(),
        scene.lights.len()
    )
}

pub fn run(a: &InfoArgs) -> Result<()> {
    let start = Instant::now();
    let scene = a.overrides.load(&a.scene)?;
    crate::scene::light_check::print_warnings(&scene);
    let load_time = start.elapsed();
    let mut by_kind = [[0usize; 2]; 2]; // [spheres, planes] x [diffuse, mirror]
    let kind = |m: u32| match scene.materials[m as usize].kind {
        MaterialKind::Diffuse => 0,
        MaterialKind::Mirror => 1,
    };
    for &m in &scene.spheres.material {
        by_kind[0][kind(m)] += 1;
    }
    for &m in &scene.planes.material {
        by_kind[1][kind(m)] += 1;
    }
    outln!("scene: {}", a.scene.display());
    outln!(
        "spheres: {} ({} diffuse, {} mirror)",
        scene.spheres.len(),
        by_kind[0][0],
        by_kind[0][1]
    );
    outln!(
        "planes: {} ({} diffuse, {} mirror)",
        scene.planes.len(),
        by_kind[1][0],
        by_kind[1][1]
    );
    if !scene.triangles.is_empty() {
        let t = &scene.triangles;
        let smooth = t
            .meshes
            .iter()
            .filter(|m| m.shading == crate::scene::Shading::Smooth)
            .count();
        outln!(
            "meshes: {} ({smooth} smooth, {} flat), {} triangles, {} vertices",
            t.meshes.len(),
            t.meshes.len() - smooth,
            t.len(),
            t.vertex_count()
        );
    }
    outln!("materials: {}", scene.materials.len());
    for (i, m) in scene.materials.iter().enumerate() {
        outln!("  [{i}] {:?} {:?}", m.kind, m.color);
    }
    outln!("lights: {}", scene.lights.len());
    for l in &scene.lights {
        outln!(
            "  at {:?}, colour {:?}, intensity {}",
            l.position,
            l.color,
            l.intensity
        );
    }
    let c = &scene.camera;
    let view = match c.projection {
        crate::scene::Projection::Perspective => format!("vfov {}°", c.vfov_deg),
        crate::scene::Projection::Orthographic { view_height } => {
            format!("orthographic, view height {view_height}")
        }
    };
    outln!(
        "camera: at {:?} looking at {:?}, up {:?}, {view}, {}x{}",
        c.position,
        c.look_at,
        c.up,
        c.width,
        c.height
    );
    outln!(
        "render: {} samples per pixel, max depth {}, background {:?}, sphere formula {:?}, offset {:?}, math {:?}, weight cutoff {}",
        scene.settings.samples,
        scene.settings.max_depth,
        scene.settings.background,
        scene.settings.sphere_formula,
        scene.settings.offset,
        scene.settings.approx_math,
        scene.settings.weight_cutoff
    );
    let scene_bytes = scene.bytes();
    let n = scene.spheres.len();
    let accel = a.overrides.accel(scene);
    for w in accel.overlap_warnings(a.overrides.build_params()) {
        errln!("warning: {w}");
    }
    let bvh_bytes = accel.sphere_bvh.as_ref().map_or(0, |b| b.bytes());
    outln!(
        "memory: scene {} bytes, BVH {} bytes ({} nodes, depth {}), total {} bytes{}",
        scene_bytes,
        bvh_bytes,
        accel.sphere_bvh.as_ref().map_or(0, |b| b.node_count()),
        accel.sphere_bvh.as_ref().map_or(0, |b| b.depth),
        accel.bytes(),
        if n > 0 {
            format!(", {:.1} bytes per sphere", accel.bytes() as f64 / n as f64)
        } else {
            String::new()
        }
    );
    if let Some(b) = &accel.sphere_bvh {
        outln!(
            "sphere BVH: SAH cost {:.2}",
            b.sah_cost(a.overrides.build_params())
        );
    }
    match &accel.sphere_grid {
        Some(g) => outln!(
            "sphere grid: {}x{}x{} cells, {} entries, {:.1}% of the cells occupied, efficiency {:.2}, {} spheres beside it, {} bytes (the packet queries walk it{})",
            g.dims[0],
            g.dims[1],
            g.dims[2],
            g.entries,
            100.0 * g.occupied as f64 / g.cells.len() as f64,
            g.efficiency(),
            g.rest.len(),
            g.bytes(),
            prefetch_note(g.prefetch)
        ),
        None => outln!(
            "sphere grid: none (the packet queries walk the BVH){}",
            declined_note(accel.grid_declined.as_deref())
        ),
    }
    if let Some(b) = &accel.triangle_bvh {
        // Its bytes are in the total above (and so in the per-sphere figure of a mixed scene).
        outln!(
            "triangle BVH: {} bytes ({} nodes, depth {}, SAH cost {:.2})",
            b.bytes(),
            b.node_count(),
            b.depth,
            b.sah_cost(a.overrides.build_params())
        );
    }
    outln!(
        "time: load {:.1} ms, BVH build {:.1} ms, grid build {:.1} ms",
        ms(load_time),
        ms(accel.build_time),
        ms(accel.grid_build_time)
    );
    Ok(())
}

/// `: why` after "sphere grid: none", when the grid was declined (nothing when the scene has no
/// sphere BVH to grid).
pub fn declined_note(why: Option<&str>) -> String {
    why.map_or(String::new(), |w| format!(": {w}"))
}

/// What the sphere grid line adds inside its parentheses when the grid's reflection and shadow
/// walks prefetch (`SphereGrid::prefetch`).
pub fn prefetch_note(prefetch: bool) -> &'static str {
    if prefetch {
        "; reflection and shadow walks prefetch"
    } else {
        ""
    }
}
