//! The offline runner: Hector SLAM over a CARMEN log, in file order, with the relations metric,
//! and the writers of its outputs (Nav2 map, trajectory CSV). Used by `rove slam` and the tests.

use super::backend::LoopClosureConfig;
use super::relations::{self, RelationsError, RelationsMetric};
use super::{ConfigError, GraphSlam, HectorConfig, MatchQuality, MatchStatus};
use rove_engine::formats::carmen::{self, CarmenError, CarmenOptions, CarmenRecord};
use rove_engine::formats::nav2;
use rove_engine::grid::{Occupancy, OccupancyGrid};
use rove_engine::math::Pose2;
use std::path::{Path, PathBuf};

/// Settings of [`run_log`].
#[derive(Clone, Debug)]
pub struct OfflineOptions {
    /// The SLAM settings.
    pub config: HectorConfig,
    /// Give the logged odometry to SLAM (as the initial guess). `false` (`--no-odom`) runs pure
    /// scan matching. Default true.
    pub use_odometry: bool,
    /// Count and skip malformed log lines instead of failing. Default false.
    pub skip_bad_lines: bool,
    /// A `.relations` file to evaluate the trajectory against. Default none.
    pub relations: Option<PathBuf>,
    /// Largest distance between a relation stamp and a scan stamp to match them, seconds.
    /// Default 0.001.
    pub stamp_tolerance_secs: f64,
    /// The pose-graph back end's settings (`--loop-closure`); `None` runs Hector alone.
    /// Default none (see the README for why).
    pub loop_closure: Option<LoopClosureConfig>,
}

impl Default for OfflineOptions {
    fn default() -> Self {
        Self {
            config: HectorConfig::default(),
            use_odometry: true,
            skip_bad_lines: false,
            relations: None,
            stamp_tolerance_secs: 1e-3,
            loop_closure: None,
        }
    }
}

/// Errors of the offline runner.
#[derive(Debug, thiserror::Error)]
pub enum OfflineError {
    /// The log could not be read or parsed.
    #[error(transparent)]
    Log(#[from] CarmenError),
    /// The relations could not be read or parsed.
    #[error(transparent)]
    Relations(#[from] RelationsError),
    /// The SLAM settings are out of range.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// An output could not be written.
    #[error("{path}: cannot write")]
    Write {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
}

/// One pose of the estimated trajectory.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrajectoryPoint {
    /// The scan's (IPC) timestamp, seconds.
    pub stamp_secs: f64,
    /// The SLAM estimate of the sensor pose: after the whole log, with loop closure, the
    /// optimised trajectory (what the map is drawn from).
    pub pose: Pose2,
    /// The estimate when the scan was processed (the front end's, corrected by the loop
    /// closures found up to then).
    pub online_pose: Pose2,
    /// The logged odometry pose of the sensor.
    pub odom_pose: Pose2,
    /// What SLAM made of the scan.
    pub status: MatchStatus,
    /// The match's quality figures.
    pub quality: MatchQuality,
}

/// The outcome of [`run_log`].
#[derive(Debug)]
pub struct Report {
    /// The SLAM state after the last scan (map and pose; with loop closure, the back end's
    /// keyframes, closures and counters).
    pub slam: GraphSlam,
    /// One entry per scan, in file order.
    pub trajectory: Vec<TrajectoryPoint>,
    /// Malformed lines skipped (with `skip_bad_lines`).
    pub skipped_lines: usize,
    /// Scans integrated into the map.
    pub map_updates: usize,
    /// Scans whose match was rejected.
    pub rejected: usize,
    /// Scans whose match was degenerate.
    pub degenerate: usize,
    /// Gauss-Newton iterations over all scans and levels.
    pub iterations: usize,
    /// Wall time of the SLAM updates alone (no parsing), seconds.
    pub slam_secs: f64,
    /// The metric of the SLAM trajectory, with relations.
    pub slam_metric: Option<RelationsMetric>,
    /// The metric of the raw odometry, with relations (the baseline).
    pub odom_metric: Option<RelationsMetric>,
    /// With loop closure, the metric of the online estimates (before the final optimisation).
    pub online_metric: Option<RelationsMetric>,
}

impl Report {
    /// Mean SLAM time per scan, milliseconds.
    pub fn ms_per_scan(&self) -> f64 {
        if self.trajectory.is_empty() {
            0.0
        } else {
            self.slam_secs * 1e3 / self.trajectory.len() as f64
        }
    }
}

/// Runs SLAM over the laser scans of the CARMEN log at `path` in file order. `progress(done,
/// total)` is called after each scan.
pub fn run_log(
    path: &Path,
    options: &OfflineOptions,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Report, OfflineError> {
    let log = carmen::read_log(
        path,
        CarmenOptions {
            skip_bad_lines: options.skip_bad_lines,
        },
    )?;
    let relations = match &options.relations {
        Some(relations_path) => Some(relations::read_relations(relations_path)?),
        None => None,
    };
    let mut slam = GraphSlam::new(options.config.clone(), options.loop_closure.clone())?;
    let total = log.lasers().count();
    let mut keyframe_of_scan: Vec<Option<usize>> = Vec::with_capacity(total);
    let mut trajectory = Vec::with_capacity(total);
    let (mut map_updates, mut rejected, mut degenerate) = (0, 0, 0);
    let mut slam_secs = 0.0;
    let mut iterations = 0;
    for record in &log.records {
        let CarmenRecord::Laser(laser) = record else {
            continue;
        };
        let scan = laser.to_laser_scan();
        let odom = options.use_odometry.then_some(laser.odom_from_laser);
        let started = std::time::Instant::now();
        let update = slam.update(&scan, odom);
        slam_secs += started.elapsed().as_secs_f64();
        map_updates += update.map_updated as usize;
        iterations += update.quality.iterations;
        rejected += (update.status == MatchStatus::Rejected) as usize;
        degenerate += (update.status == MatchStatus::Degenerate) as usize;
        keyframe_of_scan.push(slam.latest_keyframe());
        trajectory.push(TrajectoryPoint {
            stamp_secs: laser.ipc_stamp_secs,
            pose: update.pose,
            online_pose: update.pose,
            odom_pose: laser.odom_from_laser,
            status: update.status,
            quality: update.quality,
        });
        progress(trajectory.len(), total);
    }
    // The final trajectory: each scan relative to its keyframe's optimised pose.
    let started = std::time::Instant::now();
    for (point, keyframe) in trajectory.iter_mut().zip(&keyframe_of_scan) {
        point.pose = slam.optimized_pose(point.online_pose, *keyframe);
    }
    // And the map drawn from it, when the graph moved since the last rendering.
    slam.finish();
    slam_secs += started.elapsed().as_secs_f64();
    let closed_loops = slam.back_end().is_some_and(|b| !b.closures().is_empty());
    let (slam_metric, odom_metric, online_metric) = match relations {
        Some(relations) => {
            let stamps: Vec<f64> = trajectory.iter().map(|p| p.stamp_secs).collect();
            let poses: Vec<Pose2> = trajectory.iter().map(|p| p.pose).collect();
            let odom: Vec<Pose2> = trajectory.iter().map(|p| p.odom_pose).collect();
            let tol = options.stamp_tolerance_secs;
            let online: Vec<Pose2> = trajectory.iter().map(|p| p.online_pose).collect();
            (
                Some(relations::evaluate(&relations, &stamps, &poses, tol)),
                Some(relations::evaluate(&relations, &stamps, &odom, tol)),
                closed_loops.then(|| relations::evaluate(&relations, &stamps, &online, tol)),
            )
        }
        None => (None, None, None),
    };
    Ok(Report {
        slam,
        trajectory,
        skipped_lines: log.skipped_lines,
        map_updates,
        rejected,
        degenerate,
        iterations,
        slam_secs,
        slam_metric,
        odom_metric,
        online_metric,
    })
}

/// Writes `contents` to `path` atomically (the engine's [`nav2::write_atomically`]).
pub fn write_atomically(path: &Path, contents: &[u8]) -> Result<(), OfflineError> {
    nav2::write_atomically(path, contents).map_err(|source| OfflineError::Write {
        path: path.to_path_buf(),
        source,
    })
}

/// The Nav2 map_server files of a trinary grid (the engine's [`nav2::map_bytes`]).
pub fn nav2_map_bytes(grid: &OccupancyGrid, image_name: &str) -> (Vec<u8>, String) {
    nav2::map_bytes(grid, image_name)
}

/// The smallest sub-grid holding every known (free or occupied) cell, plus `margin_cells` of
/// unknown around it; the grid itself when nothing is known.
pub fn crop_to_known(grid: &OccupancyGrid, margin_cells: u32) -> OccupancyGrid {
    let g = &grid.geometry;
    let (mut x0, mut y0, mut x1, mut y1) = (u32::MAX, u32::MAX, 0u32, 0u32);
    for y in 0..g.height {
        for x in 0..g.width {
            if grid.cells[g.index(x, y)] != Occupancy::Unknown {
                x0 = x0.min(x);
                y0 = y0.min(y);
                x1 = x1.max(x);
                y1 = y1.max(y);
            }
        }
    }
    if x0 > x1 {
        return grid.clone();
    }
    let (x0, y0) = (
        x0.saturating_sub(margin_cells),
        y0.saturating_sub(margin_cells),
    );
    let (x1, y1) = (
        (x1 + margin_cells).min(g.width - 1),
        (y1 + margin_cells).min(g.height - 1),
    );
    let geometry = rove_engine::grid::GridGeometry::new(
        g.origin_m + rove_engine::math::Vec2::new(x0 as f32, y0 as f32) * g.cell_m,
        g.cell_m,
        x1 - x0 + 1,
        y1 - y0 + 1,
    );
    let mut cells = Vec::with_capacity(geometry.len());
    for y in y0..=y1 {
        cells.extend_from_slice(&grid.cells[g.index(x0, y)..=g.index(x1, y)]);
    }
    OccupancyGrid { geometry, cells }
}

/// Writes `<dir>/<stem>.pgm` and `<dir>/<stem>.yaml` (atomically); returns the YAML path.
pub fn write_nav2_map(
    grid: &OccupancyGrid,
    dir: &Path,
    stem: &str,
) -> Result<PathBuf, OfflineError> {
    let image_name = format!("{stem}.pgm");
    let (pgm, yaml) = nav2_map_bytes(grid, &image_name);
    write_atomically(&dir.join(&image_name), &pgm)?;
    let yaml_path = dir.join(format!("{stem}.yaml"));
    write_atomically(&yaml_path, yaml.as_bytes())?;
    Ok(yaml_path)
}

/// The trajectory as CSV: `stamp,x,y,theta,odom_x,odom_y,odom_theta,status,correction_m,
/// correction_rad,eigen_min,eigen_max,mean_residual`.
pub fn trajectory_csv(trajectory: &[TrajectoryPoint]) -> String {
    let mut csv = String::from(
        "stamp,x,y,theta,odom_x,odom_y,odom_theta,status,correction_m,correction_rad,eigen_min,eigen_max,mean_residual\n",
    );
    for p in trajectory {
        let q = &p.quality;
        csv.push_str(&format!(
            "{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:?},{:.5},{:.5},{:.4},{:.4},{:.4}\n",
            p.stamp_secs,
            p.pose.x,
            p.pose.y,
            p.pose.theta,
            p.odom_pose.x,
            p.odom_pose.y,
            p.odom_pose.theta,
            p.status,
            q.correction_m,
            q.correction_rad,
            q.translation_eigenvalues.0,
            q.translation_eigenvalues.1,
            q.mean_residual
        ));
    }
    csv
}

#[cfg(test)]
mod tests {
    use super::*;
    use rove_engine::grid::GridGeometry;
    use rove_engine::math::Vec2;

    #[test]
    fn pgm_rows_are_flipped_and_shades_trinary() {
        let mut grid = OccupancyGrid::filled(
            GridGeometry::new(Vec2::new(-1.0, 2.0), 0.5, 3, 2),
            Occupancy::Unknown,
        );
        grid.set(0, 0, Occupancy::Occupied);
        grid.set(2, 1, Occupancy::Free);
        let (pgm, yaml) = nav2_map_bytes(&grid, "m.pgm");
        let header_end = pgm.len() - 6;
        assert!(pgm.starts_with(b"P5\n"));
        assert_eq!(
            &pgm[header_end..],
            &[205, 205, 254, 0, 205, 205],
            "top row (y = 1) first"
        );
        assert!(
            yaml.contains("origin: [-1, 2, 0.0]") && yaml.contains("mode: trinary"),
            "{yaml}"
        );
    }

    #[test]
    fn crop_keeps_known_cells_in_place() {
        let mut grid = OccupancyGrid::filled(
            GridGeometry::new(Vec2::new(-1.0, 2.0), 0.5, 10, 8),
            Occupancy::Unknown,
        );
        grid.set(3, 2, Occupancy::Occupied);
        grid.set(5, 4, Occupancy::Free);
        let cropped = crop_to_known(&grid, 1);
        assert_eq!((cropped.geometry.width, cropped.geometry.height), (5, 5));
        let world = grid.geometry.cell_center(3, 2);
        assert_eq!(
            cropped.at_world(world),
            Occupancy::Occupied,
            "same world position"
        );
        assert_eq!(
            cropped.at_world(grid.geometry.cell_center(5, 4)),
            Occupancy::Free
        );
        assert_eq!(cropped.counts(), (1, 1, 23));
    }

    #[test]
    fn atomic_write_replaces_file() {
        let dir = std::env::temp_dir().join(format!("rove-slam-offline-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let path = dir.join("a.txt");
        write_atomically(&path, b"one").expect("write");
        write_atomically(&path, b"two").expect("rewrite");
        assert_eq!(std::fs::read(&path).expect("read"), b"two");
        let err = write_atomically(&dir.join("missing/b.txt"), b"x").expect_err("no such folder");
        assert!(err.to_string().contains("missing/b.txt"), "{err}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
