//! Loop closure in the simulation, side by side with Hector alone: Explore-Bench's `room` (a big
//! open room seen with a 3.5 m LiDAR), where Hector's heading drifts and the map comes out
//! rotated and doubled. With the pose-graph back end the same run (same seed) must end with a
//! fraction of the trajectory error and a map that lies on the true walls.

use rove::engine::scene::LoadedScene;
use rove::systems::metrics::{SlamAccuracy, robot_metrics, slam_accuracy};
use rove::systems::setup::{RunOptions, build_simulation};
use std::path::Path;

fn room_run(loop_closure: bool) -> Option<(SlamAccuracy, u32)> {
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/explore_bench_room.ron");
    let loaded = match LoadedScene::from_file(&scene) {
        Ok(loaded) => loaded,
        Err(err) => {
            // The scene reads its map from ../shared/data.
            println!("skipped: {err}");
            return None;
        }
    };
    let options = RunOptions {
        robots: Some(1),
        seed: Some(1),
        loop_closure: Some(loop_closure),
        ..RunOptions::default()
    };
    let mut run = build_simulation(&loaded, &options).expect("builds");
    run.run_to_end(|_| {});
    let contacts = robot_metrics(&mut run)
        .values()
        .map(|m| m.wall_contacts)
        .sum();
    Some((slam_accuracy(&mut run).expect("a trajectory"), contacts))
}

#[test]
fn loop_closure_straightens_the_room_that_hector_alone_bends() {
    let Some((hector, hector_contacts)) = room_run(false) else {
        return;
    };
    let (graph, graph_contacts) = room_run(true).expect("the scene loaded once already");
    let map = |a: &SlamAccuracy| a.map.expect("a map");
    println!(
        "Hector alone: ATE {:.3} m, precision {:.3}, recall {:.3}; with loop closure: ATE {:.3} m, precision {:.3}, recall {:.3}",
        hector.ate_m,
        map(&hector).precision,
        map(&hector).recall,
        graph.ate_m,
        map(&graph).precision,
        map(&graph).recall
    );
    assert!(
        hector.ate_m > 0.5,
        "Hector alone drifts here (else this test shows nothing): ATE {} m",
        hector.ate_m
    );
    assert!(
        graph.ate_m < 0.4 * hector.ate_m,
        "loop closure: ATE {} m against {} m",
        graph.ate_m,
        hector.ate_m
    );
    assert!(
        map(&graph).precision > map(&hector).precision + 0.15
            && map(&graph).recall > map(&hector).recall + 0.1,
        "{:?} against {:?}",
        graph.map,
        hector.map
    );
    assert_eq!(
        (hector_contacts, graph_contacts),
        (0, 0),
        "no robot touches a wall"
    );
}

/// The final position error and the ATE of the ring corridor scene.
fn ring_run(loop_closure: bool) -> (f64, f64) {
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/ring_corridor.ron");
    let loaded = LoadedScene::from_file(&scene).expect("the ring scene loads");
    let options = RunOptions {
        loop_closure: Some(loop_closure),
        ..RunOptions::default()
    };
    let mut run = build_simulation(&loaded, &options).expect("builds");
    run.run_to_end(|_| {});
    let last = *run
        .sim
        .world
        .resource::<rove::systems::trajectory::TrajectoryLog>()
        .rows
        .last()
        .expect("a trajectory");
    let end_error = (last.estimate.translation() - last.truth.translation()).length() as f64;
    let ate = slam_accuracy(&mut run).expect("a trajectory").ate_m;
    (end_error, ate)
}

#[test]
fn a_corridor_that_only_slides_closes_no_false_loop() {
    // Along the ring's straight sides a scan matches a submap anywhere along the corridor; with
    // unknown cells scored low, the match slid 2 m towards the submap's middle and the loop
    // "closed" 2.2 m off (the run ended 2.2 m from the truth against Hector's 0.37 m).
    let (hector_end, hector_ate) = ring_run(false);
    let (graph_end, graph_ate) = ring_run(true);
    println!(
        "ring corridor: Hector alone ends {hector_end:.3} m off (ATE {hector_ate:.3} m), with loop closure {graph_end:.3} m (ATE {graph_ate:.3} m)"
    );
    assert!(
        graph_end <= hector_end + 0.05 && graph_ate <= hector_ate + 0.05,
        "loop closure made the ring worse: {graph_end} m / {graph_ate} m against {hector_end} m / {hector_ate} m"
    );
}
