//! The metrics of a run as one JSON value: what `rove run` writes into `metrics.json` and what
//! the Python API's `Sim.metrics()` returns, computed in one place from the world (no files).

use crate::explore::system::{CoverageState, ExplorationSettings, Explorer, SharedMap};
use crate::metrics::{robot_metrics, slam_accuracy, team_alignment};
use crate::script::system::ScriptState;
use crate::setup::SimRun;
use crate::slam::system::SlamSettings;
use crate::trajectory::TrajectoryLog;
use rove_engine::components::Robot;
use rove_engine::math::{Vec2, wrap_angle};
use serde_json::{Value, json};
use std::collections::BTreeMap;

/// The metrics of `run` so far, as `metrics.json` holds them: the run (scene, strategy, seed,
/// ticks, wall time and real-time factor over `wall_secs` of stepping, outcome), per-robot
/// distance and contacts, exploration (coverage, T_90 / T_99, overlap, goals, stalls, coverage
/// over time) when the run explores, the SLAM error against ground truth, and the scripted
/// events that fired. An unfinished run has the outcome `time limit`, as `rove run` writes
/// for a run that used its whole duration.
pub fn run_metrics_json(run: &mut SimRun, scene_name: &str, wall_secs: f64) -> Value {
    let ticks = run.sim.clock().tick;
    let sim_secs = ticks as f64 * run.sim.clock().dt_secs;
    let robots = robot_metrics(run);
    let outcome = run
        .sim
        .outcome()
        .unwrap_or_else(|| "time limit".to_string());
    let world = &run.sim.world;
    let strategy = world
        .get_resource::<ExplorationSettings>()
        .map(|s| s.strategy.name());
    let loop_closure = world
        .get_resource::<SlamSettings>()
        .map(|s| s.loop_closure.is_some());
    let mut metrics = json!({
        "scene": scene_name,
        "strategy": strategy,
        "loop_closure": loop_closure,
        "seed": run.seed,
        "robots": robots.len(),
        "ticks": ticks,
        "max_ticks": run.max_ticks,
        "sim_secs": sim_secs,
        "wall_secs": wall_secs,
        "real_time_factor": sim_secs / wall_secs.max(1e-9),
        "outcome": outcome,
        "distance_m": robots.iter().map(|(n, m)| (n.clone(), json!(m.distance_m))).collect::<serde_json::Map<_, _>>(),
        "distance_total_m": robots.values().map(|m| m.distance_m).sum::<f64>(),
        "wall_contacts": robots.values().map(|m| m.wall_contacts).sum::<u32>(),
        "robot_contacts": robots.values().map(|m| m.robot_contacts).sum::<u32>(),
        "contacts_per_robot_minute": robots.values().map(|m| m.contacts).sum::<u32>() as f64
            / (robots.len().max(1) as f64 * sim_secs.max(1e-9) / 60.0),
        "per_robot": robots,
    });
    let map = metrics
        .as_object_mut()
        .expect("the metrics are a JSON object");
    if let Some(Value::Object(extra)) = exploration_json(run) {
        map.extend(extra);
    }
    map.insert("slam_error".into(), slam_error_json(run));
    if let Some(alignment) = team_alignment(run) {
        map.insert("team_alignment".into(), json!(alignment));
    }
    if let Some(events) = events_fired(run) {
        map.insert(
            "events_fired".into(),
            json!(
                events
                    .iter()
                    .map(|(name, count, first, last)| json!({
                        "event": name,
                        "times": count,
                        "first_secs": first,
                        "last_secs": last,
                    }))
                    .collect::<Vec<_>>()
            ),
        );
    }
    metrics
}

/// Per scripted event, in order of first firing: its name, how often it fired, first and last
/// time (seconds); `None` when the run has no script.
pub fn events_fired(run: &SimRun) -> Option<Vec<(String, usize, f64, f64)>> {
    let state = run.sim.world.get_resource::<ScriptState>()?;
    let mut grouped: Vec<(String, usize, f64, f64)> = Vec::new();
    for (t, name) in &state.fired {
        match grouped.iter_mut().find(|g| &g.0 == name) {
            Some(g) => {
                g.1 += 1;
                g.3 = *t;
            }
            None => grouped.push((name.clone(), 1, *t, *t)),
        }
    }
    Some(grouped)
}

/// Coverage, T_90 / T_99, overlap, goals and stalls, when the run explores.
fn exploration_json(run: &mut SimRun) -> Option<Value> {
    let state = run.sim.world.get_resource::<CoverageState>()?;
    let coverage = state.tracker.latest();
    let t90 = state.tracker.t90_secs();
    let t99 = state.tracker.t99_secs();
    let overlap = state.latest.overlap_rate;
    let per_robot = state.latest.per_robot.clone();
    let samples: Vec<(f64, f64)> = state.tracker.samples().to_vec();
    // The robots present at the end, in index order (the order of `per_robot`).
    let mut present = run.sim.world.query::<&Robot>();
    let mut live: Vec<(u32, String)> = present
        .iter(&run.sim.world)
        .map(|r| (r.index, r.name.clone()))
        .collect();
    live.sort();
    let names: Vec<String> = live.into_iter().map(|(_, n)| n).collect();
    let mut q = run.sim.world.query::<(&Robot, &Explorer)>();
    let mut goals: Vec<(u32, u32, u32)> = q
        .iter(&run.sim.world)
        .map(|(r, e)| (r.index, e.goals_chosen, e.plan_failures))
        .collect();
    goals.sort();
    /// Per robot: index, name, seconds stalled, when and where first wedged.
    type Stalls = Vec<(u32, String, f64, Option<(f64, Vec2)>)>;
    let mut wedged: Stalls = q
        .iter(&run.sim.world)
        .map(|(r, e)| (r.index, r.name.clone(), e.stalled_secs, e.first_wedged))
        .collect();
    wedged.sort_by_key(|w| w.0);
    // Explore-Bench's spread of the work: the standard deviation of the robots' own coverage.
    let coverage_std = {
        let n = per_robot.len().max(1) as f64;
        let mean = per_robot.iter().sum::<f64>() / n;
        (per_robot.iter().map(|c| (c - mean).powi(2)).sum::<f64>() / n).sqrt()
    };
    Some(json!({
        "coverage": coverage,
        "t90_secs": t90,
        "t99_secs": t99,
        "overlap": overlap,
        "coverage_per_robot": names.iter().cloned().zip(per_robot).collect::<BTreeMap<_, _>>(),
        "coverage_std": coverage_std,
        "goals_chosen": goals.iter().map(|g| g.1).sum::<u32>(),
        "plan_failures": goals.iter().map(|g| g.2).sum::<u32>(),
        "stalled_secs": wedged.iter().map(|w| (w.1.clone(), json!(w.2))).collect::<serde_json::Map<_, _>>(),
        "first_wedged": wedged.iter().filter_map(|w| {
            let (t, p) = w.3?;
            Some(json!({"robot": w.1, "secs": t, "x_m": p.x, "y_m": p.y}))
        }).collect::<Vec<_>>(),
        "coverage_over_time": samples.iter().step_by(2).map(|(t, c)| json!([t, c])).collect::<Vec<_>>(),
    }))
}

/// RMSE of the robots' estimates against ground truth over the recorded trajectory, ATE and
/// the map's precision and recall; `null` before the first trajectory row.
fn slam_error_json(run: &mut SimRun) -> Value {
    let log = run.sim.world.resource::<TrajectoryLog>();
    if log.rows.is_empty() {
        return Value::Null;
    }
    let n = log.rows.len() as f64;
    let pos = log
        .rows
        .iter()
        .map(|r| (r.estimate.translation() - r.truth.translation()).length_squared() as f64)
        .sum::<f64>()
        / n;
    let head = log
        .rows
        .iter()
        .map(|r| (wrap_angle(r.estimate.theta - r.truth.theta) as f64).powi(2))
        .sum::<f64>()
        / n;
    let odom = log
        .rows
        .iter()
        .map(|r| (r.odometry.translation() - r.truth.translation()).length_squared() as f64)
        .sum::<f64>()
        / n;
    let mut error = json!({
        "position_rmse_m": pos.sqrt(),
        "heading_rmse_deg": head.sqrt().to_degrees(),
        "odometry_position_rmse_m": odom.sqrt(),
    });
    if let (Some(map), Some(accuracy)) = (error.as_object_mut(), slam_accuracy(run)) {
        map.insert("ate_m".into(), json!(accuracy.ate_m));
        map.insert("ate_max_m".into(), json!(accuracy.ate_max_m));
        map.insert(
            "map_precision".into(),
            json!(accuracy.map.map(|m| m.precision)),
        );
        map.insert("map_recall".into(), json!(accuracy.map.map(|m| m.recall)));
        map.insert("map".into(), json!(accuracy.map));
        map.insert("per_robot".into(), json!(accuracy.per_robot));
    }
    error
}

/// The final merged SLAM map of an exploring run (the grid `slam_map.pgm` holds).
pub fn shared_map(run: &SimRun) -> Option<&rove_engine::grid::OccupancyGrid> {
    run.sim
        .world
        .get_resource::<SharedMap>()
        .and_then(|m| m.grid.as_ref())
}
