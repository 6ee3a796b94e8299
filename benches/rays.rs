//! Ray-class throughput, single thread, packet against scalar, on the same rays through the same
//! `Accel`: `primary`, `shadow`, `bounce1`, `bounce2` on a brute-force scene of 64 spheres, on
//! `hundred_spheres.toml`, `million_spheres.toml` and `dense_field_100k.toml` (BVH), plus the
//! single-ray walk of the 8-wide BVH (`wide`). Each benchmark first checks that the forms give
//! the same hits.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;
use std::path::Path;

use wavetrace::accel::{Accel, QueryStats, SphereSearch};
use wavetrace::bvh::BuildParams;
use wavetrace::geometry::{Ray1, RayPacket8};
use wavetrace::render::reference::record_rays;
use wavetrace::scene::{self, Scene};

fn shipped(name: &str, w: u32, h: u32) -> Scene {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenes")
        .join(name);
    let mut s = scene::load(&path).expect("shipped scene loads");
    s.camera.width = w;
    s.camera.height = h;
    s
}

/// 64 spheres in a 4 × 4 × 4 block, half mirrors, over a floor: searched by brute force.
fn brute_64() -> Scene {
    let mut text = String::from(
        "[camera]\nposition = [0.0, 3.0, -12.0]\nlook_at = [0.0, 1.5, 0.0]\nvfov = 45.0\nwidth = 320\nheight = 180\n\
         [[materials]]\nkind = \"diffuse\"\ncolor = [0.7, 0.7, 0.7]\n\
         [[materials]]\nkind = \"mirror\"\ncolor = [0.9, 0.9, 0.9]\n\
         [[lights]]\nposition = [4.0, 10.0, -6.0]\nintensity = 100.0\n\
         [[planes]]\nnormal = [0.0, 1.0, 0.0]\nmaterial = 0\n",
    );
    for i in 0..64 {
        let (x, y, z) = (i % 4, (i / 4) % 4, i / 16);
        text += &format!(
            "[[spheres]]\ncenter = [{}, {}, {}]\nradius = 0.45\nmaterial = {}\n",
            x as f32 - 1.5,
            y as f32 + 0.5,
            z as f32 - 1.5,
            i % 2
        );
    }
    scene::load_str(&text, "brute64.toml", Path::new(".")).expect("inline scene loads")
}

fn packets(rays: &[Ray1<f32>]) -> Vec<RayPacket8> {
    rays.chunks(8)
        .map(|c| {
            let mut full = [c[0]; 8];
            full[..c.len()].copy_from_slice(c);
            RayPacket8::from_rays(&full, (1u32 << c.len()) - 1)
        })
        .collect()
}

/// Panics unless scalar and packet queries agree on every ray (t bits and primitive).
fn check_closest(accel: &Accel, rays: &[Ray1<f32>], packets: &[RayPacket8]) {
    let mut q = QueryStats::default();
    for (k, p) in packets.iter().enumerate() {
        let h8 = accel.closest8(p, &mut q);
        for lane in 0..(rays.len() - 8 * k).min(8) {
            let h1 = accel.closest1(&rays[8 * k + lane], &mut q);
            let hw = accel.closest1_wide(&rays[8 * k + lane], &mut q);
            assert_eq!(hw, h1, "ray {}: wide != scalar", 8 * k + lane);
            let h = h8.lane(lane);
            assert!(
                h.prim == h1.prim && h.t.to_bits() == h1.t.to_bits(),
                "ray {}: packet {:?} != scalar {:?}",
                8 * k + lane,
                h,
                h1
            );
        }
    }
}

fn check_occluded(accel: &Accel, rays: &[Ray1<f32>], packets: &[RayPacket8]) {
    let mut q = QueryStats::default();
    for (k, p) in packets.iter().enumerate() {
        let m = wavetrace::simd::mask_bits(accel.occluded8(p, &mut q));
        for lane in 0..(rays.len() - 8 * k).min(8) {
            let o1 = accel.occluded1(&rays[8 * k + lane], &mut q);
            assert_eq!(m & (1 << lane) != 0, o1, "shadow ray {}", 8 * k + lane);
        }
    }
}

fn bench_scene(c: &mut Criterion, name: &str, accel: &mut Accel) {
    accel.build_wide();
    let accel = &*accel;
    let sets = record_rays(accel);
    let mut classes: Vec<(String, &Vec<Ray1<f32>>, bool)> = Vec::new();
    for (k, rays) in sets.closest.iter().enumerate().take(3) {
        let class = if k == 0 {
            "primary".to_string()
        } else {
            format!("bounce{k}")
        };
        classes.push((class, rays, false));
    }
    classes.push(("shadow".into(), &sets.shadow, true));
    for (class, rays, shadow) in classes {
        if rays.len() < 64 {
            continue;
        }
        let packs = packets(rays);
        if shadow {
            check_occluded(accel, rays, &packs);
        } else {
            check_closest(accel, rays, &packs);
        }
        let mut group = c.benchmark_group(&class);
        group.throughput(Throughput::Elements(rays.len() as u64));
        group.sample_size(10);
        group.bench_function(BenchmarkId::new("scalar", name), |b| {
            b.iter(|| {
                let mut q = QueryStats::default();
                let mut n = 0u32;
                for r in rays.iter() {
                    n += if shadow {
                        accel.occluded1(r, &mut q) as u32
                    } else {
                        accel.closest1(r, &mut q).is_hit() as u32
                    };
                }
                black_box(n)
            })
        });
        if accel.sphere_wide.is_some() {
            group.bench_function(BenchmarkId::new("wide", name), |b| {
                b.iter(|| {
                    let mut q = QueryStats::default();
                    let mut n = 0u32;
                    for r in rays.iter() {
                        n += if shadow {
                            accel.occluded1_wide(r, &mut q) as u32
                        } else {
                            accel.closest1_wide(r, &mut q).is_hit() as u32
                        };
                    }
                    black_box(n)
                })
            });
        }
        group.bench_function(BenchmarkId::new("packet", name), |b| {
            b.iter(|| {
                let mut q = QueryStats::default();
                let mut n = 0u32;
                for p in packs.iter() {
                    n += if shadow {
                        wavetrace::simd::mask_bits(accel.occluded8(p, &mut q)).count_ones()
                    } else {
                        wavetrace::simd::u_to_array(accel.closest8(p, &mut q).prim)[0]
                    };
                }
                black_box(n)
            })
        });
        group.finish();
    }
}

fn rays(c: &mut Criterion) {
    // The queries run on the benchmark's own thread: single-threaded by construction.
    {
        let mut brute = Accel::new(brute_64(), SphereSearch::BruteForce, BuildParams::default());
        bench_scene(c, "brute64", &mut brute);
        let mut hundred = Accel::new(
            shipped("hundred_spheres.toml", 320, 180),
            SphereSearch::Bvh,
            BuildParams::default(),
        );
        bench_scene(c, "hundred", &mut hundred);
        let mut million = Accel::new(
            shipped("million_spheres.toml", 640, 360),
            SphereSearch::Bvh,
            BuildParams::default(),
        );
        bench_scene(c, "million", &mut million);
        drop(million);
        let mut dense = Accel::new(
            shipped("dense_field_100k.toml", 640, 360),
            SphereSearch::Bvh,
            BuildParams::default(),
        );
        bench_scene(c, "dense100k", &mut dense);
    }
}

criterion_group!(benches, rays);
criterion_main!(benches);
