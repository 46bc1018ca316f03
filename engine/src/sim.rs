//! The tick: one bevy_ecs schedule run per fixed step, its phases ordered once.

use crate::components::{RunOutcome, SimClock};
use bevy_ecs::prelude::*;
use bevy_ecs::schedule::{ScheduleLabel, SingleThreadedExecutor};

/// The schedule run once per simulation tick.
#[derive(ScheduleLabel, Clone, Debug, PartialEq, Eq, Hash)]
pub struct SimTick;

/// The phases of a tick, in order. Systems join one with `.in_set(SimSystems::X)`; order
/// inside a phase is explicit (`.before`/`.after`/`.chain`), checked by the ambiguity test.
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum SimSystems {
    /// Scene scripts and scheduled events.
    Script,
    /// Sensors observe the world at the tick's time.
    Sense,
    /// Pose estimation (SLAM matching, dead reckoning).
    Estimate,
    /// Map updates and merging.
    Map,
    /// Goal choice and path planning.
    Plan,
    /// Controllers turn plans into velocity commands.
    Act,
    /// Motion, collisions and odometry move everything to the next tick.
    Integrate,
    /// Metrics and recorders observe the finished tick.
    Record,
}

/// A new tick schedule with the phases chained in order.
pub fn new_tick_schedule() -> Schedule {
    let mut schedule = Schedule::new(SimTick);
    // Parallelism lives inside the heavy systems (rayon, across robots); the systems themselves
    // run in one fixed order, so runs are identical whatever the thread count.
    schedule.set_executor(SingleThreadedExecutor::new());
    schedule.configure_sets(
        (
            SimSystems::Script,
            SimSystems::Sense,
            SimSystems::Estimate,
            SimSystems::Map,
            SimSystems::Plan,
            SimSystems::Act,
            SimSystems::Integrate,
            SimSystems::Record,
        )
            .chain(),
    );
    schedule
}

/// A subsystem that adds itself to a simulation, bevy-style: it inserts its resources, adds
/// its systems to the [`SimSystems`] phases, declares its own public `SystemSet` for others to
/// order against, and registers the observers that attach its per-robot state when a robot
/// appears. Taken by value: a plugin may own what it hands over (sinks, compiled scripts).
pub trait SimPlugin {
    /// Adds the subsystem to `sim`.
    fn build(self, sim: &mut Simulation);
}

/// A world and its tick schedule.
pub struct Simulation {
    /// All entities and resources.
    pub world: World,
    /// The tick schedule.
    pub schedule: Schedule,
}

impl Simulation {
    /// A simulation with a clock at tick 0 and an empty tick schedule.
    pub fn new(dt_secs: f64) -> Self {
        let mut world = World::new();
        world.insert_resource(SimClock { tick: 0, dt_secs });
        world.insert_resource(RunOutcome::default());
        Self {
            world,
            schedule: new_tick_schedule(),
        }
    }

    /// Adds a plugin (see [`SimPlugin`]).
    pub fn add_plugin(&mut self, plugin: impl SimPlugin) -> &mut Self {
        plugin.build(self);
        self
    }

    /// Adds systems to the tick schedule.
    pub fn add_systems<M>(
        &mut self,
        systems: impl bevy_ecs::schedule::IntoScheduleConfigs<bevy_ecs::system::ScheduleSystem, M>,
    ) -> &mut Self {
        self.schedule.add_systems(systems);
        self
    }

    /// Builds the tick schedule with bevy's ambiguity detection as an error: fails with the
    /// list of unordered pairs of systems that touch the same data (one would make runs depend
    /// on the order the executor happens to pick).
    pub fn check_ambiguities(&mut self) -> Result<(), String> {
        use bevy_ecs::schedule::{LogLevel, ScheduleBuildSettings};
        let previous = self.schedule.get_build_settings();
        self.schedule.set_build_settings(ScheduleBuildSettings {
            ambiguity_detection: LogLevel::Error,
            ..previous.clone()
        });
        let result = match self.schedule.initialize(&mut self.world) {
            Ok(_) => Ok(()),
            // With the systems' and components' names, not their keys.
            Err(err) => Err(err.to_string(self.schedule.graph(), &self.world)),
        };
        self.schedule.set_build_settings(previous);
        result
    }

    /// Runs one tick, then advances the clock.
    pub fn step(&mut self) {
        self.schedule.run(&mut self.world);
        self.world.resource_mut::<SimClock>().tick += 1;
    }

    /// The clock.
    pub fn clock(&self) -> SimClock {
        *self.world.resource::<SimClock>()
    }

    /// Why the run ended, once it has.
    pub fn outcome(&self) -> Option<String> {
        self.world.resource::<RunOutcome>().0.clone()
    }
}
