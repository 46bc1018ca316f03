//! Team maps without known starts (`slam: (known_starts: false)`): the office team maps in four
//! frames of its own and finds how they relate from inter-robot scan matches. Every pair must be
//! aligned within a minute, within 0.10 m and 1 degree of the truth, and nobody may touch a wall.

use rove::engine::components::{EstimatedPose, GroundTruthPose};
use rove::engine::scene::LoadedScene;
use rove::systems::metrics::team_alignment;
use rove::systems::robots::TrueMapFrame;
use rove::systems::setup::{RunOptions, build_simulation};
use std::path::Path;

fn office_team() -> LoadedScene {
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/office_team.ron");
    LoadedScene::from_file(&scene).expect("the office team scene loads")
}

/// The office team for `duration_secs` without known starts (scene seed 1).
fn run_unknown_starts(duration_secs: f64) -> rove::systems::setup::SimRun {
    let loaded = office_team();
    let mut run = build_simulation(
        &loaded,
        &RunOptions {
            duration_secs: Some(duration_secs),
            known_starts: Some(false),
            ..Default::default()
        },
    )
    .expect("builds");
    run.sim.check_ambiguities().expect("no ambiguous systems");
    // Each robot starts at the identity of its own frame; the truth says where that lies.
    let mut q = run
        .sim
        .world
        .query::<(&EstimatedPose, &GroundTruthPose, &TrueMapFrame)>();
    for (estimate, truth, frame) in q.iter(&run.sim.world) {
        assert_eq!(estimate.0, rove::engine::math::Pose2::IDENTITY);
        assert_eq!(frame.world_from_map, truth.0);
    }
    run.run_to_end(|_| {});
    run
}

#[test]
fn the_office_team_aligns_every_pair_within_a_minute() {
    let mut run = run_unknown_starts(60.0);
    let alignment = team_alignment(&mut run).expect("unknown starts report their alignment");
    assert_eq!(alignment.pairs.len(), 6);
    for pair in &alignment.pairs {
        println!("{pair:?}");
        let at = pair.aligned_at_secs.expect("every pair is aligned");
        assert!(at <= 60.0, "{pair:?}");
        let (m, deg) = (
            pair.error_m.unwrap_or(f64::NAN),
            pair.error_deg.unwrap_or(f64::NAN),
        );
        assert!(m <= 0.10 && deg <= 1.0, "{pair:?}");
    }
}

#[test]
fn the_office_team_without_known_starts_touches_no_wall() {
    let mut run = run_unknown_starts(60.0);
    assert_eq!(run.contacts(), 0, "a robot touched a wall or a teammate");
}

#[test]
fn unknown_starts_without_slam_is_an_error_naming_the_option() {
    let text = r#"Scene(
        name: "room",
        behaviour: Wander,
        slam: (enabled: false, known_starts: false),
        world: Geometry(walls: [Polyline(points: [(-4, -3), (4, -3), (4, 3), (-4, 3)], closed: true)]),
        robots: [Robot(name: "a", start: (x: -2, y: 0))],
    )"#;
    let err = LoadedScene::from_text(Path::new("room.ron"), text.into())
        .expect_err("unknown starts need SLAM");
    let message = err.to_string();
    assert!(
        message.contains("known_starts") && message.contains("room.ron:4"),
        "{message}"
    );
}
