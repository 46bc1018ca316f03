//! One module per subcommand.

pub mod bench;
pub mod bench_record;
pub mod bench_slam;
pub mod bench_soak;
pub mod map;
pub mod plan_bench;
pub mod replay;
pub mod report;
pub mod run;
pub mod scene;
pub mod slam;
pub mod sweep;
pub mod view;

use clap::Subcommand;

/// The subcommands of `rove`.
#[derive(Subcommand)]
pub enum Command {
    /// Run a scene headless and write its metrics and trajectories.
    Run(run::Args),
    /// Run scenes over strategies x robot counts x seeds, several runs at a time, with a
    /// summary, statistics across seeds and coverage plots.
    Sweep(sweep::Args),
    /// Redraw a finished sweep's summary, statistics and plots; print its Markdown tables.
    Report(report::Args),
    /// Export maps: a scene's ground truth or a run's SLAM map, as a Nav2 map_server map.
    #[command(subcommand)]
    Map(map::MapCommand),
    /// Convert a recorded MCAP (rove's or ROS 2's) into a Rerun recording.
    Replay(replay::Args),
    /// Work with scene files.
    #[command(subcommand)]
    Scene(scene::SceneCommand),
    /// Benchmarks that print a table.
    #[command(subcommand)]
    Bench(bench::BenchCommand),
    /// Runs a Moving AI scenario file through the grid planner: optimality and timing.
    #[command(name = "plan-bench")]
    PlanBench(plan_bench::Args),
    /// Hector SLAM over a CARMEN log: map, trajectory and (with relations) the accuracy metric.
    Slam(slam::Args),
    /// Open a finished run in the Rerun viewer, or serve it in the web viewer (--web).
    View(view::Args),
}

/// Runs one subcommand.
pub fn dispatch(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Run(args) => run::run(args),
        Command::Sweep(args) => sweep::run(args),
        Command::Report(args) => report::run(args),
        Command::Map(cmd) => map::run(cmd),
        Command::Replay(args) => replay::run(args),
        Command::Scene(cmd) => scene::run(cmd),
        Command::Bench(cmd) => bench::run(cmd),
        Command::PlanBench(args) => plan_bench::run(args),
        Command::Slam(args) => slam::run(args),
        Command::View(args) => view::run(args),
    }
}
