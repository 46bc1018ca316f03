//! `rove plan-bench MAP.map SCEN.scen`: runs every query of a Moving AI scenario file through the
//! Jump Point Search planner (and optionally plain A*), checks the optimal lengths and prints the
//! timing.

use rove_engine::formats::movingai::{MovingAiMap, read_scenarios};
use rove_systems::planning::bench::{Report, run_scenarios_on};
use rove_systems::planning::{GridAstar, JumpPointSearch, SearchGrid};
use std::path::PathBuf;

/// Arguments of `rove plan-bench`.
#[derive(clap::Args)]
pub struct Args {
    /// The Moving AI `.map` file.
    pub map: PathBuf,
    /// Its `.scen` scenario file.
    pub scen: PathBuf,
    /// Also run plain A* (the reference) and print its numbers and the speed ratio.
    #[arg(long)]
    pub astar: bool,
}

/// Runs the benchmark; fails (non-zero exit) on a malformed file or any non-optimal answer.
pub fn run(args: Args) -> anyhow::Result<()> {
    let map = MovingAiMap::read(&args.map)?;
    let scenarios = read_scenarios(&args.scen)?;
    let grid = SearchGrid::from_movingai(&map);
    let profile = if cfg!(debug_assertions) {
        "debug (timings are not meaningful: build with --release)"
    } else {
        "release"
    };
    println!(
        "map {} ({} x {}), profile {profile}",
        args.map.display(),
        map.width,
        map.height
    );
    let jps = run_scenarios_on(&grid, &scenarios, &mut JumpPointSearch::new());
    print_report(&jps);
    let mut failures = jps.mismatches.len();
    if args.astar {
        let astar = run_scenarios_on(&grid, &scenarios, &mut GridAstar::new());
        print_report(&astar);
        println!(
            "speed-up jps vs astar (mean): {:.2}x",
            astar.mean_us / jps.mean_us.max(1e-9)
        );
        failures += astar.mismatches.len();
    }
    anyhow::ensure!(
        failures == 0,
        "{failures} queries of {} are not optimal",
        args.scen.display()
    );
    Ok(())
}

fn print_report(report: &Report) {
    println!("{}: queries {}", report.planner, report.queries);
    println!("{}: mismatches {}", report.planner, report.mismatches.len());
    for m in report.mismatches.iter().take(5) {
        println!(
            "  query {} {:?} -> {:?}: expected {:.8}, found {:?}",
            m.query_index, m.start, m.goal, m.expected, m.found
        );
    }
    println!(
        "{}: mean {:.2} us, median {:.2} us per query",
        report.planner, report.mean_us, report.median_us
    );
    println!(
        "{}: nodes expanded {} total, {:.1} per query",
        report.planner,
        report.total_expanded,
        report.mean_expanded()
    );
}
