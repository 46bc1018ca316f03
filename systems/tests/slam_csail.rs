//! Hector SLAM on the real MIT CSAIL log (`$ROVE_DATA/carmen/mit-csail.clf` and its Kümmerle
//! relations; default data folder `<workspace>/../shared/data`), scans in file order, odometry as
//! the initial guess. Skips with a message when the data is absent.
//!
//! Measured with this build (`rove slam ../shared/data/carmen/mit-csail.clf --relations ...`):
//! translational mean 0.029 m, median 0.024 m, 0.0% of relations above 0.5 m, rotational
//! median under 0.3 deg; raw odometry alone scores mean 1.70 m, median 0.043 m (the real
//! hector_mapping core: median 0.028 m, 10.1% above 0.5 m, mean 1.47 m). The bounds sit within
//! a small factor of rove's figures, so a SLAM that slid or diverged on even a few percent of
//! the log fails.

use rove_systems::slam::offline::{OfflineOptions, run_log};
use std::path::PathBuf;

fn data_dir() -> PathBuf {
    std::env::var_os("ROVE_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data"))
}

#[test]
fn csail_relations_beat_hector_targets() {
    let log = data_dir().join("carmen/mit-csail.clf");
    let relations = data_dir().join("carmen/mit-csail.relations");
    if !log.exists() || !relations.exists() {
        println!(
            "skipping: {} or {} not found (set ROVE_DATA)",
            log.display(),
            relations.display()
        );
        return;
    }
    let options = OfflineOptions {
        relations: Some(relations),
        ..OfflineOptions::default()
    };
    let report = run_log(&log, &options, &mut |_, _| {}).expect("the CSAIL log runs");
    assert_eq!(
        report.trajectory.len(),
        1988,
        "every FLASER scan is processed"
    );
    let slam = report.slam_metric.expect("relations given");
    let odom = report.odom_metric.expect("relations given");
    println!(
        "slam: {slam:?}\nodometry: {odom:?}\n{:.3} ms/scan",
        report.ms_per_scan()
    );
    assert_eq!(
        slam.matched, 1172,
        "every relation matches a scan stamp within 1 ms"
    );
    let t = slam.translation_m;
    assert!(
        t.median <= 0.030,
        "translational median {:.4} m > 0.030 m",
        t.median
    );
    // Measured 0.0%: one relation in a hundred above 0.5 m already means a broken stretch.
    assert!(
        slam.share_translation_above_half_m <= 0.01,
        "share above 0.5 m {:.3}",
        slam.share_translation_above_half_m
    );
    // Measured 0.029 m (odometry alone: 1.70 m).
    assert!(
        t.mean <= 0.045,
        "translational mean {:.4} m > 0.045 m",
        t.mean
    );
    assert!(
        slam.rotation_deg.median <= 0.5,
        "rotational median {:.3} deg",
        slam.rotation_deg.median
    );
    assert!(
        t.median < odom.translation_m.median,
        "SLAM must beat raw odometry: {t:?} vs {:?}",
        odom.translation_m
    );
    let map = report.slam.to_occupancy_grid(0.5, 0.5).expect("a map");
    let (free, occupied, _) = map.counts();
    assert!(
        free > 100_000 && occupied > 10_000,
        "the map has content: {free} free, {occupied} occupied"
    );
}
