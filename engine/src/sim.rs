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
