//! `rove bench sim`: simulation throughput — LiDAR rays per second, robot-ticks per second and
//! real-time factor for 1, 16, 256 and 1024 robots in the office scene (tiled into a larger
//! floor beyond 16 robots: a 20 x 20 m office holds 16 Huskies comfortably, not 1024), with
//! 1 and 2 threads, for the full 1081-beam 40 Hz LiDAR and Stage's benchmark laser (180 beams,
//! 8 m, 10 Hz; at rove's 25 ms tick and at Stage's own 100 ms step). It first measures the
//! exact angular sweep against parry2d's BVH ray cast, the reference, on the same poses.

use crate::scene_arg::{EMBEDDED_OFFICE, load_scene};
use anyhow::Result;
use bevy_ecs::prelude::*;
use clap::Subcommand;
use rove_engine::components::{
    Body, GroundTruthMap, GroundTruthPose, Lidar, LidarHint, MotionStatus, Robot, WorldGeometry,
};
use rove_engine::grid::Occupancy;
use rove_engine::math::{Pose2, Real};
use rove_engine::rng::RngStream;
use rove_engine::scene::{
    Behaviour, LidarSpec, LoadedScene, PoseSpec, RobotSpec, Scene, WallSpec, WorldSpec,
};
use rove_engine::world::{
    BeamPattern, Occluders, ScanHint, ScanScratch, ScanStats, cast_scan, cast_scan_hinted,
};
use rove_systems::lidar::{longest_range_m, robot_footprints};
use rove_systems::setup::{RunOptions, build_simulation};
use std::path::Path;
use std::time::Instant;

/// Benchmarks.
#[derive(Subcommand)]
pub enum BenchCommand {
    /// Simulation throughput table (ray casting, robots, threads).
    Sim {
        /// Largest robot count to run (1, 16, 256, 1024 up to this).
        #[arg(long, default_value_t = 1024)]
        max_robots: usize,
        /// Simulated seconds per measurement (at least; a row runs on until `min_wall_secs`).
        #[arg(long, default_value_t = 2.0)]
        sim_secs: f64,
        /// Shortest wall-clock time of a row, seconds: fast rows run more ticks so that a row
        /// is not a few milliseconds of noise. Default 1.
        #[arg(long, default_value_t = 1.0)]
        min_wall_secs: f64,
        /// Only these robot counts (comma separated); default 1,16,256,1024 up to `max_robots`.
        #[arg(long, value_delimiter = ',')]
        robots: Vec<usize>,
        /// Only these thread counts (comma separated); default 1,2.
        #[arg(long, value_delimiter = ',', default_values_t = [1usize, 2])]
        threads: Vec<usize>,
        /// Which LiDAR rows: `full`, `stage` or `all` (default).
        #[arg(long, default_value = "all")]
        lidar: String,
        /// Skip the sweep-against-parry2d ray casting comparison.
        #[arg(long)]
        no_raycast: bool,
        /// Simulation ticks of the Stage rows, milliseconds (comma separated): rove's 25 (the
        /// full LiDAR's 40 Hz) and Stage's own 100 (its `interval_sim`, the step of its 2008
        /// benchmark). Each must divide the laser's 100 ms period.
        #[arg(long, value_delimiter = ',', default_values_t = [25u32, 100])]
        stage_tick_ms: Vec<u32>,
        /// Which worlds: `office` (the tiled office, Husky bodies, both LiDARs), `cave`
        /// (Stage's benchmark: the cave bitmap with wandering Pioneers at Stage's density, its
        /// laser, its 100 ms step; 100, 1000 and 10,000 robots unless `--robots` says), or
        /// `all` (default; the cave rows are skipped, with the reason, when its bitmap in
        /// ../shared/data is absent).
        #[arg(long, default_value = "all")]
        world: String,
        /// Robot counts of the cave rows (comma separated); default 100,1000,10000 (the
        /// shipped 16, 51 and 161 m scenes; other counts scale the 16 m cave to Stage's density).
        #[arg(long, value_delimiter = ',', default_values_t = CAVE_ROBOTS)]
        cave_robots: Vec<usize>,
        /// Runs per row; the row shows the median real-time factor's run. Default 1.
        #[arg(long, default_value_t = 1)]
        repeats: usize,
        /// Also write every row (and every repeat) as JSON to this file.
        #[arg(long)]
        json: Option<std::path::PathBuf>,
    },
    /// SLAM speed: Hector alone against loop closure, offline on a CARMEN log and on the
    /// office run.
    Slam(super::bench_slam::Args),
    /// What recording costs: runs with and without the recorders, in alternating pairs, one
    /// at a time and two at a time, wall and CPU time.
    Record(super::bench_record::Args),
    /// Many robots for a long simulated time, checked every tick by independent code: no
    /// footprint overlaps a wall or another robot, and memory does not grow.
    Soak(super::bench_soak::Args),
}

/// The Stage laser's period, milliseconds (10 Hz).
const STAGE_PERIOD_MS: u32 = 100;

/// Which rows of the simulation table to run.
struct SimRows {
    /// Office robot counts.
    robots: Vec<usize>,
    /// Cave robot counts (empty: no cave rows).
    cave_robots: Vec<usize>,
    repeats: usize,
    json: Option<std::path::PathBuf>,
    threads: Vec<usize>,
    full: bool,
    stage: bool,
    stage_tick_ms: Vec<u32>,
    sim_secs: f64,
    min_wall_secs: f64,
}

/// Runs a benchmark.
pub fn run(cmd: BenchCommand) -> Result<()> {
    match cmd {
        BenchCommand::Slam(args) => super::bench_slam::run(args),
        BenchCommand::Soak(args) => super::bench_soak::run(args),
        BenchCommand::Record(args) => super::bench_record::run(args),
        BenchCommand::Sim {
            max_robots,
            sim_secs,
            min_wall_secs,
            robots,
            threads,
            lidar,
            no_raycast,
            stage_tick_ms,
            world,
            cave_robots,
            repeats,
            json,
        } => {
            let (office, cave) = match world.as_str() {
                "all" => (true, true),
                "office" => (true, false),
                "cave" => (false, true),
                other => anyhow::bail!("--world {other}: expected office, cave or all"),
            };
            if repeats == 0 {
                anyhow::bail!("--repeats 0: a row needs at least one run");
            }
            let cave_robots = if cave { cave_robots } else { Vec::new() };
            let cave_robots = if cave && world == "all" {
                match cave_bitmap_missing() {
                    Some(reason) => {
                        println!("cave rows skipped: {reason}");
                        Vec::new()
                    }
                    None => cave_robots,
                }
            } else {
                cave_robots
            };
            let robots = if !office {
                Vec::new()
            } else if robots.is_empty() {
                [1usize, 16, 256, 1024]
                    .into_iter()
                    .filter(|n| *n <= max_robots)
                    .collect()
            } else {
                robots
            };
            let (full, stage) = match lidar.as_str() {
                "all" => (true, true),
                "full" => (true, false),
                "stage" => (false, true),
                other => anyhow::bail!("--lidar {other}: expected full, stage or all"),
            };
            if let Some(bad) = stage_tick_ms
                .iter()
                .find(|&&ms| !STAGE_PERIOD_MS.is_multiple_of(ms))
            {
                anyhow::bail!(
                    "--stage-tick-ms {bad}: the Stage laser fires every {STAGE_PERIOD_MS} ms, so a tick must divide {STAGE_PERIOD_MS} (for example 25 or 100)"
                );
            }
            if !no_raycast && office {
                let office = LoadedScene::from_text(
                    Path::new("<embedded>/office.ron"),
                    EMBEDDED_OFFICE.to_string(),
                )?;
                bench_raycast(&office)?;
                bench_raycast(&tiled_office(1024, LidarSpec::default())?)?;
            }
            bench_sim(&SimRows {
                robots,
                cave_robots,
                repeats,
                json,
                threads,
                full,
                stage,
                stage_tick_ms,
                sim_secs,
                min_wall_secs,
            })
        }
    }
}

/// The 16 start poses of one office tile (hall and rooms), facing north.
const TILE_STARTS: [(Real, Real); 16] = [
    (0.0, 0.0),
    (1.5, 0.0),
    (0.0, -2.0),
    (1.5, -2.0),
    (0.0, 3.0),
    (1.5, 3.0),
    (0.0, 6.0),
    (1.5, 6.0),
    (-1.5, 11.0),
    (1.0, 12.0),
    (-5.0, -1.0),
    (-8.0, 3.8),
    (-5.0, 8.5),
    (-6.0, 13.5),
    (7.0, 0.0),
    (7.0, 10.0),
];

fn shift(p: (Real, Real), dx: Real, dy: Real) -> (Real, Real) {
    (p.0 + dx, p.1 + dy)
}

fn shift_wall(w: &WallSpec, dx: Real, dy: Real) -> WallSpec {
    match w {
        WallSpec::Segment(a, b) => WallSpec::Segment(shift(*a, dx, dy), shift(*b, dx, dy)),
        WallSpec::Polyline { points, closed } => WallSpec::Polyline {
            points: points.iter().map(|p| shift(*p, dx, dy)).collect(),
            closed: *closed,
        },
        WallSpec::Box {
            center,
            size,
            angle_deg,
        } => WallSpec::Box {
            center: shift(*center, dx, dy),
            size: *size,
            angle_deg: *angle_deg,
        },
        WallSpec::Polygon(points) => {
            WallSpec::Polygon(points.iter().map(|p| shift(*p, dx, dy)).collect())
        }
    }
}

/// The office tiled `side x side` times with `robots` robots (16 per tile at most).
fn tiled_office(robots: usize, lidar: LidarSpec) -> Result<LoadedScene> {
    let office = LoadedScene::from_text(
        Path::new("<embedded>/office.ron"),
        EMBEDDED_OFFICE.to_string(),
    )?;
    let WorldSpec::Geometry { walls } = &office.scene.world else {
        anyhow::bail!("the office scene is geometric")
    };
    let tiles = robots.div_ceil(TILE_STARTS.len()).max(1);
    let side = (tiles as f64).sqrt().ceil() as usize;
    let mut all_walls = Vec::new();
    let mut specs = Vec::new();
    for t in 0..side * side {
        let (dx, dy) = ((t % side) as Real * 20.0, (t / side) as Real * 20.0);
        all_walls.extend(walls.iter().map(|w| shift_wall(w, dx, dy)));
        for (k, p) in TILE_STARTS.iter().enumerate() {
            if specs.len() < robots {
                specs.push(RobotSpec {
                    name: format!("r{t}_{k}"),
                    start: PoseSpec {
                        x: p.0 + dx,
                        y: p.1 + dy,
                        theta_deg: 90.0,
                    },
                    model: Default::default(),
                    lidar,
                    odometry: Default::default(),
                    waypoints: Vec::new(),
                });
            }
        }
    }
    let scene = Scene {
        name: format!("office_x{}", side * side),
        description: String::new(),
        seed: 1,
        duration_secs: 3600.0,
        dt_secs: 0.025,
        world: WorldSpec::Geometry { walls: all_walls },
        robots: specs,
        behaviour: Behaviour::Wander,
        crowd: None,
        stop_at_coverage: None,
        exploration: Default::default(),
        slam: rove_engine::scene::SlamSpec {
            enabled: false,
            ..Default::default()
        },
        doors: Vec::new(),
        obstacles: Vec::new(),
        events: Vec::new(),
    };
    let text = ron::ser::to_string(&scene)
        .map_err(|e| anyhow::anyhow!("serialising the tiled scene: {e}"))?;
    Ok(LoadedScene {
        scene,
        path: "<bench>/office_tiled.ron".into(),
        text,
    })
}

struct SimMeasurement {
    /// Robots in the run.
    robots: usize,
    rays_per_sec: f64,
    robot_ticks_per_sec: f64,
    real_time_factor: f64,
    /// CPU time of the whole process over the wall time of the row, percent (`None` where
    /// Linux's per-thread schedstat is not available). On a shared machine it shows how much
    /// of the cores the row actually got.
    cpu_percent: Option<f64>,
    /// The culling counts of scans from every robot's pose at the end of the row.
    scan_stats: ScanStats,
    /// The time of one of those scans alone (no noise, one thread), seconds.
    cast_secs: f64,
    /// The mean wall time of a tick in which the LiDARs fire, and of one in which they do
    /// not (`None` when the row had no such tick), seconds.
    tick_secs: [Option<f64>; 2],
    /// Mean ground-truth speed of a robot over the row, m/s.
    speed_mps: f64,
    /// Times a robot was stopped by a wall or another robot, per robot and simulated minute.
    contacts_per_min: f64,
    /// Peak resident memory of the process while the row was built and run, MiB.
    peak_rss_mb: Option<f64>,
}

/// Total distance travelled and contacts of all robots so far.
fn motion_totals(world: &mut World) -> (f64, u64) {
    world
        .query::<&MotionStatus>()
        .iter(world)
        .fold((0.0, 0), |(d, c), s| {
            (d + s.distance_m, c + u64::from(s.contacts))
        })
}

/// CPU time used so far by each live thread of this process (thread id, seconds), from
/// `/proc/self/task/*/schedstat` (nanosecond resolution; Linux only).
fn thread_cpu_secs() -> Option<Vec<(u64, f64)>> {
    let mut threads = Vec::new();
    for task in std::fs::read_dir("/proc/self/task").ok()? {
        let path = task.ok()?.path();
        let tid = path.file_name()?.to_str()?.parse::<u64>().ok()?;
        // A thread may end between listing and reading: skip it.
        let Ok(stat) = std::fs::read_to_string(path.join("schedstat")) else {
            continue;
        };
        let ns = stat.split_whitespace().next()?.parse::<u64>().ok()?;
        threads.push((tid, ns as f64 * 1e-9));
    }
    Some(threads)
}

/// CPU seconds the threads alive at `end` used since `start` (threads that ended in between,
/// such as a previous row's pool, are left out; threads started in between count in full).
fn cpu_secs_between(start: &[(u64, f64)], end: &[(u64, f64)]) -> f64 {
    end.iter()
        .map(|(tid, secs)| {
            let before = start.iter().find(|(t, _)| t == tid).map_or(0.0, |s| s.1);
            secs - before
        })
        .sum()
}

/// Runs `loaded` (robots wandering, core plugins only) on a pool of `threads` and measures it
/// over at least `sim_secs` simulated and `min_wall_secs` wall time, after 10 warm-up ticks.
fn measure_sim(
    loaded: &LoadedScene,
    threads: usize,
    sim_secs: f64,
    min_wall_secs: f64,
) -> Result<SimMeasurement> {
    let dt_secs = loaded.scene.dt_secs;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()?;
    reset_peak_rss();
    pool.install(|| {
        let mut run = build_simulation(
            loaded,
            &RunOptions {
                core_only: true,
                ..Default::default()
            },
        )?;
        let robots = run.robots.len();
        let lidar = run.robots[0].lidar;
        let period = Lidar::new(lidar, dt_secs).period_ticks as u64;
        for _ in 0..10 {
            run.sim.step();
        }
        let batch = (sim_secs / dt_secs).ceil() as u64;
        let motion_before = motion_totals(&mut run.sim.world);
        let start_tick = run.sim.clock().tick;
        let cpu_started = thread_cpu_secs();
        let started = Instant::now();
        let mut ticks = 0;
        // Wall time and count of the ticks in which the LiDARs fire, and of the others.
        let mut by_kind = [(0.0, 0u64); 2];
        while ticks == 0 || started.elapsed().as_secs_f64() < min_wall_secs {
            for _ in 0..batch {
                let kind = usize::from(!run.sim.clock().tick.is_multiple_of(period));
                let tick_started = Instant::now();
                run.sim.step();
                by_kind[kind].0 += tick_started.elapsed().as_secs_f64();
                by_kind[kind].1 += 1;
            }
            ticks += batch;
        }
        let wall = started.elapsed().as_secs_f64();
        let tick_secs = by_kind.map(|(secs, n)| (n > 0).then(|| secs / n as f64));
        let cpu_percent = cpu_started
            .zip(thread_cpu_secs())
            .map(|(a, b)| cpu_secs_between(&a, &b) / wall * 100.0);
        let motion_after = motion_totals(&mut run.sim.world);
        let robot_secs = robots as f64 * ticks as f64 * dt_secs;
        let peak_rss_mb = peak_rss_mb();
        let (scan_stats, cast_secs) = scan_stats(&mut run.sim.world);
        let firing_ticks = (start_tick..start_tick + ticks)
            .filter(|t| t % period == 0)
            .count() as f64;
        let rays = firing_ticks * robots as f64 * lidar.beams as f64;
        Ok(SimMeasurement {
            robots,
            rays_per_sec: rays / wall,
            robot_ticks_per_sec: (ticks as f64 * robots as f64) / wall,
            real_time_factor: ticks as f64 * dt_secs / wall,
            cpu_percent,
            scan_stats,
            cast_secs,
            tick_secs,
            speed_mps: (motion_after.0 - motion_before.0) / robot_secs,
            contacts_per_min: (motion_after.1 - motion_before.1) as f64 / robot_secs * 60.0,
            peak_rss_mb,
        })
    })
}

/// Resets the process's peak resident set size (Linux: `/proc/self/clear_refs`), so that the
/// next [`peak_rss_mb`] is the peak of what runs in between. Elsewhere a no-op.
fn reset_peak_rss() {
    // Best effort: without it the peak is the process's so far, which rows in increasing size
    // still report right.
    let _ = std::fs::write("/proc/self/clear_refs", "5");
}

/// Peak resident set size since the last [`reset_peak_rss`], MiB (`VmHWM`; `None` where
/// `/proc/self/status` is not available).
pub(crate) fn peak_rss_mb() -> Option<f64> {
    proc_status_mib("VmHWM")
}

/// A memory field of `/proc/self/status` (`VmRSS`, `VmHWM`, ...), MiB; `None` where it is
/// not available.
pub(crate) fn proc_status_mib(field: &str) -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| {
        l.strip_prefix(field)
            .is_some_and(|rest| rest.starts_with(':'))
    })?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

/// The cave rows' default robot counts: Stage's benchmark (100 in 16 m) and the same density
/// at 10 and 100 times the area.
const CAVE_ROBOTS: [usize; 3] = [100, 1000, 10_000];

/// The shipped cave scenes by robot count (16, 51 and 161 m: 100 robots per 256 m^2).
const CAVE_SCENES: [(usize, &str); 3] = [
    (100, "stage_cave"),
    (1000, "stage_cave_51m"),
    (10_000, "stage_cave_161m"),
];

/// Why the cave rows cannot run (its bitmap is read from ../shared/data by path), if so.
fn cave_bitmap_missing() -> Option<String> {
    let loaded = match load_scene(Some(Path::new("stage_cave"))) {
        Ok(loaded) => loaded,
        Err(e) => return Some(format!("{e:#}")),
    };
    match &loaded.scene.world {
        WorldSpec::FloorPlan { image, .. } => {
            let path = loaded.resolve(image);
            (!path.exists()).then(|| format!("{}: no such file", path.display()))
        }
        _ => Some("scenes/stage_cave.ron is not a floor plan".into()),
    }
}

/// The cave with `robots` robots at Stage's density: the shipped scene for 100, 1000 and
/// 10,000 robots, else the 16 m cave scaled by sqrt(robots / 100).
pub fn cave_scene(robots: usize) -> Result<LoadedScene> {
    if let Some((_, name)) = CAVE_SCENES.iter().find(|(n, _)| *n == robots) {
        return load_scene(Some(Path::new(name)));
    }
    let mut loaded = load_scene(Some(Path::new("stage_cave")))?;
    let scale = (robots as Real / 100.0).sqrt();
    if let WorldSpec::FloorPlan {
        resolution_m,
        origin,
        ..
    } = &mut loaded.scene.world
    {
        *resolution_m *= scale;
        *origin = (origin.0 * scale, origin.1 * scale);
    }
    for robot in &mut loaded.scene.robots {
        robot.start.x *= scale;
        robot.start.y *= scale;
    }
    loaded.scene.name = format!("stage_cave_x{robots}");
    if let Some(crowd) = &mut loaded.scene.crowd {
        crowd.robots = robots;
    }
    Ok(loaded)
}

/// Passes of [`scan_stats`]; it keeps the fastest.
const PASSES: usize = 5;

/// Casts scans from every robot's pose as the LiDAR system does (without noise, on one
/// thread, each with the hint its robot's last scan left), and returns the culling counts of
/// one pass and the time of one scan in the best of [`PASSES`] passes, seconds.
fn scan_stats(world: &mut World) -> (ScanStats, f64) {
    let mut query = world.query::<(&Robot, &GroundTruthPose, &Body, &Lidar, &LidarHint)>();
    let mut rows: Vec<_> = query.iter(world).collect();
    rows.sort_by_key(|r| r.0.index);
    let range_m = longest_range_m(rows.iter().map(|r| r.3));
    let footprints = robot_footprints(rows.iter().map(|r| (r.1, r.2)), range_m);
    let geometry = &world.resource::<WorldGeometry>().0;
    let (mut scratch, mut ranges) = (ScanScratch::default(), Vec::new());
    let mut hint = ScanHint::default();
    let reps = (16384 / rows.len().max(1)).max(4);
    // The best of several passes: on a shared machine a single pass is easily stretched.
    let mut best_secs = f64::INFINITY;
    let mut stats = ScanStats::default();
    for _ in 0..PASSES {
        scratch.stats = ScanStats::default();
        let started = Instant::now();
        for _ in 0..reps {
            for (i, (_, pose, _, lidar, last)) in rows.iter().enumerate() {
                let range_m = lidar.spec.range_max_m;
                let occluders = Occluders {
                    walls: geometry,
                    boxes: &footprints,
                    skip_box: Some(i),
                };
                // (The robot's own hint, not the one this scan leaves: a copy of 20 to 30
                // indices, which reuses the copy's buffer.)
                hint.clone_from(&last.0);
                cast_scan_hinted(
                    occluders,
                    &pose.0,
                    &lidar.pattern,
                    range_m,
                    &mut scratch,
                    Some(&mut hint),
                    &mut ranges,
                );
            }
        }
        best_secs = best_secs.min(started.elapsed().as_secs_f64());
        stats = scratch.stats;
    }
    (stats, best_secs / stats.scans.max(1) as f64)
}

/// The angular sweep against parry2d's ray cast on the walls of `loaded` (no robots), from
/// 400 random free poses.
fn bench_raycast(loaded: &LoadedScene) -> Result<()> {
    let run = build_simulation(
        loaded,
        &RunOptions {
            core_only: true,
            ..Default::default()
        },
    )?;
    let world = &run.sim.world.resource::<WorldGeometry>().0;
    let truth = run.sim.world.resource::<GroundTruthMap>();
    let free: Vec<usize> = (0..truth.grid.cells.len())
        .filter(|&i| truth.grid.cells[i] == Occupancy::Free)
        .collect();
    let mut rng = RngStream::from_seed(42);
    let poses: Vec<Pose2> = (0..400)
        .map(|_| {
            let i = free[(rng.uniform() * free.len() as f64) as usize];
            let (x, y) = truth.grid.geometry.coords(i);
            let c = truth.grid.geometry.cell_center(x, y);
            Pose2::new(
                c.x,
                c.y,
                rng.uniform_range(-std::f64::consts::PI, std::f64::consts::PI) as Real,
            )
        })
        .collect();
    let pattern = BeamPattern::new(-135f32.to_radians(), 135f32.to_radians(), 1081);
    let mut scratch = ScanScratch::default();
    let mut ranges = Vec::new();
    let walls = Occluders::walls(world);
    let started = Instant::now();
    let reps = 5;
    let mut checksum = 0.0f64;
    for _ in 0..reps {
        for p in &poses {
            cast_scan(walls, p, &pattern, 30.0, &mut scratch, &mut ranges);
            checksum += ranges[540] as f64;
        }
    }
    let sweep_rps = (reps * poses.len() * pattern.len()) as f64 / started.elapsed().as_secs_f64();
    let started = Instant::now();
    let mut parry_checksum = 0.0f64;
    let mut max_diff = 0.0f32;
    for p in &poses {
        cast_scan(walls, p, &pattern, 30.0, &mut scratch, &mut ranges);
        for (i, d) in pattern.dirs_in_sensor().iter().enumerate() {
            let r = world
                .cast_ray_parry(p.translation(), p.rotate_vector(*d), 30.0)
                .unwrap_or(Real::INFINITY);
            if i == 540 {
                parry_checksum += r as f64;
            }
            if r.is_finite() && ranges[i].is_finite() {
                max_diff = max_diff.max((r - ranges[i]).abs());
            }
        }
    }
    let parry_secs = started.elapsed().as_secs_f64();
    let parry_rps = (poses.len() * pattern.len()) as f64 / parry_secs;
    println!(
        "ray casting, {} ({} wall segments), 1081 beams over 270 deg, 30 m, 1 thread, {} poses:",
        loaded.scene.name,
        world.segments().len(),
        poses.len()
    );
    println!(
        "  {:<40} {:>10.1} M rays/s",
        "angular sweep (1D depth buffer, exact)",
        sweep_rps / 1e6
    );
    println!(
        "  {:<40} {:>10.1} M rays/s",
        "parry2d Polyline BVH cast_ray (reference)",
        parry_rps / 1e6
    );
    println!(
        "  ratio sweep / parry2d: {:.1}x; largest range difference {:.2e} m, parry2d's (the sweep equals an exact test of every wall; checksums {:.1} {:.1})",
        sweep_rps / parry_rps,
        max_diff,
        checksum / reps as f64,
        parry_checksum
    );
    Ok(())
}

/// One row of `--json`: a run of one configuration.
#[derive(serde::Serialize)]
struct JsonRow {
    world: &'static str,
    lidar: &'static str,
    tick_ms: u32,
    robots: usize,
    threads: usize,
    /// Which of the row's repeats this run was (0-based), and whether the table shows it.
    repeat: usize,
    shown: bool,
    real_time_factor: f64,
    rays_per_sec: f64,
    robot_ticks_per_sec: f64,
    cpu_percent: Option<f64>,
    mean_speed_mps: f64,
    contacts_per_robot_min: f64,
    peak_rss_mb: Option<f64>,
}

/// One configuration of the table: a world with a robot count and the scene to run.
struct Config {
    world: &'static str,
    label: &'static str,
    tick_ms: u32,
    loaded: LoadedScene,
}

fn bench_sim(rows: &SimRows) -> Result<()> {
    if cfg!(debug_assertions) {
        println!("warning: this is a debug build; build with --release for meaningful numbers");
    }
    let full = LidarSpec::default();
    let stage = LidarSpec {
        angle_min_deg: -90.0,
        angle_max_deg: 90.0,
        beams: 180,
        range_max_m: 8.0,
        rate_hz: (1000 / STAGE_PERIOD_MS) as f32,
        ..LidarSpec::default()
    };
    // Every configuration first, so that a bad one (a missing bitmap) fails before anything
    // is measured.
    let mut configs = Vec::new();
    // The full LiDAR at a tick of its own period (25 ms at 40 Hz); the Stage laser at each
    // tick asked for.
    let mut lidars = Vec::new();
    if rows.full {
        let tick_ms = (1000.0 / full.rate_hz).round() as u32;
        lidars.push(("full 1081 beams 30 m 40 Hz", full, tick_ms));
    }
    if rows.stage {
        lidars.extend(
            rows.stage_tick_ms
                .iter()
                .map(|&ms| ("Stage 180 beams 8 m 10 Hz", stage, ms)),
        );
    }
    for (label, lidar, tick_ms) in lidars {
        for &robots in &rows.robots {
            let mut loaded = tiled_office(robots, lidar)?;
            loaded.scene.dt_secs = f64::from(tick_ms) / 1000.0;
            configs.push(Config {
                world: "office",
                label,
                tick_ms,
                loaded,
            });
        }
    }
    for &robots in &rows.cave_robots {
        let loaded = cave_scene(robots)?;
        loaded.build_world()?;
        let tick_ms = (loaded.scene.dt_secs * 1000.0).round() as u32;
        configs.push(Config {
            world: "cave",
            label: "Stage 180 beams 8 m 10 Hz",
            tick_ms,
            loaded,
        });
    }
    println!();
    println!(
        "full simulation (LiDAR + motion + collisions + odometry), robots wandering, at least {} s simulated and {} s wall time per row{}:",
        rows.sim_secs,
        rows.min_wall_secs,
        if rows.repeats > 1 {
            format!(", the median of {} runs", rows.repeats)
        } else {
            String::new()
        }
    );
    println!(
        "(office: the 20 x 20 m office tiled, 16 Huskies per tile; cave: Stage's benchmark bitmap with wandering Pioneers, 100 per 256 m^2, at free random poses. m/s is a robot's mean true speed over the row and contacts/min the times a robot was stopped by a wall or another robot, per robot and simulated minute; per scan from every robot's final pose: items are blocks and bins of walls, cells of robots and robots in range, and how many were not culled whole; segments are those in range and view, and how many were intersected with their beams; scan us is the time of one such scan alone, without noise, on one thread; tick us is the mean wall time of a tick in which the LiDARs fire / of one in which they do not; peak MiB is the process's peak resident memory while the row was built and run)"
    );
    println!(
        "{:<6} {:<26} {:>7} {:>7} {:>8} {:>10} {:>14} {:>12} {:>6} {:>5} {:>12} {:>15} {:>15} {:>9} {:>17} {:>9}",
        "world",
        "lidar",
        "tick ms",
        "robots",
        "threads",
        "M rays/s",
        "robot-ticks/s",
        "x real time",
        "cpu %",
        "m/s",
        "contacts/min",
        "items/visible",
        "segments/swept",
        "scan us",
        "tick us scan/other",
        "peak MiB"
    );
    let mut json = Vec::new();
    for config in &configs {
        for &threads in &rows.threads {
            let mut runs = Vec::with_capacity(rows.repeats);
            for _ in 0..rows.repeats {
                runs.push(measure_sim(
                    &config.loaded,
                    threads,
                    rows.sim_secs,
                    rows.min_wall_secs,
                )?);
            }
            // The run with the median real-time factor (the upper one of an even count).
            let mut order: Vec<usize> = (0..runs.len()).collect();
            order.sort_by(|&a, &b| {
                runs[a]
                    .real_time_factor
                    .total_cmp(&runs[b].real_time_factor)
            });
            let shown = order[runs.len() / 2];
            let m = &runs[shown];
            let cpu = m
                .cpu_percent
                .map_or_else(|| "-".to_string(), |p| format!("{p:.0}"));
            let st = m.scan_stats;
            let per_scan = |x: u64| x as f64 / st.scans.max(1) as f64;
            let [scan_tick, other_tick] = m
                .tick_secs
                .map(|t| t.map_or_else(|| "-".to_string(), |t| format!("{:.0}", t * 1e6)));
            println!(
                "{:<6} {:<26} {:>7} {:>7} {:>8} {:>10.1} {:>14.0} {:>12.1} {:>6} {:>5.2} {:>12.1} {:>15} {:>15} {:>9.2} {:>17} {:>9}",
                config.world,
                config.label,
                config.tick_ms,
                m.robots,
                threads,
                m.rays_per_sec / 1e6,
                m.robot_ticks_per_sec,
                m.real_time_factor,
                cpu,
                m.speed_mps,
                m.contacts_per_min,
                format!(
                    "{:.0}/{:.0}",
                    per_scan(st.items),
                    per_scan(st.items_visible)
                ),
                format!(
                    "{:.0}/{:.0}",
                    per_scan(st.segments),
                    per_scan(st.segments_swept)
                ),
                m.cast_secs * 1e6,
                format!("{scan_tick}/{other_tick}"),
                m.peak_rss_mb
                    .map_or_else(|| "-".to_string(), |mb| format!("{mb:.0}")),
            );
            for (repeat, m) in runs.iter().enumerate() {
                json.push(JsonRow {
                    world: config.world,
                    lidar: config.label,
                    tick_ms: config.tick_ms,
                    robots: m.robots,
                    threads,
                    repeat,
                    shown: repeat == shown,
                    real_time_factor: m.real_time_factor,
                    rays_per_sec: m.rays_per_sec,
                    robot_ticks_per_sec: m.robot_ticks_per_sec,
                    cpu_percent: m.cpu_percent,
                    mean_speed_mps: m.speed_mps,
                    contacts_per_robot_min: m.contacts_per_min,
                    peak_rss_mb: m.peak_rss_mb,
                });
            }
        }
    }
    if let Some(path) = &rows.json {
        let text = serde_json::to_string_pretty(&json)?;
        rove_engine::formats::nav2::write_atomically(path, text.as_bytes())
            .map_err(|e| anyhow::anyhow!("{}: cannot write: {e}", path.display()))?;
        println!("rows written to {}", path.display());
    }
    Ok(())
}
