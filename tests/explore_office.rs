//! The paper's main job: one robot explores the office floor by itself, from its own SLAM map
//! and estimate, past 90% of the reachable free area well within two minutes of simulated time
//! (the paper: 90.36% within 5 minutes).

use rove::engine::scene::LoadedScene;
use rove::systems::explore::system::CoverageState;
use rove::systems::setup::{RunOptions, build_simulation};
use std::path::Path;

#[test]
fn one_robot_maps_ninety_percent_of_the_office_within_two_minutes() {
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/office.ron");
    let loaded = LoadedScene::from_file(&scene).expect("the office scene loads");
    let mut run = build_simulation(
        &loaded,
        &RunOptions {
            duration_secs: Some(125.0),
            ..Default::default()
        },
    )
    .expect("builds");
    run.run_to_end(|_| {});
    let coverage = run.sim.world.resource::<CoverageState>();
    let t90 = coverage.tracker.t90_secs();
    println!(
        "coverage {:.3} at the end, T_90 {t90:?}",
        coverage.tracker.latest()
    );
    assert!(
        t90.is_some_and(|t| t <= 120.0),
        "T_90 {t90:?}, final coverage {}",
        coverage.tracker.latest()
    );
}
