//! Determinism in the style of rapier: the same scene and seed give bitwise identical
//! trajectories whatever the thread count.

use rove::engine::scene::LoadedScene;
use rove::systems::setup::{RunOptions, build_simulation};
use std::path::Path;

/// `f` on a rayon pool of `threads` threads, with the shipped scene `name` loaded.
fn on_threads<T: Send>(threads: usize, name: &str, f: impl FnOnce(&LoadedScene) -> T + Send) -> T {
    let scene = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenes")
        .join(name);
    let loaded = LoadedScene::from_file(&scene).expect("the shipped scene loads");
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("a pool")
        .install(|| f(&loaded))
}

fn trajectory_csv(threads: usize, robots: usize) -> String {
    on_threads(threads, "office_tour.ron", |loaded| {
        let options = RunOptions {
            robots: Some(robots),
            duration_secs: Some(6.0),
            trajectory_every_ticks: 1,
            ..Default::default()
        };
        let mut run = build_simulation(loaded, &options).expect("builds");
        run.run_to_end(|_| {});
        run.trajectory_csv()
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

/// The office team exploring for 60 s with loop closure: the trajectories and the number of
/// loop closures accepted.
fn loop_closure_run(threads: usize) -> (String, usize) {
    on_threads(threads, "office_team.ron", |loaded| {
        let options = RunOptions {
            duration_secs: Some(60.0),
            loop_closure: Some(true),
            ..Default::default()
        };
        let mut run = build_simulation(loaded, &options).expect("builds");
        run.run_to_end(|_| {});
        let mut q = run
            .sim
            .world
            .query::<&rove::systems::slam::system::SlamState>();
        let closures = q
            .iter(&run.sim.world)
            .filter_map(|s| s.slam.back_end())
            .map(|b| b.closures().len())
            .sum();
        (run.trajectory_csv(), closures)
    })
}

#[test]
fn loop_closure_gives_the_same_run_on_one_two_and_three_threads() {
    let (one, closures) = loop_closure_run(1);
    assert!(closures > 0, "the team closes loops in a minute");
    for threads in [2, 3] {
        let (other, other_closures) = loop_closure_run(threads);
        assert_eq!(closures, other_closures, "{threads} threads");
        assert!(
            one == other,
            "trajectories differ between 1 and {threads} threads"
        );
    }
}

/// The office team for 20 s without known starts: the trajectories and the accepted pair
/// alignments.
fn unknown_starts_run(threads: usize) -> (String, String) {
    on_threads(threads, "office_team.ron", |loaded| {
        let options = RunOptions {
            duration_secs: Some(20.0),
            known_starts: Some(false),
            ..Default::default()
        };
        let mut run = build_simulation(loaded, &options).expect("builds");
        run.run_to_end(|_| {});
        let frames = run
            .sim
            .world
            .resource::<rove::systems::slam::system::TeamFrames>();
        let accepted = format!("{:?}", frames.alignment.accepted());
        (run.trajectory_csv(), accepted)
    })
}

#[test]
fn unknown_starts_give_the_same_run_on_one_two_and_three_threads() {
    let (one, accepted) = unknown_starts_run(1);
    assert!(
        accepted.contains("low_from_high"),
        "the team aligns in 20 s: {accepted}"
    );
    for threads in [2, 3] {
        let (other, other_accepted) = unknown_starts_run(threads);
        assert_eq!(accepted, other_accepted, "{threads} threads");
        assert!(
            one == other,
            "trajectories differ between 1 and {threads} threads"
        );
    }
}
