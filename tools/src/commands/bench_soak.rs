//! `rove bench soak`: many robots for a long simulated time, checked every tick by code that
//! shares nothing with the engine's collision handling: no robot footprint may overlap a wall
//! or another robot by more than a tolerance (penetration), and resident memory after the
//! first simulated minute may not grow by 5% or more. Prints a row per simulated minute and
//! exits non-zero when either fails.
//!
//! The check is a separating-axis test written here (rectangle against segment, rectangle
//! against rectangle) over a uniform grid of its own; the engine uses parry2d and its own wall
//! bins. Footprints are shrunk by the tolerance first, so robots that merely touch (the engine
//! stops them at contact) pass. The trajectory log is off: it holds every row for `traj.csv`,
//! which `rove run` writes at the end (measured: 7 MiB per simulated minute for 1024 robots, the
//! whole of the growth the soak saw with it on).

use crate::commands::bench::{cave_scene, peak_rss_mb, proc_status_mib};
use anyhow::Result;
use rove_engine::components::{Body, GroundTruthPose, Robot, WorldGeometry};
use rove_engine::math::{Pose2, Real, Vec2};
use rove_engine::world::Segment;
use rove_systems::setup::{RunOptions, build_simulation};
use std::collections::HashMap;
use std::time::Instant;

/// Arguments of `rove bench soak`.
#[derive(clap::Args)]
pub struct Args {
    /// Robots (wandering Pioneers in Stage's cave at Stage's density). Default 1024.
    #[arg(long, default_value_t = 1024)]
    robots: usize,
    /// Simulated minutes. Default 10.
    #[arg(long, default_value_t = 10.0)]
    minutes: f64,
    /// Threads. Default 2.
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// Overlap that counts as penetration, metres. Default 0.001.
    #[arg(long, default_value_t = 0.001)]
    tolerance_m: Real,
}

/// Largest growth of resident memory after the first simulated minute, percent.
const MAX_GROWTH_PERCENT: f64 = 5.0;

/// Runs the soak.
pub fn run(args: Args) -> Result<()> {
    if !(args.minutes > 0.0 && args.minutes.is_finite()) {
        anyhow::bail!("--minutes {}: give a positive number", args.minutes);
    }
    if args.tolerance_m.is_nan() || args.tolerance_m < 0.0 {
        anyhow::bail!(
            "--tolerance-m {}: give zero or more metres",
            args.tolerance_m
        );
    }
    let loaded = cave_scene(args.robots)?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads)
        .build()?;
    pool.install(|| soak(&loaded, &args))
}

fn soak(loaded: &rove_engine::scene::LoadedScene, args: &Args) -> Result<()> {
    let mut run = build_simulation(
        loaded,
        &RunOptions {
            robots: Some(args.robots),
            core_only: true,
            // No trajectory log: it keeps every row in memory for traj.csv (for 1024 robots
            // at the default 4 ticks, 7 MiB per simulated minute), growth by design that
            // would hide any other.
            trajectory_every_ticks: u32::MAX,
            ..Default::default()
        },
    )?;
    let dt = loaded.scene.dt_secs;
    let ticks = (args.minutes * 60.0 / dt).round() as u64;
    let per_minute = (60.0 / dt).round() as u64;
    let walls = WallGrid::new(run.sim.world.resource::<WorldGeometry>().0.segments());
    println!(
        "soak: {} robots in {} for {} simulated min ({} ticks of {} ms) on {} threads; every tick, every footprint (shrunk by {} m) against the walls and the other robots",
        run.robots.len(),
        loaded.scene.name,
        args.minutes,
        ticks,
        dt * 1000.0,
        args.threads,
        args.tolerance_m
    );
    println!(
        "{:>7} {:>9} {:>12} {:>15} {:>16} {:>9} {:>10}",
        "sim min",
        "wall s",
        "x real time",
        "wall overlaps",
        "robot overlaps",
        "RSS MiB",
        "growth %"
    );
    let started = Instant::now();
    let mut totals = Overlaps::default();
    let mut first_minute_rss = None;
    let mut rss = 0.0;
    let mut worst_growth: f64 = 0.0;
    for tick in 1..=ticks {
        run.sim.step();
        let mut q = run.sim.world.query::<(&Robot, &GroundTruthPose, &Body)>();
        let bodies: Vec<(u32, Pose2, Vec2)> = q
            .iter(&run.sim.world)
            .map(|(r, p, b)| {
                let half = b.0.half_extents_m() - Vec2::splat(args.tolerance_m);
                (r.index, p.0, half.max(Vec2::ZERO))
            })
            .collect();
        totals.add(check_tick(&walls, &bodies));
        if tick % per_minute == 0 || tick == ticks {
            rss = proc_status_mib("VmRSS").unwrap_or(f64::NAN);
            let minute = tick as f64 * dt / 60.0;
            let base = *first_minute_rss.get_or_insert(rss);
            let growth = (rss / base - 1.0) * 100.0;
            worst_growth = worst_growth.max(growth);
            let wall = started.elapsed().as_secs_f64();
            println!(
                "{:>7.1} {:>9.1} {:>12.1} {:>15} {:>16} {:>9.0} {:>10.2}",
                minute,
                wall,
                tick as f64 * dt / wall,
                totals.walls,
                totals.robots,
                rss,
                growth
            );
        }
    }
    let checks = ticks * run.robots.len() as u64;
    println!(
        "{checks} footprint checks: {} overlapping a wall, {} overlapping another robot; resident memory {rss:.0} MiB, at most {worst_growth:.2}% above the first minute's (limit {MAX_GROWTH_PERCENT}%); peak {:.0} MiB",
        totals.walls,
        totals.robots,
        peak_rss_mb().unwrap_or(f64::NAN)
    );
    if let Some((tick_robot, kind)) = totals.first {
        anyhow::bail!(
            "penetration: robot {} overlapped {kind} (first seen at that tick); no robot may ever overlap a wall or another robot",
            tick_robot
        );
    }
    if worst_growth >= MAX_GROWTH_PERCENT {
        anyhow::bail!(
            "resident memory grew by {worst_growth:.2}% after the first minute (limit {MAX_GROWTH_PERCENT}%)"
        );
    }
    Ok(())
}

/// Overlaps found so far.
#[derive(Default)]
struct Overlaps {
    walls: u64,
    robots: u64,
    /// The first: a robot index and what it overlapped.
    first: Option<(u32, &'static str)>,
}

impl Overlaps {
    fn add(&mut self, other: Overlaps) {
        self.walls += other.walls;
        self.robots += other.robots;
        self.first = self.first.or(other.first);
    }
}

/// The overlaps among `bodies` (index, pose, half extents) and with the walls.
fn check_tick(walls: &WallGrid, bodies: &[(u32, Pose2, Vec2)]) -> Overlaps {
    let mut found = Overlaps::default();
    let reach = bodies
        .iter()
        .map(|b| b.2.length())
        .fold(0.0, Real::max)
        .max(1e-3);
    let cell = 2.0 * reach;
    let key = |p: Vec2| ((p.x / cell).floor() as i64, (p.y / cell).floor() as i64);
    let mut grid: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
    for (i, b) in bodies.iter().enumerate() {
        grid.entry(key(b.1.translation())).or_default().push(i);
    }
    for (i, (index, pose, half)) in bodies.iter().enumerate() {
        let rect = Rect::new(pose, *half);
        if walls.touches(&rect) {
            found.walls += 1;
            found.first = found.first.or(Some((*index, "a wall")));
        }
        let (kx, ky) = key(pose.translation());
        for bx in kx - 1..=kx + 1 {
            for by in ky - 1..=ky + 1 {
                for &j in grid.get(&(bx, by)).into_iter().flatten() {
                    if j > i && rect.overlaps(&Rect::new(&bodies[j].1, bodies[j].2)) {
                        found.robots += 1;
                        found.first = found.first.or(Some((*index, "another robot")));
                    }
                }
            }
        }
    }
    found
}

/// A rectangle: centre, unit axes and half extents along them.
struct Rect {
    center: Vec2,
    axes: [Vec2; 2],
    half: Vec2,
}

impl Rect {
    fn new(pose: &Pose2, half: Vec2) -> Self {
        let (s, c) = (pose.theta.sin(), pose.theta.cos());
        Self {
            center: pose.translation(),
            axes: [Vec2::new(c, s), Vec2::new(-s, c)],
            half,
        }
    }

    /// Half the length of the rectangle's projection on the unit `axis`.
    fn radius_on(&self, axis: Vec2) -> Real {
        self.half.x * self.axes[0].dot(axis).abs() + self.half.y * self.axes[1].dot(axis).abs()
    }

    /// Whether the rectangle and the segment `a`-`b` share a point: no separating axis among
    /// the rectangle's two and the segment's normal.
    fn touches_segment(&self, a: Vec2, b: Vec2) -> bool {
        let d = b - a;
        let normal = Vec2::new(-d.y, d.x).normalize_or_zero();
        let mut axes = vec![self.axes[0], self.axes[1]];
        if normal != Vec2::ZERO {
            axes.push(normal);
        }
        axes.into_iter().all(|u| {
            let c = self.center.dot(u);
            let r = self.radius_on(u);
            let (pa, pb) = (a.dot(u), b.dot(u));
            pa.max(pb) >= c - r && pa.min(pb) <= c + r
        })
    }

    /// Whether two rectangles share a point: no separating axis among their four.
    fn overlaps(&self, other: &Rect) -> bool {
        let between = other.center - self.center;
        self.axes
            .iter()
            .chain(&other.axes)
            .all(|&u| between.dot(u).abs() <= self.radius_on(u) + other.radius_on(u))
    }
}

/// Wall segments bucketed into 1 m cells by their bounding boxes.
struct WallGrid {
    segments: Vec<Segment>,
    cells: HashMap<(i64, i64), Vec<usize>>,
}

/// Side of a [`WallGrid`] cell, metres.
const WALL_CELL_M: Real = 1.0;

impl WallGrid {
    fn new(segments: &[Segment]) -> Self {
        let mut cells: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
        for (i, s) in segments.iter().enumerate() {
            let (lo, hi) = (s.a.min(s.b), s.a.max(s.b));
            let (x0, y0) = cell_of(lo);
            let (x1, y1) = cell_of(hi);
            for x in x0..=x1 {
                for y in y0..=y1 {
                    cells.entry((x, y)).or_default().push(i);
                }
            }
        }
        Self {
            segments: segments.to_vec(),
            cells,
        }
    }

    /// Whether any wall touches `rect`.
    fn touches(&self, rect: &Rect) -> bool {
        let reach = Vec2::splat(rect.half.length());
        let (x0, y0) = cell_of(rect.center - reach);
        let (x1, y1) = cell_of(rect.center + reach);
        (x0..=x1).any(|x| {
            (y0..=y1).any(|y| {
                self.cells.get(&(x, y)).is_some_and(|list| {
                    list.iter().any(|&i| {
                        let s = &self.segments[i];
                        rect.touches_segment(s.a, s.b)
                    })
                })
            })
        })
    }
}

fn cell_of(p: Vec2) -> (i64, i64) {
    (
        (p.x / WALL_CELL_M).floor() as i64,
        (p.y / WALL_CELL_M).floor() as i64,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rect(x: Real, y: Real, theta: Real) -> Rect {
        Rect::new(&Pose2::new(x, y, theta), Vec2::new(0.22, 0.19))
    }

    #[test]
    fn the_separating_axis_tests_find_overlaps_and_gaps() {
        // A wall 1 cm beyond the front face, then 1 cm inside it.
        let (a, b) = (Vec2::new(0.23, -1.0), Vec2::new(0.23, 1.0));
        assert!(!rect(0.0, 0.0, 0.0).touches_segment(a, b));
        assert!(rect(0.02, 0.0, 0.0).touches_segment(a, b));
        // Turned 45 degrees the corner reaches sqrt(0.22^2 + 0.19^2) = 0.29 along its diagonal;
        // a wall at x = 0.25 is touched only when the corner points at it.
        let corner = (0.19f32).atan2(0.22);
        let (a, b) = (Vec2::new(0.25, -1.0), Vec2::new(0.25, 1.0));
        assert!(rect(0.0, 0.0, corner).touches_segment(a, b));
        assert!(!rect(0.0, 0.0, std::f32::consts::FRAC_PI_2).touches_segment(a, b));
        // A short segment beside the rectangle, not in line with it: separated by its normal
        // or an axis.
        assert!(!rect(0.0, 0.0, 0.0).touches_segment(Vec2::new(0.5, 0.5), Vec2::new(0.6, 0.6)));
        // Rectangles: side by side 1 cm apart, then 1 cm into each other; a turned one whose
        // corner crosses the gap the axis-aligned test would miss.
        assert!(!rect(0.0, 0.0, 0.0).overlaps(&rect(0.45, 0.0, 0.0)));
        assert!(rect(0.0, 0.0, 0.0).overlaps(&rect(0.43, 0.0, 0.0)));
        assert!(rect(0.0, 0.0, 0.0).overlaps(&rect(0.5, 0.0, corner + 0.1)));
        assert!(!rect(0.0, 0.0, 0.0).overlaps(&rect(0.6, 0.0, corner)));
    }

    #[test]
    fn a_tick_counts_wall_and_robot_overlaps() {
        let walls = WallGrid::new(&[Segment::new(Vec2::new(1.0, -5.0), Vec2::new(1.0, 5.0))]);
        let half = Vec2::new(0.22, 0.19);
        let clear = [
            (0, Pose2::new(0.0, 0.0, 0.0), half),
            (1, Pose2::new(0.0, 1.0, 0.0), half),
        ];
        let found = check_tick(&walls, &clear);
        assert_eq!((found.walls, found.robots), (0, 0));
        let bad = [
            (0, Pose2::new(0.9, 0.0, 0.0), half),
            (1, Pose2::new(0.0, 3.0, 0.0), half),
            (2, Pose2::new(0.3, 3.0, 0.0), half),
        ];
        let found = check_tick(&walls, &bad);
        assert_eq!((found.walls, found.robots), (1, 1));
        assert_eq!(found.first, Some((0, "a wall")));
    }
}
