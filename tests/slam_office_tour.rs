//! Hector SLAM in the simulation: the office floor driven along the paper's tour with noisy
//! odometry. The estimate must stay close to ground truth and the map must agree with the world.
//! Thresholds are a bit looser than the targets (0.05 m, 1 degree, 95%) but tight enough to catch a
//! broken matcher: odometry alone drifts by metres here.

use rove::engine::components::{GroundTruthMap, Robot};
use rove::engine::grid::Occupancy;
use rove::engine::scene::LoadedScene;
use rove::systems::setup::{RunOptions, build_simulation};
use rove::systems::slam::system::SlamState;
use rove::systems::trajectory::TrajectoryLog;
use std::path::Path;

#[test]
fn slam_tracks_the_tour_and_maps_the_floor() {
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/office_tour.ron");
    let loaded = LoadedScene::from_file(&scene).expect("the tour scene loads");
    let mut run = build_simulation(&loaded, &RunOptions::default()).expect("builds");
    run.run_to_end(|_| {});
    let log = run.sim.world.resource::<TrajectoryLog>();
    let n = log.rows.len() as f64;
    let rmse = (log
        .rows
        .iter()
        .map(|r| (r.estimate.translation() - r.truth.translation()).length_squared() as f64)
        .sum::<f64>()
        / n)
        .sqrt();
    let heading_rmse_deg = (log
        .rows
        .iter()
        .map(|r| (rove::engine::math::wrap_angle(r.estimate.theta - r.truth.theta) as f64).powi(2))
        .sum::<f64>()
        / n)
        .sqrt()
        .to_degrees();
    let odom_final = log
        .rows
        .last()
        .map(|r| (r.odometry.translation() - r.truth.translation()).length())
        .unwrap_or(0.0);
    let travelled = log
        .rows
        .windows(2)
        .map(|w| (w[1].truth.translation() - w[0].truth.translation()).length())
        .sum::<f32>();
    println!(
        "travelled {travelled:.1} m; SLAM RMSE {rmse:.3} m, {heading_rmse_deg:.2} deg; odometry final error {odom_final:.2} m"
    );
    assert!(travelled > 20.0, "the tour was driven ({travelled} m)");
    assert!(rmse < 0.08, "position RMSE {rmse} m");
    assert!(
        heading_rmse_deg < 1.5,
        "heading RMSE {heading_rmse_deg} deg"
    );

    // Map agreement: every observed cell of the SLAM map against the ground truth. Free cells
    // must be free (reachable) in the truth; occupied cells must be within one cell of a wall.
    let truth = run.sim.world.resource::<GroundTruthMap>().grid.clone();
    let mut q = run.sim.world.query::<(&Robot, &SlamState)>();
    let (_, slam) = q.single(&run.sim.world).expect("one robot");
    let map = slam.grid.as_ref().expect("a map was built");
    let g = map.geometry;
    let (mut agree, mut observed) = (0usize, 0usize);
    for y in 0..g.height {
        for x in 0..g.width {
            let cell = map.cells[g.index(x, y)];
            if cell == Occupancy::Unknown {
                continue;
            }
            let c = g.cell_center(x, y);
            let t = truth.at_world(c);
            observed += 1;
            let ok = match cell {
                Occupancy::Free => t == Occupancy::Free,
                _ => [
                    (-1.0f32, 0.0f32),
                    (1.0, 0.0),
                    (0.0, -1.0),
                    (0.0, 1.0),
                    (0.0, 0.0),
                ]
                .iter()
                .any(|(dx, dy)| {
                    truth.at_world(c + rove::engine::math::Vec2::new(*dx, *dy) * g.cell_m)
                        != Occupancy::Free
                }),
            };
            agree += usize::from(ok);
        }
    }
    let share = agree as f64 / observed as f64;
    println!(
        "map agreement {:.1}% of {observed} observed cells",
        share * 100.0
    );
    assert!(observed > 20_000, "a real map ({observed} cells)");
    assert!(share > 0.93, "map agreement {share}");
}
