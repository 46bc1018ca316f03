//! Control from outside the simulation (the Python API, a learned policy): a velocity command
//! that replaces, tick by tick, what a robot's own behaviour commands, and goals driven to by
//! the built-in planner and follower, the way a scene event's `Goal` is.

use crate::body::BodySystems;
use crate::control::WaypointTour;
use crate::explore::system::{ExploreSystems, Explorer};
use bevy_ecs::prelude::*;
use rove_engine::components::{Robot, VelocityCommand};
use rove_engine::math::Vec2;
use rove_engine::sim::{SimPlugin, SimSystems, Simulation};

/// A velocity command given from outside: while set, it replaces what the robot's waypoint
/// tour or explorer commands (the model's limits still apply when it is integrated). `None`
/// (the default) leaves the robot to its own behaviour.
#[derive(Component, Clone, Copy, Debug, Default, PartialEq)]
pub struct CommandOverride(pub Option<VelocityCommand>);

/// Replaces the velocity command of every robot with an override (the `Act` phase, after the
/// tours and the path followers).
pub fn apply_command_overrides(mut robots: Query<(&CommandOverride, &mut VelocityCommand)>) {
    for (command_override, mut command) in &mut robots {
        if let Some(external) = command_override.0 {
            *command = external;
        }
    }
}

/// Sets or clears a robot's velocity override. Clearing it also zeroes the robot's command, so
/// that a robot whose behaviour commands nothing (idle, a finished tour) stops instead of
/// driving on with the last override; a tour or explorer commands again in the next tick.
pub fn set_override(world: &mut World, entity: Entity, command: Option<VelocityCommand>) {
    let mut e = world.entity_mut(entity);
    if let Some(mut o) = e.get_mut::<CommandOverride>() {
        o.0 = command;
    }
    if command.is_none()
        && let Some(mut c) = e.get_mut::<VelocityCommand>()
    {
        *c = VelocityCommand::default();
    }
}

/// Sends a robot to `goal` (world metres): an exploring robot plans its way there with A* on
/// the shared map and explores again once there (or once no path is found); any other robot
/// drives straight to it with the waypoint controller, then resumes its behaviour.
pub fn command_goal(world: &mut World, entity: Entity, goal: Vec2) {
    let mut e = world.entity_mut(entity);
    if let Some(mut explorer) = e.get_mut::<Explorer>() {
        explorer.interrupt();
        explorer.commanded_goal = Some(goal);
        e.remove::<WaypointTour>();
    } else {
        e.insert(WaypointTour::new(vec![goal]));
    }
}

/// The goal a robot is driving to because of [`command_goal`], if it still is.
pub fn commanded_goal(world: &World, entity: Entity) -> Option<Vec2> {
    let e = world.entity(entity);
    if let Some(explorer) = e.get::<Explorer>() {
        return explorer.commanded_goal;
    }
    e.get::<WaypointTour>()
        .filter(|t| !t.is_done())
        .and_then(|t| t.points.last().copied())
}

/// Gives a robot its (empty) override as it appears.
fn attach_override(add: On<Add<Robot>>, mut commands: Commands) {
    commands
        .entity(add.event().entity)
        .insert(CommandOverride::default());
}

/// The systems of external control, for other plugins to order against.
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ExternalSystems {
    /// `apply_command_overrides` (`Act`, last).
    ApplyOverrides,
}

/// External velocity commands for every robot ([`CommandOverride`]), those present when it is
/// added and those spawned later. It changes nothing until an override is set: a run with it
/// and no overrides is the run without it.
#[derive(Clone, Copy, Debug, Default)]
pub struct ExternalControlPlugin;

impl SimPlugin for ExternalControlPlugin {
    fn build(self, sim: &mut Simulation) {
        // Robots already spawned get theirs now; later ones as they appear.
        let mut q = sim
            .world
            .query_filtered::<Entity, (With<Robot>, Without<CommandOverride>)>();
        let present: Vec<Entity> = q.iter(&sim.world).collect();
        for entity in present {
            sim.world
                .entity_mut(entity)
                .insert(CommandOverride::default());
        }
        sim.world.add_observer(attach_override);
        sim.add_systems(
            apply_command_overrides
                .in_set(ExternalSystems::ApplyOverrides)
                .in_set(SimSystems::Act)
                .after(BodySystems::FollowWaypoints)
                .after(ExploreSystems::FollowPaths),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::setup::{RunOptions, build_simulation};
    use rove_engine::components::{BodyVelocity, GroundTruthPose};
    use rove_engine::scene::LoadedScene;
    use std::path::Path;

    const ROOM: &str = r#"Scene(
        name: "room",
        duration_secs: 5.0,
        behaviour: Idle,
        world: Geometry(walls: [Polyline(points: [(-4, -3), (4, -3), (4, 3), (-4, 3)], closed: true)]),
        robots: [Robot(name: "a", start: (x: -2, y: 0))],
    )"#;

    #[test]
    fn an_override_drives_an_idle_robot_and_none_stops_it() {
        let loaded =
            LoadedScene::from_text(Path::new("room.ron"), ROOM.into()).expect("scene parses");
        let mut run = build_simulation(&loaded, &RunOptions::default()).expect("builds");
        run.sim.add_plugin(ExternalControlPlugin);
        run.sim
            .check_ambiguities()
            .expect("the override is ordered after every other command");
        let robot = run
            .sim
            .world
            .query::<(Entity, &Robot)>()
            .single(&run.sim.world)
            .expect("one robot")
            .0;
        assert!(
            run.sim.world.get::<CommandOverride>(robot).is_some(),
            "attached"
        );
        set_override(
            &mut run.sim.world,
            robot,
            Some(VelocityCommand {
                v_mps: 0.5,
                omega_rps: 0.0,
            }),
        );
        for _ in 0..40 {
            run.sim.step();
        }
        let x = run
            .sim
            .world
            .get::<GroundTruthPose>(robot)
            .expect("a pose")
            .0
            .x;
        assert!(x > -1.8, "driven forward: x = {x}");
        set_override(&mut run.sim.world, robot, None);
        for _ in 0..80 {
            run.sim.step();
        }
        let v = run
            .sim
            .world
            .get::<BodyVelocity>(robot)
            .expect("a velocity")
            .v_mps;
        assert!(
            v.abs() < 1e-3,
            "an idle robot stops once the override is gone: v = {v}"
        );
    }

    #[test]
    fn a_goal_is_driven_to_without_exploration() {
        let loaded =
            LoadedScene::from_text(Path::new("room.ron"), ROOM.into()).expect("scene parses");
        let mut run = build_simulation(&loaded, &RunOptions::default()).expect("builds");
        run.sim.add_plugin(ExternalControlPlugin);
        let robot = run
            .sim
            .world
            .query::<(Entity, &Robot)>()
            .single(&run.sim.world)
            .expect("one robot")
            .0;
        command_goal(&mut run.sim.world, robot, Vec2::new(1.0, 1.0));
        assert_eq!(
            commanded_goal(&run.sim.world, robot),
            Some(Vec2::new(1.0, 1.0))
        );
        for _ in 0..run.max_ticks {
            run.sim.step();
        }
        let p = run
            .sim
            .world
            .get::<GroundTruthPose>(robot)
            .expect("a pose")
            .0;
        assert!(
            (p.translation() - Vec2::new(1.0, 1.0)).length() < 0.5,
            "reached: {p:?}"
        );
        assert_eq!(commanded_goal(&run.sim.world, robot), None);
    }
}
