//! Whole-frame and BVH-build benchmarks on the headline scene: `bvh/build_1m` and
//! `frame/million` (packet path, 1280×720, depth 5), at 1 and 2 threads.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use std::path::Path;

use wavetrace::accel::{Accel, SphereSearch, sphere_bounds};
use wavetrace::bvh::{self, BuildParams};
use wavetrace::render::{self, Mode};
use wavetrace::scene;

fn million() -> scene::Scene {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/million_spheres.toml");
    scene::load(&path).expect("million_spheres.toml loads")
}

fn frame(c: &mut Criterion) {
    let scene = million();
    let bounds = sphere_bounds(&scene);
    let mut group = c.benchmark_group("bvh");
    group.sample_size(10);
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        group.bench_function(BenchmarkId::new("build_1m", format!("{threads}t")), |b| {
            b.iter(|| pool.install(|| black_box(bvh::build(&bounds, BuildParams::default()))))
        });
    }
    group.finish();

    let accel = Accel::new(scene, SphereSearch::Bvh, BuildParams::default());
    let (_, check) = render::render(&accel, Mode::Packet, &|| {});
    assert_eq!(
        check.primary_rays(),
        1280 * 720,
        "frame/million renders the full frame"
    );
    let mut group = c.benchmark_group("frame");
    group.sample_size(10);
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        group.bench_function(BenchmarkId::new("million", format!("{threads}t")), |b| {
            b.iter(|| pool.install(|| black_box(render::render(&accel, Mode::Packet, &|| {}))))
        });
    }
    group.finish();
}

criterion_group!(benches, frame);
criterion_main!(benches);
