//! Jump Point Search for 8-connected grids without corner cutting (Harabor & Grastien's variant
//! used from "Improving Jump Point Search", ICAPS 2014): optimal with unit / sqrt(2) costs.
//!
//! Rules under "a diagonal step needs both side cells free":
//! - Diagonal moves have no forced neighbours: the cells behind their sides are free by the
//!   movement rule. A node reached diagonally `(dx, dy)` continues in `(dx, dy)`, `(dx, 0)` and
//!   `(0, dy)`.
//! - A straight move `(dx, 0)` reaching `(x, y)` has a forced neighbour on side `s` when the side
//!   cell `(x, y + s)` is free but the cell behind it, `(x - dx, y + s)`, is blocked: the side cell
//!   cannot be reached diagonally from behind, so the node is a jump point and continues in
//!   `(0, s)` and `(dx, s)` besides `(dx, 0)`. Vertical moves mirror this.
//! - A diagonal jump stops at a cell from which one of its two straight components reaches a jump
//!   point (or the goal).
//!
//! Straight jumps scan 64 cells per step on bit-packed rows and (transposed) columns: with `c` the
//! free bits of the row, `u`/`d` those of the rows above/below and `u'`/`d'` the same shifted by
//! one cell backwards, a forced cell is a set bit of `(u & !u') | (d & !d')`, a stop a clear bit of
//! `c`; `trailing_zeros` finds the first of each.

use super::grid::{BitLines, Cell, SearchGrid};
use super::nodes::{NO_PARENT, NodeTable, OpenList};
use super::search::{check_query, octile, reconstruct};
use super::{GridPlanner, NoPathReason, PlanError, SQRT_2, SearchStats};

/// "No goal on this line".
const NONE: usize = usize::MAX;

/// Optimal Jump Point Search (no corner cutting) with reusable buffers; see the module docs.
#[derive(Clone, Debug, Default)]
pub struct JumpPointSearch {
    nodes: NodeTable,
    open: OpenList,
}

impl JumpPointSearch {
    /// A planner with empty buffers (they grow on the first query).
    pub fn new() -> Self {
        Self::default()
    }
}

/// Jumps along one line (a row of `rows` or a column of `cols`) from the free cell `pos`,
/// forwards (increasing index) or backwards. Returns the first jump point or `goal_pos` (when it
/// is on the line, else [`NONE`]), or `None` at a blocked cell.
#[inline(always)]
fn jump_line(
    lines: &BitLines,
    line: usize,
    pos: usize,
    forward: bool,
    goal_pos: usize,
) -> Option<usize> {
    if forward {
        let mut first = pos + 1;
        loop {
            let c = lines.window(line, first + 64);
            let u = lines.window(line + 1, first + 64);
            let u_behind = lines.window(line + 1, first + 63);
            let d = lines.window(line - 1, first + 64);
            let d_behind = lines.window(line - 1, first + 63);
            let forced = (u & !u_behind) | (d & !d_behind);
            let stop = (!c).trailing_zeros();
            let jump = forced.trailing_zeros();
            if goal_pos != NONE && goal_pos >= first && goal_pos - first < 64 {
                let k = (goal_pos - first) as u32;
                if k < stop && k <= jump {
                    return Some(goal_pos);
                }
            }
            if jump < stop {
                return Some(first + jump as usize);
            }
            if stop < 64 {
                return None;
            }
            first += 64;
        }
    } else {
        // The window covers cells end - 64 .. end - 1; bit 63 is the cell next to the start.
        let mut end = pos;
        loop {
            let c = lines.window(line, end);
            let u = lines.window(line + 1, end);
            let u_behind = lines.window(line + 1, end + 1);
            let d = lines.window(line - 1, end);
            let d_behind = lines.window(line - 1, end + 1);
            let forced = (u & !u_behind) | (d & !d_behind);
            let stop = (!c).leading_zeros();
            let jump = forced.leading_zeros();
            if goal_pos != NONE && goal_pos < end && end - 1 - goal_pos < 64 {
                let k = (end - 1 - goal_pos) as u32;
                if k < stop && k <= jump {
                    return Some(goal_pos);
                }
            }
            if jump < stop {
                return Some(end - 1 - jump as usize);
            }
            if stop < 64 {
                return None;
            }
            // The padded border (cell 0) is blocked, so `end` stays above 64 here.
            end -= 64;
        }
    }
}

/// One search's fixed context.
struct Query<'a> {
    grid: &'a SearchGrid,
    free: &'a [u8],
    stride: usize,
    goal_x: usize,
    goal_y: usize,
    goal_node: usize,
}

impl Query<'_> {
    #[inline(always)]
    fn goal_on_row(&self, y: usize) -> usize {
        if y == self.goal_y { self.goal_x } else { NONE }
    }

    #[inline(always)]
    fn goal_on_col(&self, x: usize) -> usize {
        if x == self.goal_x { self.goal_y } else { NONE }
    }

    /// Horizontal jump from padded `(x, y)`; returns the jump point's x.
    #[inline(always)]
    fn jump_x(&self, x: usize, y: usize, dx: isize) -> Option<usize> {
        jump_line(&self.grid.rows, y, x, dx > 0, self.goal_on_row(y))
    }

    /// Vertical jump from padded `(x, y)`; returns the jump point's y.
    #[inline(always)]
    fn jump_y(&self, x: usize, y: usize, dy: isize) -> Option<usize> {
        jump_line(&self.grid.cols, x, y, dy > 0, self.goal_on_col(x))
    }

    /// Diagonal jump from padded `(x, y)`; returns the jump point.
    #[inline]
    fn jump_diagonal(
        &self,
        mut x: usize,
        mut y: usize,
        dx: isize,
        dy: isize,
    ) -> Option<(usize, usize)> {
        let step_x = dx;
        let step_y = dy * self.stride as isize;
        let mut node = y * self.stride + x;
        loop {
            if self.free[node.wrapping_add_signed(step_x)] == 0
                || self.free[node.wrapping_add_signed(step_y)] == 0
                || self.free[node.wrapping_add_signed(step_x + step_y)] == 0
            {
                return None;
            }
            node = node.wrapping_add_signed(step_x + step_y);
            x = x.wrapping_add_signed(dx);
            y = y.wrapping_add_signed(dy);
            if node == self.goal_node
                || self.jump_x(x, y, dx).is_some()
                || self.jump_y(x, y, dy).is_some()
            {
                return Some((x, y));
            }
        }
    }

    #[inline(always)]
    fn is_free(&self, x: usize, y: usize) -> bool {
        self.free[y * self.stride + x] != 0
    }
}

impl JumpPointSearch {
    #[inline(always)]
    fn relax(
        &mut self,
        q: &Query<'_>,
        from: (usize, usize),
        to: (usize, usize),
        g_from: f64,
        parent: u32,
    ) {
        let dx = from.0.abs_diff(to.0);
        let dy = from.1.abs_diff(to.1);
        // Segments between jump points are straight or exactly diagonal.
        let step = if dx == 0 || dy == 0 {
            (dx + dy) as f64
        } else {
            dx as f64 * SQRT_2
        };
        let g = g_from + step;
        let node = (to.1 * q.stride + to.0) as u32;
        if g < self.nodes.g(node) {
            self.nodes.set(node, g, parent);
            self.open
                .push(g + octile(to.0, to.1, q.goal_x, q.goal_y), g, node);
        }
    }

    #[inline(always)]
    fn explore_straight_x(
        &mut self,
        q: &Query<'_>,
        at: (usize, usize),
        dx: isize,
        g: f64,
        parent: u32,
    ) {
        if let Some(x) = q.jump_x(at.0, at.1, dx) {
            self.relax(q, at, (x, at.1), g, parent);
        }
    }

    #[inline(always)]
    fn explore_straight_y(
        &mut self,
        q: &Query<'_>,
        at: (usize, usize),
        dy: isize,
        g: f64,
        parent: u32,
    ) {
        if let Some(y) = q.jump_y(at.0, at.1, dy) {
            self.relax(q, at, (at.0, y), g, parent);
        }
    }

    #[inline(always)]
    fn explore_diagonal(
        &mut self,
        q: &Query<'_>,
        at: (usize, usize),
        dx: isize,
        dy: isize,
        g: f64,
        parent: u32,
    ) {
        if let Some(to) = q.jump_diagonal(at.0, at.1, dx, dy) {
            self.relax(q, at, to, g, parent);
        }
    }
}

impl GridPlanner for JumpPointSearch {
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
        let q = Query {
            grid,
            free: grid.free_flags(),
            stride,
            goal_x: goal_node as usize % stride,
            goal_y: goal_node as usize / stride,
            goal_node: goal_node as usize,
        };
        self.nodes.begin(grid.node_count());
        self.open.clear();
        self.nodes.set(start_node, 0.0, NO_PARENT);
        let s = start_node as usize;
        self.open.push(
            octile(s % stride, s / stride, q.goal_x, q.goal_y),
            0.0,
            start_node,
        );
        let mut expanded = 0u32;
        while let Some(entry) = self.open.pop_current(&self.nodes) {
            if entry.node == goal_node {
                reconstruct(grid, &self.nodes, goal_node, path);
                return Ok(SearchStats {
                    length: entry.g,
                    expanded,
                });
            }
            expanded += 1;
            let node = entry.node as usize;
            let at = (node % stride, node / stride);
            let (g, me) = (entry.g, entry.node);
            let parent = self.nodes.parent(me);
            if parent == NO_PARENT {
                for d in [-1, 1] {
                    self.explore_straight_x(&q, at, d, g, me);
                    self.explore_straight_y(&q, at, d, g, me);
                }
                for dy in [-1, 1] {
                    for dx in [-1, 1] {
                        self.explore_diagonal(&q, at, dx, dy, g, me);
                    }
                }
                continue;
            }
            let p = parent as usize;
            let dx = (at.0 as isize - (p % stride) as isize).signum();
            let dy = (at.1 as isize - (p / stride) as isize).signum();
            match (dx, dy) {
                (0, _) => {
                    self.explore_straight_y(&q, at, dy, g, me);
                    for s in [-1isize, 1] {
                        let side_x = at.0.wrapping_add_signed(s);
                        if q.is_free(side_x, at.1)
                            && !q.is_free(side_x, at.1.wrapping_add_signed(-dy))
                        {
                            self.explore_straight_x(&q, at, s, g, me);
                            self.explore_diagonal(&q, at, s, dy, g, me);
                        }
                    }
                }
                (_, 0) => {
                    self.explore_straight_x(&q, at, dx, g, me);
                    for s in [-1isize, 1] {
                        let side_y = at.1.wrapping_add_signed(s);
                        if q.is_free(at.0, side_y)
                            && !q.is_free(at.0.wrapping_add_signed(-dx), side_y)
                        {
                            self.explore_straight_y(&q, at, s, g, me);
                            self.explore_diagonal(&q, at, dx, s, g, me);
                        }
                    }
                }
                _ => {
                    self.explore_straight_x(&q, at, dx, g, me);
                    self.explore_straight_y(&q, at, dy, g, me);
                    self.explore_diagonal(&q, at, dx, dy, g, me);
                }
            }
        }
        Err(PlanError::NoPath(NoPathReason::Unreachable))
    }

    fn name(&self) -> &'static str {
        "jps"
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_support::*;
    use super::super::{Endpoint, GridAstar};
    use super::*;

    #[test]
    fn matches_brute_force_dijkstra_on_random_grids() {
        let mut jps = JumpPointSearch::new();
        let mut path = Vec::new();
        for seed in 0..300u64 {
            let mut rng = SplitMix64(seed ^ 0xA5A5);
            // Wide grids exercise the multi-word bit scans.
            let w = if seed % 5 == 0 {
                60 + rng.below(150)
            } else {
                2 + rng.below(20)
            };
            let h = 2 + rng.below(20);
            let density = 0.05 + 0.4 * rng.next_f64();
            let grid = random_grid(&mut rng, w, h, density);
            for _ in 0..6 {
                let start = (rng.below(w), rng.below(h));
                let goal = (rng.below(w), rng.below(h));
                let expected = dijkstra_length(&grid, start, goal);
                match jps.plan_into(&grid, start, goal, &mut path) {
                    Ok(stats) => {
                        let d = expected.unwrap_or_else(|| {
                            panic!("seed {seed}: JPS found a path Dijkstra did not")
                        });
                        assert!(
                            (stats.length - d).abs() < 1e-9,
                            "seed {seed} {start:?}->{goal:?}: {} vs {d}",
                            stats.length
                        );
                        let walked = check_path(&grid, &path, start, goal);
                        assert!(
                            (walked - d).abs() < 1e-9,
                            "seed {seed}: walked {walked} vs {d}"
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

    #[test]
    fn agrees_with_astar_on_large_random_grids() {
        let mut jps = JumpPointSearch::new();
        let mut astar = GridAstar::new();
        for seed in 0..12u64 {
            let mut rng = SplitMix64(1000 + seed);
            let (w, h) = (150 + rng.below(200), 100 + rng.below(200));
            let density = 0.05 + 0.3 * rng.next_f64();
            let grid = random_grid(&mut rng, w, h, density);
            for _ in 0..20 {
                let start = (rng.below(w), rng.below(h));
                let goal = (rng.below(w), rng.below(h));
                let a = astar.plan(&grid, start, goal).map(|(_, s)| s.length);
                let j = jps.plan(&grid, start, goal).map(|(p, s)| {
                    let walked = check_path(&grid, &p, start, goal);
                    assert!((walked - s.length).abs() < 1e-9);
                    s.length
                });
                match (a, j) {
                    (Ok(a), Ok(j)) => {
                        assert!((a - j).abs() < 1e-9, "seed {seed}: astar {a} jps {j}")
                    }
                    (Err(a), Err(j)) => assert_eq!(a, j),
                    other => panic!("seed {seed}: disagree {other:?}"),
                }
            }
        }
    }

    #[test]
    fn corner_cutting_and_forced_neighbours() {
        // Going around the end of a wall needs the forced neighbour below the wall's end.
        let grid = ascii_grid(&["..........", "#######...", ".........."]);
        let (path, stats) = JumpPointSearch::new()
            .plan(&grid, (0, 0), (0, 2))
            .expect("around the wall");
        assert!((check_path(&grid, &path, (0, 0), (0, 2)) - stats.length).abs() < 1e-9);
        assert_eq!(Some(stats.length), dijkstra_length(&grid, (0, 0), (0, 2)));
        let grid = ascii_grid(&[".#", "#."]);
        assert_eq!(
            JumpPointSearch::new()
                .plan(&grid, (0, 0), (1, 1))
                .unwrap_err(),
            PlanError::NoPath(NoPathReason::Unreachable),
            "no squeezing between diagonal obstacles"
        );
    }

    #[test]
    fn typed_errors() {
        let grid = ascii_grid(&["..#", "..#"]);
        let mut jps = JumpPointSearch::new();
        assert_eq!(
            jps.plan(&grid, (2, 0), (0, 0)).unwrap_err(),
            PlanError::NoPath(NoPathReason::StartBlocked)
        );
        assert_eq!(
            jps.plan(&grid, (0, 0), (2, 1)).unwrap_err(),
            PlanError::NoPath(NoPathReason::GoalBlocked)
        );
        assert!(matches!(
            jps.plan(&grid, (0, 9), (0, 0)),
            Err(PlanError::OutOfGrid {
                which: Endpoint::Start,
                ..
            })
        ));
        let (path, stats) = jps.plan(&grid, (1, 1), (1, 1)).expect("start == goal");
        assert_eq!((path, stats.length), (vec![(1, 1)], 0.0));
    }
}
