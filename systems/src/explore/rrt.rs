//! RRT-grown frontier detection (Umari and Mukhopadhyay 2017, "Autonomous robotic exploration
//! based on multiple rapidly-exploring randomized trees"): a tree grows from the robots over
//! the known free space towards random points of the map; an edge that runs into unknown space
//! marks a frontier point where it leaves the free space. The points are pruned once their
//! surroundings are known, and clustered into targets for the same assignment as the grid
//! frontiers.
//!
//! The random points come from the run's seeded stream, and the tree grows a fixed number of
//! steps per goal round, so detection is deterministic.

use rove_engine::grid::{GridGeometry, Occupancy, OccupancyGrid};
use rove_engine::math::{Real, Vec2};
use rove_engine::rng::RngStream;

/// What an edge of the tree ran into.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Edge {
    /// All free: the new node.
    Free(Vec2),
    /// Unknown space: the last free point before it.
    Unknown(Vec2),
    /// An occupied cell, or the edge of the map.
    Blocked,
}

/// The tree and the frontier points it found.
#[derive(Clone, Debug)]
pub struct RrtFrontiers {
    rng: RngStream,
    nodes: Vec<Vec2>,
    points: Vec<Vec2>,
    /// Most nodes kept; the tree restarts from the robots when it grows past this.
    pub max_nodes: usize,
}

impl RrtFrontiers {
    /// An empty tree drawing from `seed`.
    pub fn new(seed: u64) -> Self {
        Self {
            rng: RngStream::from_seed(seed ^ 0x5252_5446_524f_4e54),
            nodes: Vec::new(),
            points: Vec::new(),
            max_nodes: 4000,
        }
    }

    /// The frontier points found so far and still at the edge of the known space.
    pub fn points(&self) -> &[Vec2] {
        &self.points
    }

    /// Grows the tree `iterations` steps of `step_m` over `grid` (roots: the robots' positions
    /// `roots`, added when the tree is empty or restarted), then drops the points whose
    /// surroundings are now known.
    pub fn grow(&mut self, grid: &OccupancyGrid, roots: &[Vec2], iterations: u32, step_m: Real) {
        let g = grid.geometry;
        if self.nodes.len() > self.max_nodes {
            self.nodes.clear();
        }
        for r in roots {
            if is_free(grid, *r) && !self.nodes.iter().any(|n| (*n - *r).length() < 0.5 * step_m) {
                self.nodes.push(*r);
            }
        }
        if self.nodes.is_empty() {
            return;
        }
        let size = Vec2::new(g.width as Real, g.height as Real) * g.cell_m;
        for _ in 0..iterations {
            let sample = g.origin_m
                + Vec2::new(
                    self.rng.uniform() as Real * size.x,
                    self.rng.uniform() as Real * size.y,
                );
            let nearest = self
                .nodes
                .iter()
                .copied()
                .min_by(|a, b| {
                    (*a - sample)
                        .length_squared()
                        .total_cmp(&(*b - sample).length_squared())
                })
                .expect("the tree has a node");
            let d = sample - nearest;
            let len = d.length();
            if len < 1e-3 {
                continue;
            }
            let to = nearest + d * (step_m.min(len) / len);
            match walk(grid, &g, nearest, to) {
                Edge::Free(p) => self.nodes.push(p),
                Edge::Unknown(p) => {
                    if !self.points.iter().any(|q| (*q - p).length() < g.cell_m) {
                        self.points.push(p);
                    }
                }
                Edge::Blocked => {}
            }
        }
        self.points.retain(|p| next_to_unknown(grid, *p));
    }

    /// The points clustered greedily: a point farther than `radius_m` from every kept one is
    /// kept (in the order found).
    pub fn targets(&self, radius_m: Real) -> Vec<Vec2> {
        let mut kept: Vec<Vec2> = Vec::new();
        for p in &self.points {
            if kept.iter().all(|k| (*k - *p).length() > radius_m) {
                kept.push(*p);
            }
        }
        kept
    }
}

fn cell(grid: &OccupancyGrid, p: Vec2) -> Option<Occupancy> {
    let (x, y) = grid.geometry.cell_of(p)?;
    Some(grid.cells[grid.geometry.index(x, y)])
}

fn is_free(grid: &OccupancyGrid, p: Vec2) -> bool {
    cell(grid, p) == Some(Occupancy::Free)
}

/// True when a cell within one cell of `p` is unknown (or beyond the grid).
fn next_to_unknown(grid: &OccupancyGrid, p: Vec2) -> bool {
    let c = grid.geometry.cell_m;
    (-1..=1).any(|dy| {
        (-1..=1).any(|dx| {
            let q = p + Vec2::new(dx as Real, dy as Real) * c;
            matches!(cell(grid, q), None | Some(Occupancy::Unknown))
        })
    }) && is_free(grid, p)
}

/// Walks from `from` to `to` in half-cell steps.
fn walk(grid: &OccupancyGrid, g: &GridGeometry, from: Vec2, to: Vec2) -> Edge {
    let d = to - from;
    let n = (d.length() / (0.5 * g.cell_m)).ceil().max(1.0) as u32;
    let mut last_free = from;
    for i in 1..=n {
        let p = from + d * (i as Real / n as Real);
        match cell(grid, p) {
            Some(Occupancy::Free) => last_free = p,
            Some(Occupancy::Unknown) => return Edge::Unknown(last_free),
            Some(Occupancy::Occupied) | None => return Edge::Blocked,
        }
    }
    Edge::Free(to)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_tree_finds_the_openings_of_a_room_and_nothing_inside_it() {
        // A 10 x 10 m room at 0.1 m, known free inside walls, with two gaps to unknown space:
        // on the east wall around y = 5 and on the north wall around x = 2.
        let g = GridGeometry::new(Vec2::ZERO, 0.1, 140, 140);
        let mut grid = OccupancyGrid::filled(g, Occupancy::Unknown);
        for y in 0..=100 {
            for x in 0..=100 {
                let wall = x == 0 || y == 0 || x == 100 || y == 100;
                let gap =
                    (x == 100 && (45..55).contains(&y)) || (y == 100 && (15..25).contains(&x));
                let v = if wall && !gap {
                    Occupancy::Occupied
                } else if wall {
                    Occupancy::Unknown
                } else {
                    Occupancy::Free
                };
                grid.set(x, y, v);
            }
        }
        let mut rrt = RrtFrontiers::new(7);
        for _ in 0..10 {
            rrt.grow(&grid, &[Vec2::new(5.0, 5.0)], 400, 0.5);
        }
        let targets = rrt.targets(1.0);
        assert!(!targets.is_empty());
        for t in &targets {
            let east = (t.x - 9.95).abs() < 0.3 && (4.4..5.6).contains(&t.y);
            let north = (t.y - 9.95).abs() < 0.3 && (1.4..2.6).contains(&t.x);
            assert!(east || north, "a frontier point away from the gaps: {t:?}");
        }
        let near = |x: Real, y: Real| {
            targets
                .iter()
                .any(|t| (*t - Vec2::new(x, y)).length() < 0.8)
        };
        assert!(near(9.95, 5.0) && near(2.0, 9.95), "{targets:?}");
        // Same seed, same tree.
        let mut again = RrtFrontiers::new(7);
        for _ in 0..10 {
            again.grow(&grid, &[Vec2::new(5.0, 5.0)], 400, 0.5);
        }
        assert_eq!(again.points(), rrt.points());
        // Once the gaps are known (closed), the points are dropped.
        for y in 45..55 {
            grid.set(100, y, Occupancy::Occupied);
        }
        for x in 15..25 {
            grid.set(x, 100, Occupancy::Occupied);
        }
        rrt.grow(&grid, &[Vec2::new(5.0, 5.0)], 10, 0.5);
        assert!(rrt.points().is_empty(), "{:?}", rrt.points());
    }
}
