//! Every query of the six Moving AI maps in `shared/data/movingai` is answered with the optimal
//! length (to 1e-4) by Jump Point Search; a sample is cross-checked with plain A*. Skips with a
//! message when the data folder is absent.

use rayon::prelude::*;
use rove_engine::formats::movingai::{MovingAiMap, read_scenarios};
use rove_systems::planning::bench::{MOVINGAI_MAPS, data_dir, run_scenarios_on};
use rove_systems::planning::{GridAstar, JumpPointSearch, SearchGrid};
use std::path::Path;

fn movingai_dir() -> Option<std::path::PathBuf> {
    let workspace_root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let dir = data_dir(&workspace_root).join("movingai");
    if dir.is_dir() {
        Some(dir)
    } else {
        eprintln!(
            "skipping: Moving AI data folder {} is absent (set ROVE_DATA)",
            dir.display()
        );
        None
    }
}

#[test]
fn jps_is_optimal_on_all_queries_of_all_maps() {
    let Some(dir) = movingai_dir() else { return };
    let mut astar = GridAstar::new();
    let mut total = 0;
    for name in MOVINGAI_MAPS {
        let map_path = dir.join(name);
        if !map_path.is_file() {
            eprintln!("skipping {name}: {} is absent", map_path.display());
            continue;
        }
        let map = MovingAiMap::read(&map_path).unwrap_or_else(|err| panic!("{err}"));
        let scenarios =
            read_scenarios(dir.join(format!("{name}.scen"))).unwrap_or_else(|err| panic!("{err}"));
        let grid = SearchGrid::from_movingai(&map);
        // Chunks of queries in parallel (one planner per worker) keep the dev-profile run short.
        let reports: Vec<_> = scenarios
            .par_chunks(256)
            .map_init(JumpPointSearch::new, |jps, chunk| {
                run_scenarios_on(&grid, chunk, jps)
            })
            .collect();
        let mismatches: Vec<_> = reports.iter().flat_map(|r| r.mismatches.iter()).collect();
        assert!(
            mismatches.is_empty(),
            "{name}: {} mismatches (indices per chunk), first {:?}",
            mismatches.len(),
            mismatches.first()
        );
        let queries: usize = reports.iter().map(|r| r.queries).sum();
        assert_eq!(queries, scenarios.len());
        let expanded: u64 = reports.iter().map(|r| r.total_expanded).sum();
        // Plain A* on every 50th query: the reference agrees too.
        let sample: Vec<_> = scenarios.iter().step_by(50).cloned().collect();
        let reference = run_scenarios_on(&grid, &sample, &mut astar);
        assert!(
            reference.mismatches.is_empty(),
            "{name}: A* mismatches {:?}",
            reference.mismatches.first()
        );
        eprintln!(
            "{name}: {queries} queries optimal, {:.0} nodes expanded per query",
            expanded as f64 / queries as f64
        );
        total += queries;
    }
    eprintln!("{total} queries checked");
}
