//! Determinism in the style of rapier: the same scene and seed give bitwise identical
//! trajectories whatever the thread count.

use rove::engine::scene::LoadedScene;
use rove::systems::setup::{RunOptions, build_simulation};
use rove::systems::trajectory::TrajectoryLog;
use std::path::Path;

fn trajectory_csv(threads: usize, robots: usize) -> String {
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/office_tour.ron");
    let loaded = LoadedScene::from_file(&scene).expect("the tour scene loads");
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("a pool");
    pool.install(|| {
        let options = RunOptions {
            robots: Some(robots),
            duration_secs: Some(6.0),
            trajectory_every_ticks: 1,
            ..Default::default()
        };
        let mut run = build_simulation(&loaded, &options).expect("builds");
        run.run_to_end(|_| {});
        let names = run.robot_names();
        run.sim
            .world
            .resource::<TrajectoryLog>()
            .to_csv(loaded.scene.dt_secs, &names)
    })
}

#[test]
fn trajectories_are_bitwise_identical_for_one_and_two_threads() {
    let one = trajectory_csv(1, 6);
    let two = trajectory_csv(2, 6);
    assert!(
        one.lines().count() > 6 * 200,
        "every tick of every robot was recorded"
    );
    assert!(one == two, "trajectories differ between 1 and 2 threads");
}
