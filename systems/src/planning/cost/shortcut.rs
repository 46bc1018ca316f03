//! Path shortcutting: the optimal cell path is replaced by straight segments between its turning
//! points wherever every cell a segment touches is passable and no costlier than the costliest
//! cell of the part of the path it replaces.

use super::CostGrid;
use super::cost_values::INSCRIBED;
use crate::planning::grid::Cell;

/// Visits every cell a segment between two cell centres touches, in order ("supercover": where
/// the segment passes exactly through a cell corner, both side cells are visited, so a passing
/// segment never cuts a corner). Stops and returns false as soon as `visit` does.
fn walk_segment(from: Cell, to: Cell, mut visit: impl FnMut(i64, i64) -> bool) -> bool {
    let (mut x, mut y) = (from.0 as i64, from.1 as i64);
    let (dx, dy) = (to.0 as i64 - x, to.1 as i64 - y);
    let (nx, ny) = (dx.abs(), dy.abs());
    let (sx, sy) = (dx.signum(), dy.signum());
    if !visit(x, y) {
        return false;
    }
    let (mut ix, mut iy) = (0i64, 0i64);
    while ix < nx || iy < ny {
        let decision = (1 + 2 * ix) * ny - (1 + 2 * iy) * nx;
        if decision == 0 {
            if !visit(x + sx, y) || !visit(x, y + sy) {
                return false;
            }
            x += sx;
            y += sy;
            ix += 1;
            iy += 1;
        } else if decision < 0 {
            x += sx;
            ix += 1;
        } else {
            y += sy;
            iy += 1;
        }
        if !visit(x, y) {
            return false;
        }
    }
    true
}

/// Emits the interior waypoints of the shortcut path (not the first and last cell): greedily, from
/// each anchor the farthest turning point of the cell path reachable by a straight segment that
/// stays on passable cells no costlier than the costliest cell of the path part it replaces.
pub(super) fn shortcut_waypoints(grid: &CostGrid, cells: &[Cell], emit: &mut impl FnMut(Cell)) {
    if cells.len() < 3 {
        return;
    }
    let cost_of = |c: Cell| grid.cost(c.0 as i64, c.1 as i64);
    let last = cells.len() - 1;
    // The end of the straight (or diagonal) run of cells that starts at `from`.
    let run_end = |from: usize| {
        let mut j = from + 1;
        while j < last && is_straight(cells[j - 1], cells[j], cells[j + 1]) {
            j += 1;
        }
        j
    };
    let mut anchor = 0usize;
    while anchor < last {
        // The first run is the path itself: always taken.
        let mut best = run_end(anchor);
        let mut max_cost = cells[anchor..=best]
            .iter()
            .map(|&c| cost_of(c))
            .max()
            .unwrap_or(0);
        while best < last {
            let j = run_end(best);
            max_cost = cells[best + 1..=j]
                .iter()
                .map(|&c| cost_of(c))
                .fold(max_cost, u8::max);
            let clear = walk_segment(cells[anchor], cells[j], |x, y| {
                let c = grid.cost(x, y);
                c < INSCRIBED && c <= max_cost
            });
            if !clear {
                break;
            }
            best = j;
        }
        if best == last {
            break;
        }
        emit(cells[best]);
        anchor = best;
    }
}

fn is_straight(a: Cell, b: Cell, c: Cell) -> bool {
    let d1 = (b.0 as i64 - a.0 as i64, b.1 as i64 - a.1 as i64);
    let d2 = (c.0 as i64 - b.0 as i64, c.1 as i64 - b.1 as i64);
    d1 == d2
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::SQRT_2;
    use crate::planning::cost::test_support::open_map;
    use crate::planning::cost::{CostConfig, CostPlanner};
    use crate::planning::test_support::SplitMix64;
    use rove_engine::grid::Occupancy;

    #[test]
    fn path_keeps_away_from_walls_and_shortcuts_never_cross_obstacles() {
        let mut rng = SplitMix64(99);
        let mut planner = CostPlanner::new();
        let mut planned = 0;
        for _ in 0..20 {
            let mut map = open_map(80, 60, 0.05);
            // Random wall segments.
            for _ in 0..12 {
                let (x, y) = (rng.below(80) as i64, rng.below(60) as i64);
                let horizontal = rng.below(2) == 0;
                for k in 0..15 {
                    if horizontal {
                        map.set(x + k, y, Occupancy::Occupied)
                    } else {
                        map.set(x, y + k, Occupancy::Occupied)
                    }
                }
            }
            let grid = CostGrid::build(&map, &CostConfig::default());
            let free_point = |rng: &mut SplitMix64| {
                (0..1000)
                    .map(|_| (rng.below(80), rng.below(60)))
                    .find(|&(x, y)| grid.is_passable(x as i64, y as i64))
            };
            let (Some(s), Some(g)) = (free_point(&mut rng), free_point(&mut rng)) else {
                continue;
            };
            let (start, goal) = (
                grid.geometry().cell_center(s.0, s.1),
                grid.geometry().cell_center(g.0, g.1),
            );
            let Ok(path) = planner.plan(&grid, start, goal) else {
                continue;
            };
            planned += 1;
            let points = &path.points_in_world;
            assert_eq!(
                (points[0], *points.last().expect("non-empty")),
                (start, goal)
            );
            // Every point of every segment (sampled finely) is passable: inside no inscribed zone.
            for pair in points.windows(2) {
                let steps = (pair[0].distance(pair[1]) / 0.005).ceil() as usize + 1;
                for k in 0..=steps {
                    let p = pair[0].lerp(pair[1], k as f32 / steps as f32);
                    let (x, y) = grid
                        .geometry()
                        .cell_of(p)
                        .expect("path stays inside the map");
                    assert!(
                        grid.is_passable(x as i64, y as i64),
                        "segment {pair:?} crosses cell ({x}, {y})"
                    );
                }
            }
            assert!(path.stats.length_m <= path.stats.cells as f32 * 0.05 * SQRT_2 as f32 + 1e-3);
        }
        assert!(
            planned >= 10,
            "only {planned} of 20 random queries had a path"
        );
    }

    #[test]
    fn shortcut_turns_a_staircase_into_one_segment() {
        let map = open_map(50, 50, 0.1);
        let grid = CostGrid::build(&map, &CostConfig::default());
        let start = grid.geometry().cell_center(2, 3);
        let goal = grid.geometry().cell_center(45, 20);
        let path = CostPlanner::new()
            .plan(&grid, start, goal)
            .expect("open map");
        assert_eq!(path.points_in_world.len(), 2, "{:?}", path.points_in_world);
        assert!((path.stats.length_m - start.distance(goal)).abs() < 1e-4);
        let no_shortcut = CostGrid::build(
            &map,
            &CostConfig {
                shortcut: false,
                ..CostConfig::default()
            },
        );
        let raw = CostPlanner::new()
            .plan(&no_shortcut, start, goal)
            .expect("open map");
        assert_eq!(raw.points_in_world.len() as u32, raw.stats.cells);
    }
}
