//! Runs every query of the six Moving AI maps through JPS and plain A* and prints the harness
//! reports (a quick look without the CLI; `rove plan-bench` does the same per map).

use rove_engine::formats::movingai::{MovingAiMap, read_scenarios};
use rove_systems::planning::bench::{MOVINGAI_MAPS, data_dir, run_scenarios_on};
use rove_systems::planning::{GridAstar, JumpPointSearch, SearchGrid};
use std::path::Path;

fn main() {
    let dir = data_dir(&Path::new(env!("CARGO_MANIFEST_DIR")).join("..")).join("movingai");
    for name in MOVINGAI_MAPS {
        let (Ok(map), Ok(scenarios)) = (
            MovingAiMap::read(dir.join(name)),
            read_scenarios(dir.join(format!("{name}.scen"))),
        ) else {
            eprintln!("skipping {name}");
            continue;
        };
        let grid = SearchGrid::from_movingai(&map);
        let jps = run_scenarios_on(&grid, &scenarios, &mut JumpPointSearch::new());
        let mut reports = vec![jps];
        if std::env::var_os("JPS_ONLY").is_none() {
            reports.push(run_scenarios_on(&grid, &scenarios, &mut GridAstar::new()));
        }
        for r in &reports {
            println!(
                "{name:<20} {:<6} queries {:>6} mismatches {} mean {:>9.1} us median {:>9.1} us expanded {:>9.1}",
                r.planner,
                r.queries,
                r.mismatches.len(),
                r.mean_us,
                r.median_us,
                r.mean_expanded()
            );
        }
    }
}
