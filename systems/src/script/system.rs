//! The thin ECS adapter of the timeline: `run_timeline`, the one system of the `Script` phase,
//! builds a [`WorldView`] from the robots, steps the [`Timeline`] and applies the actions of
//! the events that fire.
//!
//! - Geometry (doors, obstacles): the `WorldGeometry` resource is rebuilt from the static walls
//!   and the current dynamic segments, so the LiDAR sees the change this very tick and motion
//!   collides with it; the `GroundTruthMap` (reachable free space from the robots' current
//!   positions, same grid as at the start) and the coverage's ground truth are recomputed with
//!   it, so opening a door adds the room behind it to the area to map, and closing one removes
//!   what is no longer reachable.
//! - A door never closes on a robot and an obstacle never moves onto one, and a robot is never
//!   spawned onto another or onto a closed door or an obstacle: such an action waits, retried
//!   at the start of every tick, until the way is clear (a spawn into a static wall is an error).
//! - A runtime error (a script's endless loop, a removed robot named by an action) ends the run
//!   with the outcome `script error: ...` and is kept in [`ScriptState::error`].

use super::geometry::{DynamicGeometry, outline_blocks_robot};
use super::host::{RobotView, ScriptError, WorldView};
use super::timeline::{Timeline, all_robot_specs};
use crate::control::WaypointTour;
use crate::explore::distance_field::DistanceField;
use crate::explore::system::{
    CoverageState, ExplorationSettings, ExploreSystems, Explorer, SharedMap,
};
use crate::record::{EventLevel, RecordEvent, RecordFrame, RecordSystems};
use crate::robots::{RobotRoster, spawn_robot};
use bevy_ecs::prelude::*;
use rove_engine::components::{
    Body, GroundTruthMap, GroundTruthPose, MotionStatus, Robot, RunOutcome, SimClock, WorldGeometry,
};
use rove_engine::grid::GridGeometry;
use rove_engine::math::Vec2;
use rove_engine::scene::{ActionSpec, LoadedScene, RobotSpec, SceneError, wall_segments};
use rove_engine::sim::{SimPlugin, SimSystems, Simulation};
use rove_engine::world::{Segment, rectangles_overlap};
use std::path::PathBuf;

/// An action waiting for the way to clear.
#[derive(Clone, Debug)]
struct Pending {
    event: String,
    line: usize,
    action: ActionSpec,
}

/// The timeline of a run and the state of its dynamic geometry.
#[derive(Resource, Debug)]
pub struct ScriptState {
    timeline: Timeline,
    /// Doors and obstacles as they are now.
    pub geometry: DynamicGeometry,
    truth_geometry: GridGeometry,
    pending: Vec<Pending>,
    templates: Vec<RobotSpec>,
    scene_path: PathBuf,
    /// The first runtime error; the run ended with it.
    pub error: Option<ScriptError>,
    /// The events that fired: (simulated seconds, event name), in order.
    pub fired: Vec<(f64, String)>,
    /// Actions that had to wait for the way to clear, counted once each.
    pub delayed_actions: u32,
    /// What the timeline did, one line each, in order: events fired (with their actions),
    /// actions that wait for the way to clear and that were done after waiting. The recording's
    /// event log.
    pub journal: Vec<(EventLevel, String)>,
}

enum Applied {
    Done { geometry: bool, truth: bool },
    Wait,
}

/// The systems of the scripting plugin.
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ScriptSystems {
    /// `run_timeline` (`Script`).
    RunTimeline,
    /// `gather_script_events`: the timeline's journal into the recording's event log
    /// (`Record`, in `RecordSystems::Gather`).
    GatherEvents,
}

/// A scene's timeline: its events, scripts, doors and obstacles, compiled.
pub struct ScriptPlugin {
    state: ScriptState,
}

impl ScriptPlugin {
    /// Compiles a scene's scripts (errors name the file and line) over its static walls, for
    /// the simulation whose world is `world` (it needs `WorldGeometry` and `GroundTruthMap`:
    /// the ground truth's grid is the one coverage uses).
    pub fn compile(
        loaded: &LoadedScene,
        static_segments: Vec<Segment>,
        world: &World,
    ) -> Result<Self, SceneError> {
        Ok(Self {
            state: compile_timeline(world, loaded, static_segments)?,
        })
    }
}

impl SimPlugin for ScriptPlugin {
    fn build(self, sim: &mut Simulation) {
        sim.world.insert_resource(self.state);
        sim.add_systems((
            run_timeline
                .in_set(ScriptSystems::RunTimeline)
                .in_set(SimSystems::Script),
            gather_script_events
                .in_set(ScriptSystems::GatherEvents)
                .in_set(RecordSystems::Gather)
                .in_set(SimSystems::Record)
                .before(ExploreSystems::GatherStreams)
                .after(crate::slam::system::SlamSystems::Record)
                .run_if(resource_exists::<RecordFrame>),
        ));
    }
}

/// Puts the timeline's new journal lines (and its error, once) into the recording frame's
/// event log (the `Record` phase, gather set, before the exploration's lines).
pub fn gather_script_events(
    state: Res<ScriptState>,
    mut frame: ResMut<RecordFrame>,
    mut seen: Local<(usize, bool)>,
) {
    let (lines, error_sent) = &mut *seen;
    for (level, text) in &state.journal[(*lines).min(state.journal.len())..] {
        frame.events.push(RecordEvent {
            source: "script".to_string(),
            level: *level,
            text: text.clone(),
        });
    }
    *lines = state.journal.len();
    if let Some(err) = &state.error
        && !*error_sent
    {
        frame.events.push(RecordEvent {
            source: "script".to_string(),
            level: EventLevel::Error,
            text: format!("script error: {err}"),
        });
        *error_sent = true;
    }
}

/// The [`ScriptState`] of a scene.
fn compile_timeline(
    world: &World,
    loaded: &LoadedScene,
    static_segments: Vec<Segment>,
) -> Result<ScriptState, SceneError> {
    let timeline = Timeline::from_scene(loaded)?;
    let geometry = DynamicGeometry::new(loaded, static_segments);
    // A spawned robot must not start inside a static wall.
    let walls = rove_engine::world::StaticWorld::new(match &loaded.scene.world {
        rove_engine::scene::WorldSpec::Geometry { walls } => {
            walls.iter().flat_map(wall_segments).collect()
        }
        _ => world.resource::<WorldGeometry>().0.segments().to_vec(),
    });
    for spec in all_robot_specs(loaded)
        .iter()
        .skip(loaded.scene.robots.len())
    {
        if walls.collides_rectangle(&spec.start.to_pose(), spec.model.half_extents_m()) {
            return Err(SceneError::Invalid {
                path: loaded.path.clone(),
                line: rove_engine::scene::line_of(&loaded.text, &format!("\"{}\"", spec.name)),
                message: format!(
                    "spawned robot \"{}\" starts inside or touching a wall at ({}, {}); move its start pose into free space",
                    spec.name, spec.start.x, spec.start.y
                ),
            });
        }
    }
    let truth_geometry = world.resource::<GroundTruthMap>().grid.geometry;
    Ok(ScriptState {
        timeline,
        geometry,
        truth_geometry,
        pending: Vec::new(),
        templates: all_robot_specs(loaded),
        scene_path: loaded.path.clone(),
        error: None,
        fired: Vec::new(),
        delayed_actions: 0,
        journal: Vec::new(),
    })
}

/// Steps the timeline and applies what fires (the `Script` phase; exclusive: it spawns and
/// removes robots and replaces the world geometry).
pub fn run_timeline(world: &mut World) {
    world.resource_scope(|world, mut state: Mut<ScriptState>| {
        if state.error.is_some() {
            return;
        }
        if let Err(err) = state.step(world) {
            let mut outcome = world.resource_mut::<RunOutcome>();
            outcome.0 = Some(format!("script error: {err}"));
            state.error = Some(err);
        }
    });
}

fn view_of(world: &mut World, geometry: &DynamicGeometry) -> WorldView {
    let clock = *world.resource::<SimClock>();
    let coverage = world
        .get_resource::<CoverageState>()
        .map(|c| c.tracker.latest())
        .unwrap_or(0.0);
    let mut q = world.query::<(&Robot, &GroundTruthPose, &MotionStatus)>();
    let mut rows: Vec<_> = q.iter(world).collect();
    rows.sort_by_key(|r| r.0.index);
    WorldView {
        time_secs: clock.time_secs(),
        tick: clock.tick,
        coverage,
        robots: rows
            .into_iter()
            .map(|(robot, truth, status)| RobotView {
                name: robot.name.clone(),
                pose: truth.0,
                blocked: status.blocked,
                blocked_secs: status.blocked_ticks as f64 * clock.dt_secs,
            })
            .collect(),
        doors: geometry
            .doors
            .iter()
            .map(|d| (d.name.clone(), d.open))
            .collect(),
        obstacles: geometry
            .obstacles
            .iter()
            .map(|o| (o.name.clone(), o.pose))
            .collect(),
    }
}

fn find_robot(world: &mut World, name: &str) -> Option<Entity> {
    let mut q = world.query::<(Entity, &Robot)>();
    q.iter(world).find(|(_, r)| r.name == name).map(|(e, _)| e)
}

/// True when an item of `segments` would touch any robot (enclosing too, when `closed`).
fn blocks_any_robot(world: &mut World, segments: &[Segment], closed: bool) -> bool {
    let mut q = world.query::<(&GroundTruthPose, &Body)>();
    q.iter(world).any(|(pose, body)| {
        let half = body.0.half_extents_m();
        if closed {
            outline_blocks_robot(segments, &pose.0, half)
        } else {
            rove_engine::world::StaticWorld::new(segments.to_vec())
                .collides_rectangle(&pose.0, half + Vec2::splat(super::geometry::CLEARANCE_M))
        }
    })
}

impl ScriptState {
    fn error_at(&self, line: usize, event: &str, message: String) -> ScriptError {
        ScriptError {
            file: self.scene_path.clone(),
            line,
            message: format!("event \"{event}\": {message}"),
        }
    }

    fn step(&mut self, world: &mut World) -> Result<(), ScriptError> {
        let mut geometry_changed = false;
        let mut truth_changed = false;
        let mut still_pending = Vec::new();
        for p in std::mem::take(&mut self.pending) {
            match self.apply(world, &p.event, p.line, &p.action)? {
                Applied::Done { geometry, truth } => {
                    geometry_changed |= geometry;
                    truth_changed |= truth;
                    self.journal.push((
                        EventLevel::Info,
                        format!("event \"{}\": {:?} done after waiting", p.event, p.action),
                    ));
                }
                Applied::Wait => still_pending.push(p),
            }
        }
        self.pending = still_pending;
        if !self.timeline.is_empty() {
            let view = view_of(world, &self.geometry);
            let names = view.robots.iter().map(|r| r.name.clone()).collect();
            self.timeline.host.set_robots(names, self.templates.clone());
            let fired = self.timeline.step(&view)?;
            for event in fired {
                self.fired.push((view.time_secs, event.name.clone()));
                let actions: Vec<String> = event.actions.iter().map(|a| format!("{a:?}")).collect();
                let actions = if actions.is_empty() {
                    "no actions".to_string()
                } else {
                    actions.join(", ")
                };
                self.journal.push((
                    EventLevel::Info,
                    format!(
                        "event \"{}\" fired (line {}): {actions}",
                        event.name, event.line
                    ),
                ));
                for action in event.actions {
                    match self.apply(world, &event.name, event.line, &action)? {
                        Applied::Done { geometry, truth } => {
                            geometry_changed |= geometry;
                            truth_changed |= truth;
                        }
                        Applied::Wait => {
                            self.delayed_actions += 1;
                            self.journal.push((
                                EventLevel::Warn,
                                format!(
                                    "event \"{}\": {action:?} waits for the way to clear",
                                    event.name
                                ),
                            ));
                            self.pending.push(Pending {
                                event: event.name.clone(),
                                line: event.line,
                                action,
                            });
                        }
                    }
                }
            }
        }
        if geometry_changed {
            world.resource_mut::<WorldGeometry>().0 = self.geometry.build_world();
        }
        if geometry_changed || truth_changed {
            self.refresh_ground_truth(world);
        }
        Ok(())
    }

    fn refresh_ground_truth(&self, world: &mut World) {
        let mut q = world.query::<&GroundTruthPose>();
        let mut seeds: Vec<Vec2> = q.iter(world).map(|p| p.0.translation()).collect();
        seeds.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
        let (grid, free_cells) = self.geometry.ground_truth(
            &world.resource::<WorldGeometry>().0,
            self.truth_geometry,
            &seeds,
        );
        if let Some(mut coverage) = world.get_resource_mut::<CoverageState>() {
            coverage.set_ground_truth(&grid);
        }
        world.insert_resource(GroundTruthMap { grid, free_cells });
    }

    fn apply(
        &mut self,
        world: &mut World,
        event: &str,
        line: usize,
        action: &ActionSpec,
    ) -> Result<Applied, ScriptError> {
        let done = Applied::Done {
            geometry: false,
            truth: false,
        };
        let robot = |world: &mut World, name: &str| {
            find_robot(world, name)
                .ok_or_else(|| self.error_at(line, event, format!("no robot named \"{name}\" now")))
        };
        Ok(match action {
            ActionSpec::OpenDoor(name) | ActionSpec::CloseDoor(name) => {
                let open = matches!(action, ActionSpec::OpenDoor(_));
                let Some(door) = self.geometry.door_mut(name) else {
                    return Err(self.error_at(line, event, format!("no door named \"{name}\"")));
                };
                if door.open == open {
                    return Ok(done);
                }
                let leaf = door.segments.clone();
                if !open && blocks_any_robot(world, &leaf, false) {
                    return Ok(Applied::Wait);
                }
                if let Some(door) = self.geometry.door_mut(name) {
                    door.open = open;
                }
                Applied::Done {
                    geometry: true,
                    truth: false,
                }
            }
            ActionSpec::MoveObstacle { name, to } => {
                let Some(obstacle) = self.geometry.obstacle_mut(name) else {
                    return Err(self.error_at(
                        line,
                        event,
                        format!("no obstacle named \"{name}\""),
                    ));
                };
                let pose = to.to_pose();
                let outline = obstacle.shape.segments_at(&pose);
                // Within the ground-truth grid (the world's bounds and a margin): the wall index
                // is rebuilt over the bounds of everything, so a far move would size it by the
                // distance (found by `tests/fuzz_scripts.rs`: 480 MB for a move tens of km away).
                let area = self.truth_geometry;
                let (lo, hi) = (area.origin_m, area.origin_m + area.size_m());
                let inside = |p: Vec2| p.x >= lo.x && p.y >= lo.y && p.x <= hi.x && p.y <= hi.y;
                if !outline.iter().all(|s| inside(s.a) && inside(s.b)) {
                    return Err(self.error_at(
                        line,
                        event,
                        format!(
                            "cannot move obstacle \"{name}\" to ({}, {}): outside the world ({} .. {}, {} .. {} m)",
                            to.x, to.y, lo.x, hi.x, lo.y, hi.y
                        ),
                    ));
                }
                if blocks_any_robot(world, &outline, true) {
                    return Ok(Applied::Wait);
                }
                if let Some(obstacle) = self.geometry.obstacle_mut(name) {
                    obstacle.pose = pose;
                }
                Applied::Done {
                    geometry: true,
                    truth: false,
                }
            }
            ActionSpec::Spawn(spec) => {
                if find_robot(world, &spec.name).is_some()
                    || world.resource::<RobotRoster>().names.contains(&spec.name)
                {
                    return Err(self.error_at(
                        line,
                        event,
                        format!("robot \"{}\" exists already", spec.name),
                    ));
                }
                let pose = spec.start.to_pose();
                let half = spec.model.half_extents_m();
                let margin = Vec2::splat(super::geometry::CLEARANCE_M);
                if world
                    .resource::<WorldGeometry>()
                    .0
                    .collides_rectangle(&pose, half + margin)
                {
                    return Ok(Applied::Wait);
                }
                let mut q = world.query::<(&GroundTruthPose, &Body)>();
                if q.iter(world).any(|(p, b)| {
                    rectangles_overlap(&pose, half + margin, &p.0, b.0.half_extents_m())
                }) {
                    return Ok(Applied::Wait);
                }
                spawn_robot(world, spec);
                if !self.templates.iter().any(|t| t.name == spec.name) {
                    self.templates.push(spec.clone());
                }
                Applied::Done {
                    geometry: false,
                    truth: true,
                }
            }
            ActionSpec::Remove(name) => {
                let entity = robot(world, name)?;
                world.despawn(entity);
                done
            }
            ActionSpec::Goal { robot: name, x, y } => {
                let entity = robot(world, name)?;
                // An exploring robot plans its way there with A* on the shared map.
                crate::external::command_goal(world, entity, Vec2::new(*x, *y));
                done
            }
            ActionSpec::Waypoints {
                robot: name,
                points,
            } => {
                let entity = robot(world, name)?;
                drive(
                    world,
                    entity,
                    points.iter().map(|p| Vec2::new(p.0, p.1)).collect(),
                );
                done
            }
            ActionSpec::SetMaxSpeed { robot: name, mps } => {
                let entity = robot(world, name)?;
                let mut e = world.entity_mut(entity);
                if let Some(mut body) = e.get_mut::<Body>() {
                    body.0.max_speed_mps = *mps;
                }
                done
            }
            ActionSpec::SetInflation(m) => {
                let Some(mut settings) = world.get_resource_mut::<ExplorationSettings>() else {
                    return Ok(done);
                };
                settings.clearance_m = *m;
                let field = settings.field_config();
                let mut q = world.query::<&mut Explorer>();
                for mut explorer in q.iter_mut(world) {
                    explorer.field = DistanceField::new(field);
                    explorer.interrupt();
                }
                if let Some(mut shared) = world.get_resource_mut::<SharedMap>() {
                    // A new version makes the planner rebuild its inflated cost map; the
                    // frontiers are found anew with the new goal clearance at the next merge.
                    shared.version += 1;
                    shared.frontiers = None;
                    shared.versions.clear();
                }
                done
            }
            ActionSpec::SetStopAtCoverage(c) => {
                if let Some(mut settings) = world.get_resource_mut::<ExplorationSettings>() {
                    settings.stop_at_coverage = *c;
                }
                done
            }
            ActionSpec::End(outcome) => {
                let mut run = world.resource_mut::<RunOutcome>();
                if run.0.is_none() {
                    run.0 = Some(outcome.clone());
                }
                done
            }
            ActionSpec::Script(_) | ActionSpec::ScriptFile(_) => {
                unreachable!("the timeline runs scripts and returns their actions")
            }
        })
    }
}

/// Gives a robot a tour that overrides its behaviour until done.
fn drive(world: &mut World, entity: Entity, points: Vec<Vec2>) {
    let mut e = world.entity_mut(entity);
    e.insert(WaypointTour::new(points));
    if let Some(mut explorer) = e.get_mut::<Explorer>() {
        explorer.interrupt();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::setup::{RunOptions, SimRun, build_simulation};
    use crate::trajectory::TrajectoryLog;
    use rove_engine::scan::LaserScan;
    use std::path::Path;

    /// A 10 x 6 m room split at x = 1 by a wall with a 1.2 m doorway closed by door "d".
    fn room(robots: &str, events: &str, door_open: bool) -> LoadedScene {
        let text = format!(
            r#"Scene(
    name: "door_room",
    duration_secs: 30.0,
    behaviour: Idle,
    world: Geometry(walls: [
        Polyline(points: [(-5, -3), (5, -3), (5, 3), (-5, 3)], closed: true),
        Segment((1, -3), (1, -0.6)),
        Segment((1, 0.6), (1, 3)),
    ]),
    doors: [Door(name: "d", walls: [Segment((1, -0.6), (1, 0.6))], open: {door_open})],
    robots: [{robots}],
    events: [{events}],
)"#
        );
        match LoadedScene::from_text(Path::new("door_room.ron"), text) {
            Ok(l) => l,
            Err(e) => panic!("test scene: {e}"),
        }
    }

    fn build(loaded: &LoadedScene, core_only: bool) -> SimRun {
        match build_simulation(
            loaded,
            &RunOptions {
                core_only,
                ..Default::default()
            },
        ) {
            Ok(run) => run,
            Err(e) => panic!("builds: {e}"),
        }
    }

    fn pose_of(run: &mut SimRun, name: &str) -> rove_engine::math::Pose2 {
        let mut q = run.sim.world.query::<(&Robot, &GroundTruthPose)>();
        q.iter(&run.sim.world)
            .find(|(r, _)| r.name == name)
            .map(|(_, p)| p.0)
            .unwrap_or_else(|| panic!("robot {name} exists"))
    }

    fn step_to(run: &mut SimRun, secs: f64) {
        while run.sim.clock().time_secs() < secs - 1e-9 {
            run.sim.step();
        }
    }

    #[test]
    fn a_timeline_scene_has_no_ambiguous_systems() {
        let loaded = room(
            r#"Robot(name: "a", start: (x: -2, y: 0))"#,
            r#"Event(when: At(1), then: [OpenDoor("d")])"#,
            false,
        );
        let mut run = build(&loaded, false);
        run.sim.check_ambiguities().expect("no ambiguous systems");
    }

    #[test]
    fn a_closed_door_stops_the_lidar_and_the_robot_until_it_opens() {
        let loaded = room(
            r#"Robot(name: "a", start: (x: -2, y: 0), lidar: (beams: 3, angle_min_deg: -10, angle_max_deg: 10, noise_std_m: 0), waypoints: [(3, 0)])"#,
            r#"Event(name: "open", when: At(8.0), then: [OpenDoor("d")])"#,
            false,
        );
        let mut run = build(&loaded, true);
        run.sim.step();
        let ahead = |run: &mut SimRun| {
            let mut q = run.sim.world.query::<&LaserScan>();
            q.single(&run.sim.world).expect("one robot").ranges_m[1]
        };
        let closed = ahead(&mut run);
        assert!(
            (closed - 3.0).abs() < 0.05,
            "the closed door is 3 m ahead: {closed}"
        );
        step_to(&mut run, 7.9);
        let stopped = pose_of(&mut run, "a");
        assert!(
            stopped.x < 1.0 - 0.45,
            "the robot cannot pass the closed door: at x = {}",
            stopped.x
        );
        let blocked = {
            let mut q = run.sim.world.query::<&MotionStatus>();
            q.single(&run.sim.world).expect("one robot").blocked
        };
        assert!(blocked, "it is blocked at the door");
        let free_before = run.sim.world.resource::<GroundTruthMap>().free_cells;
        step_to(&mut run, 8.0);
        run.sim.step();
        let open = ahead(&mut run);
        assert!(open > closed + 1.0, "through the open doorway: {open} m");
        let free_after = run.sim.world.resource::<GroundTruthMap>().free_cells;
        assert!(
            free_after > free_before + 1000,
            "the room behind joins the ground truth: {free_before} -> {free_after} cells"
        );
        step_to(&mut run, 20.0);
        let through = pose_of(&mut run, "a");
        assert!(
            through.x > 2.0,
            "through the doorway once open: x = {}",
            through.x
        );
        let state = run.sim.world.resource::<ScriptState>();
        assert_eq!(state.fired, vec![(8.0, "open".to_string())]);
    }

    #[test]
    fn a_door_does_not_close_on_a_robot() {
        let loaded = room(
            r#"Robot(name: "a", start: (x: 1, y: 0), waypoints: [(-1, 0), (-3, 0)])"#,
            r#"Event(name: "close", when: At(0.1), then: [CloseDoor("d")])"#,
            true,
        );
        let mut run = build(&loaded, true);
        step_to(&mut run, 0.5);
        let state = run.sim.world.resource::<ScriptState>();
        assert!(state.geometry.doors[0].open, "the robot is in the doorway");
        assert_eq!(state.delayed_actions, 1);
        step_to(&mut run, 8.0);
        let state = run.sim.world.resource::<ScriptState>();
        assert!(!state.geometry.doors[0].open, "closed once the robot left");
        assert!(pose_of(&mut run, "a").x < 0.0);
    }

    #[test]
    fn a_spawned_robot_gets_slam_an_explorer_and_trajectory_rows() {
        let loaded = room(
            r#"Robot(name: "a", start: (x: -2, y: 0), lidar: (beams: 181))"#,
            r#"Event(name: "join", when: At(0.5), then: [Spawn(Robot(name: "b", start: (x: -2, y: 1.5), lidar: (beams: 181)))]),
               Event(name: "leave", when: At(1.5), then: [Remove("a")])"#,
            true,
        );
        let mut run = build(&loaded, false);
        // An Idle scene has no explorer; this test wants one: rebuild as an exploring scene.
        let mut explore = loaded.clone();
        explore.scene.behaviour = rove_engine::scene::Behaviour::Explore;
        let mut run_explore = build(&explore, false);
        for run in [&mut run, &mut run_explore] {
            step_to(run, 1.0);
            let mut q = run.sim.world.query::<&Robot>();
            assert_eq!(q.iter(&run.sim.world).count(), 2, "b joined");
            let rows = &run.sim.world.resource::<TrajectoryLog>().rows;
            assert!(rows.iter().any(|r| r.robot == 1), "b has trajectory rows");
            assert_eq!(run.sim.world.resource::<RobotRoster>().names, ["a", "b"]);
            step_to(run, 2.0);
            let mut q = run.sim.world.query::<&Robot>();
            let names: Vec<String> = q.iter(&run.sim.world).map(|r| r.name.clone()).collect();
            assert_eq!(names, ["b"], "a left");
        }
        let mut q = run_explore
            .sim
            .world
            .query::<(&Robot, &crate::slam::system::SlamState, &Explorer)>();
        let (robot, slam, _) = q.single(&run_explore.sim.world).expect("b explores");
        assert_eq!(robot.index, 1);
        assert!(slam.grid.is_some(), "b maps with its own SLAM");
    }

    /// `spawn` is a reserved keyword of rhai: a script calling the function of that name failed
    /// to compile ("'spawn' is a reserved keyword", found by `tests/fuzz_scripts.rs`). It is
    /// `spawn_robot` now, beside `remove_robot`.
    #[test]
    fn a_script_spawns_a_robot() {
        let loaded = room(
            r#"Robot(name: "a", start: (x: -2, y: 0))"#,
            r#"Event(name: "join", when: At(0.2), then: [Script("spawn_robot(\"a\", \"b\", -2.0, 1.5, 90.0);")])"#,
            true,
        );
        let mut run = build(&loaded, true);
        step_to(&mut run, 1.0);
        assert_eq!(run.sim.outcome(), None, "no script error");
        let b = pose_of(&mut run, "b");
        assert!(
            (b.x + 2.0).abs() < 0.1 && (b.y - 1.5).abs() < 0.1,
            "b at {b:?}"
        );
    }

    #[test]
    fn an_obstacle_moved_far_outside_the_world_is_a_script_error() {
        // The world's wall index was rebuilt over the far obstacle's bounds: 2.5 GB at 99 km.
        let loaded = room(
            r#"Robot(name: "a", start: (x: -2, y: 0))"#,
            r#"Event(name: "fling", when: At(0.2), then: [Script("move_obstacle(\"crate\", 99000.0, 99000.0, 0.0);")])"#,
            true,
        );
        let text = loaded.text.replace(
            "doors: [",
            "obstacles: [Obstacle(name: \"crate\", shape: Box((0.4, 0.4)), pose: (x: 3, y: -2))],\n    doors: [",
        );
        let loaded = match LoadedScene::from_text(Path::new("door_room.ron"), text) {
            Ok(l) => l,
            Err(e) => panic!("test scene: {e}"),
        };
        let mut run = build(&loaded, true);
        step_to(&mut run, 1.0);
        let outcome = run.sim.outcome().expect("ended by the script error");
        assert!(
            outcome.contains("door_room.ron:") && outcome.contains("outside the world"),
            "{outcome}"
        );
    }

    #[test]
    fn a_script_error_ends_the_run_naming_the_line() {
        let loaded = room(
            r#"Robot(name: "a", start: (x: -2, y: 0))"#,
            r#"Event(name: "spin", when: At(0.2), then: [Script("while true { }")])"#,
            true,
        );
        let line = loaded
            .text
            .lines()
            .position(|l| l.contains("while true"))
            .expect("there")
            + 1;
        let mut run = build(&loaded, true);
        run.run_to_end(|_| {});
        let outcome = run.sim.outcome().expect("ended");
        assert!(
            outcome.starts_with(&format!("script error: door_room.ron:{line}: ")),
            "{outcome}"
        );
        assert!(outcome.contains("Too many operations"), "{outcome}");
        assert!(run.sim.clock().time_secs() < 1.0);
    }

    #[test]
    fn an_exploring_robot_plans_its_way_to_a_commanded_goal_through_the_door() {
        // The straight line from the start to the goal crosses the wall above the doorway.
        let base = room(
            r#"Robot(name: "a", start: (x: -2, y: 1.5))"#,
            r#"Event(when: At(1.0), then: [Goal(robot: "a", x: 3, y: 1.5)]),
               Event(when: Reached(robot: "a", x: 3, y: 1.5, tolerance_m: 0.5), then: [End("arrived")])"#,
            true,
        );
        let text = base.text.replace("behaviour: Idle", "behaviour: Explore");
        let loaded = match LoadedScene::from_text(Path::new("door_room.ron"), text) {
            Ok(l) => l,
            Err(e) => panic!("test scene: {e}"),
        };
        let mut run = build(&loaded, false);
        run.run_to_end(|_| {});
        assert_eq!(
            run.sim.outcome().as_deref(),
            Some("arrived"),
            "at {:?} after {} s",
            pose_of(&mut run, "a"),
            run.sim.clock().time_secs()
        );
    }

    #[test]
    fn end_goal_and_max_speed_actions_act() {
        let loaded = room(
            r#"Robot(name: "a", start: (x: -2, y: 0))"#,
            r#"Event(when: At(0.0), then: [SetMaxSpeed(robot: "a", mps: 0.3), Goal(robot: "a", x: -4, y: 0)]),
               Event(when: Reached(robot: "a", x: -4, y: 0, tolerance_m: 0.4), then: [End("arrived")])"#,
            true,
        );
        let mut run = build(&loaded, true);
        run.run_to_end(|_| {});
        assert_eq!(run.sim.outcome().as_deref(), Some("arrived"));
        let secs = run.sim.clock().time_secs();
        assert!(secs > 1.6 / 0.3, "at most 0.3 m/s: arrived after {secs} s");
    }
}
