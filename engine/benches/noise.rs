//! Range-noise benchmark: `RngStream::fill_normals_f32` (the LiDAR's noise, two samples from each
//! 64-bit draw) against the exact `f64` sampler `RngStream::normal` called once per beam, the
//! reference, for a full 1081-beam scan and a 180-beam Stage scan. Criterion reports elements per
//! second, i.e. samples per second.
//!
//! Run: `cargo bench -p rove_engine --bench noise`.

use criterion::{Criterion, Throughput};
use rove_engine::rng::RngStream;
use std::hint::black_box;

fn noise(c: &mut Criterion) {
    let mut group = c.benchmark_group("range noise");
    for beams in [1081usize, 180] {
        group.throughput(Throughput::Elements(beams as u64));
        let mut out = vec![0.0f32; beams];
        let mut rng = RngStream::from_seed(1);
        group.bench_function(format!("fill_normals_f32, {beams} beams"), |b| {
            b.iter(|| {
                rng.fill_normals_f32(&mut out);
                black_box(&out);
            })
        });
        let mut rng = RngStream::from_seed(1);
        group.bench_function(format!("normal (f64, reference), {beams} beams"), |b| {
            b.iter(|| {
                for x in out.iter_mut() {
                    *x = rng.normal() as f32;
                }
                black_box(&out);
            })
        });
    }
    group.finish();
}

criterion::criterion_group!(benches, noise);
criterion::criterion_main!(benches);
