//! Plain optimal A* on a [`SearchGrid`]: the reference the faster [`super::JumpPointSearch`] is
//! checked against, and the shared query checks and path reconstruction.

use super::grid::{Cell, SearchGrid};
use super::nodes::{NO_PARENT, NodeTable, OpenList};
use super::{Endpoint, GridPlanner, NoPathReason, PlanError, SQRT_2, SearchStats};

/// Checks a query's cells and returns their padded nodes: out-of-grid cells are an error, blocked
/// ends a `NoPath` reason.
pub(crate) fn check_query(
    grid: &SearchGrid,
    start: Cell,
    goal: Cell,
) -> Result<(u32, u32), PlanError> {
    for (which, cell) in [(Endpoint::Start, start), (Endpoint::Goal, goal)] {
        if cell.0 >= grid.width() || cell.1 >= grid.height() {
            return Err(PlanError::OutOfGrid {
                which,
                x: cell.0,
                y: cell.1,
                width: grid.width(),
                height: grid.height(),
            });
        }
    }
    if !grid.is_free(start.0 as i64, start.1 as i64) {
        return Err(PlanError::NoPath(NoPathReason::StartBlocked));
    }
    if !grid.is_free(goal.0 as i64, goal.1 as i64) {
        return Err(PlanError::NoPath(NoPathReason::GoalBlocked));
    }
    Ok((grid.node(start), grid.node(goal)))
}

/// Writes the cells from the start to `goal_node` into `path`, following parents and filling in
/// the cells of each straight or diagonal segment between a node and its parent.
pub(crate) fn reconstruct(
    grid: &SearchGrid,
    nodes: &NodeTable,
    goal_node: u32,
    path: &mut Vec<Cell>,
) {
    path.clear();
    let mut node = goal_node;
    loop {
        let cell = grid.cell(node);
        path.push(cell);
        let parent = nodes.parent(node);
        if parent == NO_PARENT {
            break;
        }
        // Fill the segment parent -> node (exclusive of both ends), walking back from node.
        let p = grid.cell(parent);
        let sx = (p.0 as i64 - cell.0 as i64).signum();
        let sy = (p.1 as i64 - cell.1 as i64).signum();
        let (mut x, mut y) = (cell.0 as i64 + sx, cell.1 as i64 + sy);
        while (x, y) != (p.0 as i64, p.1 as i64) {
            path.push((x as u32, y as u32));
            x += sx;
            y += sy;
        }
        node = parent;
    }
    path.reverse();
}

/// The octile heuristic from padded coordinates.
#[inline(always)]
pub(crate) fn octile(ax: usize, ay: usize, bx: usize, by: usize) -> f64 {
    let dx = ax.abs_diff(bx) as f64;
    let dy = ay.abs_diff(by) as f64;
    if dx < dy {
        dy + (SQRT_2 - 1.0) * dx
    } else {
        dx + (SQRT_2 - 1.0) * dy
    }
}

/// Plain A*: 8-connected, diagonal cost sqrt(2), no corner cutting, octile heuristic, optimal.
///
/// Holds its node arrays and open list between queries, so a query allocates nothing once the
/// buffers have grown to the grid's size.
#[derive(Clone, Debug, Default)]
pub struct GridAstar {
    nodes: NodeTable,
    open: OpenList,
}

impl GridAstar {
    /// A planner with empty buffers (they grow on the first query).
    pub fn new() -> Self {
        Self::default()
    }
}

impl GridPlanner for GridAstar {
    fn plan_into(
        &mut self,
        grid: &SearchGrid,
        start: Cell,
        goal: Cell,
        path: &mut Vec<Cell>,
    ) -> Result<SearchStats, PlanError> {
        path.clear();
        let (start_node, goal_node) = check_query(grid, start, goal)?;
        let stride = grid.stride();
        let free = grid.free_flags();
        let (gx, gy) = (goal_node as usize % stride, goal_node as usize / stride);
        self.nodes.begin(grid.node_count());
        self.open.clear();
        self.nodes.set(start_node, 0.0, NO_PARENT);
        let s = start_node as usize;
        self.open
            .push(octile(s % stride, s / stride, gx, gy), 0.0, start_node);
        let straight = [1isize, -1, stride as isize, -(stride as isize)];
        let mut expanded = 0u32;
        while let Some(entry) = self.open.pop_current(&self.nodes) {
            let node = entry.node as usize;
            if entry.node == goal_node {
                reconstruct(grid, &self.nodes, goal_node, path);
                return Ok(SearchStats {
                    length: entry.g,
                    expanded,
                });
            }
            expanded += 1;
            for &d in &straight {
                let n = node.wrapping_add_signed(d);
                if free[n] != 0 {
                    self.relax(n, entry.g + 1.0, entry.node, stride, gx, gy);
                }
            }
            for &dy in &straight[2..] {
                if free[node.wrapping_add_signed(dy)] == 0 {
                    continue;
                }
                for &dx in &straight[..2] {
                    let n = node.wrapping_add_signed(dx + dy);
                    if free[n] != 0 && free[node.wrapping_add_signed(dx)] != 0 {
                        self.relax(n, entry.g + SQRT_2, entry.node, stride, gx, gy);
                    }
                }
            }
        }
        Err(PlanError::NoPath(NoPathReason::Unreachable))
    }

    fn name(&self) -> &'static str {
        "astar"
    }
}

impl GridAstar {
    #[inline(always)]
    fn relax(&mut self, n: usize, g: f64, parent: u32, stride: usize, gx: usize, gy: usize) {
        if g < self.nodes.g(n as u32) {
            self.nodes.set(n as u32, g, parent);
            self.open
                .push(g + octile(n % stride, n / stride, gx, gy), g, n as u32);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_support::*;
    use super::*;

    #[test]
    fn straight_and_diagonal_costs() {
        let grid = ascii_grid(&["....", "....", "...."]);
        let mut planner = GridAstar::new();
        let (path, stats) = planner.plan(&grid, (0, 0), (3, 2)).expect("open grid");
        assert!(
            (stats.length - (1.0 + 2.0 * SQRT_2)).abs() < 1e-9,
            "{stats:?}"
        );
        assert!((check_path(&grid, &path, (0, 0), (3, 2)) - stats.length).abs() < 1e-9);
        let (path, stats) = planner.plan(&grid, (1, 1), (1, 1)).expect("start == goal");
        assert_eq!((path, stats.length), (vec![(1, 1)], 0.0));
    }

    #[test]
    fn does_not_cut_corners() {
        // The only free diagonal neighbour pair touches two blocked cells: no path through it.
        let grid = ascii_grid(&[".#", "#."]);
        let err = GridAstar::new().plan(&grid, (0, 0), (1, 1)).unwrap_err();
        assert_eq!(err, PlanError::NoPath(NoPathReason::Unreachable));
        // One side blocked is also a corner: the path goes around (2 straight steps).
        let grid = ascii_grid(&["..", "#."]);
        let (_, stats) = GridAstar::new()
            .plan(&grid, (0, 0), (1, 1))
            .expect("around the corner");
        assert_eq!(stats.length, 2.0);
    }

    #[test]
    fn typed_no_path_and_out_of_grid() {
        let grid = ascii_grid(&["..#.", "..#.", "..#."]);
        let mut planner = GridAstar::new();
        assert_eq!(
            planner.plan(&grid, (0, 0), (3, 0)).unwrap_err(),
            PlanError::NoPath(NoPathReason::Unreachable)
        );
        assert_eq!(
            planner.plan(&grid, (2, 0), (0, 0)).unwrap_err(),
            PlanError::NoPath(NoPathReason::StartBlocked)
        );
        assert_eq!(
            planner.plan(&grid, (0, 0), (2, 1)).unwrap_err(),
            PlanError::NoPath(NoPathReason::GoalBlocked)
        );
        assert!(matches!(
            planner.plan(&grid, (4, 0), (0, 0)).unwrap_err(),
            PlanError::OutOfGrid {
                which: Endpoint::Start,
                x: 4,
                ..
            }
        ));
        assert!(matches!(
            planner.plan(&grid, (0, 0), (0, 3)).unwrap_err(),
            PlanError::OutOfGrid {
                which: Endpoint::Goal,
                y: 3,
                ..
            }
        ));
    }

    #[test]
    fn matches_brute_force_dijkstra_on_random_grids() {
        let mut planner = GridAstar::new();
        for seed in 0..60u64 {
            let mut rng = SplitMix64(seed);
            let (w, h) = (3 + rng.below(14), 3 + rng.below(14));
            let density = 0.1 + 0.3 * rng.next_f64();
            let grid = random_grid(&mut rng, w, h, density);
            for _ in 0..8 {
                let start = (rng.below(w), rng.below(h));
                let goal = (rng.below(w), rng.below(h));
                let expected = dijkstra_length(&grid, start, goal);
                match planner.plan(&grid, start, goal) {
                    Ok((path, stats)) => {
                        let d = expected.expect("A* found a path Dijkstra did not");
                        assert!(
                            (stats.length - d).abs() < 1e-9,
                            "seed {seed}: {} vs {d}",
                            stats.length
                        );
                        assert!(
                            (check_path(&grid, &path, start, goal) - d).abs() < 1e-9,
                            "seed {seed}"
                        );
                    }
                    Err(err) => assert!(
                        expected.is_none(),
                        "seed {seed}: {err} but Dijkstra found {expected:?}"
                    ),
                }
            }
        }
    }
}
