//! Timings of the exploration cores on a 1000 x 1000 office-like map (0.05 m cells):
//! the distance transform, frontier detection (full and incremental) and coverage.

use criterion::{Criterion, criterion_group, criterion_main};
use rove_engine::grid::{GridGeometry, Occupancy, OccupancyGrid};
use rove_engine::math::Vec2;
use rove_systems::explore::coverage::GroundTruthCoverage;
use rove_systems::explore::distance_field::{DistanceField, DistanceFieldConfig};
use rove_systems::explore::frontier::{CellRect, FrontierConfig, FrontierMap};
use std::hint::black_box;

/// A 50 x 50 m map of 5 m rooms with doors; the left half known, the right half unknown.
fn office(side: u32) -> (OccupancyGrid, OccupancyGrid) {
    let g = GridGeometry::new(Vec2::ZERO, 0.05, side, side);
    let mut truth = OccupancyGrid::filled(g, Occupancy::Free);
    for y in 0..side {
        for x in 0..side {
            let wall =
                (x % 100 == 0 && (y % 100) / 10 != 5) || (y % 100 == 0 && (x % 100) / 10 != 5);
            if wall || x == side - 1 || y == side - 1 {
                truth.set(x as i64, y as i64, Occupancy::Occupied);
            }
        }
    }
    let mut seen = truth.clone();
    for y in 0..side {
        for x in side / 2..side {
            seen.set(x as i64, y as i64, Occupancy::Unknown);
        }
    }
    (truth, seen)
}

fn bench(c: &mut Criterion) {
    let (truth, seen) = office(1000);
    let start = Vec2::new(2.5, 2.5);
    let mut field = DistanceField::new(DistanceFieldConfig::default());
    c.bench_function("distance_field_1000x1000", |b| {
        b.iter(|| black_box(field.compute(black_box(&seen), start)))
    });
    let mut frontiers = FrontierMap::new(FrontierConfig::default());
    c.bench_function("frontiers_full_1000x1000", |b| {
        b.iter(|| frontiers.recompute_all(black_box(&seen)))
    });
    let mut edited = seen.clone();
    frontiers.recompute_all(&edited);
    let mut k = 0u32;
    c.bench_function("frontiers_incremental_80x80", |b| {
        b.iter(|| {
            // Reveal an 80 x 80 patch (a scan's worth at 0.05 m) along the frontier.
            let y0 = (k * 80) % 920;
            k += 1;
            for y in y0..y0 + 80 {
                for x in 500..580 {
                    let v = truth.get(x, y as i64);
                    edited.set(x, y as i64, v);
                }
            }
            frontiers.update(&edited, Some(CellRect::new(500, y0, 580, y0 + 80)));
            black_box(frontiers.frontiers().len())
        })
    });
    let mut coverage = GroundTruthCoverage::new(&truth);
    let maps: Vec<&OccupancyGrid> = (0..16).map(|_| &seen).collect();
    c.bench_function("coverage_16_maps_1000x1000", |b| {
        b.iter(|| black_box(coverage.measure(black_box(&maps)).union))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
