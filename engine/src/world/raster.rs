//! Rasterising: the static world's walls into an occupancy grid, the reachable free space of a
//! grid, and a grid's free-space boundary back into wall segments.

use super::geometry::{Segment, StaticWorld};
use crate::grid::{GridGeometry, Occupancy, OccupancyGrid};
use crate::math::{Real, Vec2};

/// Converts the boundary between free and non-free cells of a grid into wall segments, merging
/// collinear runs of cell edges. Cells that are not `Free` (occupied or unknown) are solid.
pub fn grid_boundary_segments(grid: &OccupancyGrid) -> Vec<Segment> {
    let g = grid.geometry;
    let solid = |x: i64, y: i64| -> bool {
        !g.contains(x, y) || grid.cells[g.index(x as u32, y as u32)] != Occupancy::Free
    };
    let corner = |x: i64, y: i64| g.origin_m + Vec2::new(x as Real, y as Real) * g.cell_m;
    let mut segments = Vec::new();
    // Horizontal edges: the edge at height y between rows y-1 and y.
    for y in 0..=g.height as i64 {
        let mut run_start: Option<(i64, bool)> = None;
        for x in 0..=g.width as i64 {
            let edge = if x < g.width as i64 {
                let below = solid(x, y - 1);
                let above = solid(x, y);
                if below != above { Some(below) } else { None }
            } else {
                None
            };
            match (run_start, edge) {
                (Some((_, side)), Some(s)) if s == side => {}
                (Some((x0, _)), _) => {
                    segments.push(Segment::new(corner(x0, y), corner(x, y)));
                    run_start = edge.map(|s| (x, s));
                }
                (None, Some(s)) => run_start = Some((x, s)),
                (None, None) => {}
            }
        }
    }
    // Vertical edges: the edge at x between columns x-1 and x.
    for x in 0..=g.width as i64 {
        let mut run_start: Option<(i64, bool)> = None;
        for y in 0..=g.height as i64 {
            let edge = if y < g.height as i64 {
                let left = solid(x - 1, y);
                let right = solid(x, y);
                if left != right { Some(left) } else { None }
            } else {
                None
            };
            match (run_start, edge) {
                (Some((_, side)), Some(s)) if s == side => {}
                (Some((y0, _)), _) => {
                    segments.push(Segment::new(corner(x, y0), corner(x, y)));
                    run_start = edge.map(|s| (y, s));
                }
                (None, Some(s)) => run_start = Some((y, s)),
                (None, None) => {}
            }
        }
    }
    segments
}

/// Boundary segments joined into chains and simplified (Douglas-Peucker) so that no point of
/// the simplified boundary is farther than `tolerance_m` from the original one: a pixel
/// staircase along a slanted wall becomes a few slanted segments. Chains break where more or
/// fewer than two segments meet (a pixel touching another at a corner), so those points and
/// every closed loop's topology are kept; a tolerance of zero returns the segments unchanged.
pub fn simplify_boundary(segments: &[Segment], tolerance_m: Real) -> Vec<Segment> {
    // (`tolerance_m > 0.0` is false for NaN too.)
    if tolerance_m.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) || segments.is_empty() {
        return segments.to_vec();
    }
    let key = |p: Vec2| (p.x.to_bits(), p.y.to_bits());
    let mut at: std::collections::HashMap<(u32, u32), Vec<usize>> =
        std::collections::HashMap::new();
    for (i, s) in segments.iter().enumerate() {
        at.entry(key(s.a)).or_default().push(i);
        at.entry(key(s.b)).or_default().push(i);
    }
    let mut used = vec![false; segments.len()];
    let mut out = Vec::new();
    // Walks the chain from `start` along segment `first`, marking what it uses.
    let walk = |start: Vec2, first: usize, used: &mut Vec<bool>| -> Vec<Vec2> {
        let mut points = vec![start];
        let (mut here, mut seg) = (start, first);
        loop {
            used[seg] = true;
            let s = &segments[seg];
            let next = if key(s.a) == key(here) { s.b } else { s.a };
            points.push(next);
            let around = &at[&key(next)];
            if around.len() != 2 || key(next) == key(start) {
                break;
            }
            match around.iter().find(|&&j| !used[j]) {
                Some(&j) => (here, seg) = (next, j),
                None => break,
            }
        }
        points
    };
    let mut chains = Vec::new();
    // Open chains first, from their ends (vertices where other than two segments meet)...
    let mut ends: Vec<&(u32, u32)> = at.keys().filter(|k| at[*k].len() != 2).collect();
    ends.sort_unstable();
    for end in ends {
        for &i in &at[end] {
            if !used[i] {
                let s = &segments[i];
                let start = if key(s.a) == *end { s.a } else { s.b };
                chains.push(walk(start, i, &mut used));
            }
        }
    }
    // ...then closed loops, from their first segment.
    for i in 0..segments.len() {
        if !used[i] {
            chains.push(walk(segments[i].a, i, &mut used));
        }
    }
    for chain in chains {
        let closed = chain.len() > 2 && key(chain[0]) == key(chain[chain.len() - 1]);
        let kept = if closed {
            // A loop: split at the point farthest from its start, simplify both halves.
            let far = (1..chain.len() - 1)
                .max_by(|&a, &b| {
                    (chain[a] - chain[0])
                        .length_squared()
                        .total_cmp(&(chain[b] - chain[0]).length_squared())
                })
                .unwrap_or(1);
            let mut first = douglas_peucker(&chain[..=far], tolerance_m);
            let second = douglas_peucker(&chain[far..], tolerance_m);
            first.extend_from_slice(&second[1..]);
            first
        } else {
            douglas_peucker(&chain, tolerance_m)
        };
        out.extend(kept.windows(2).map(|w| Segment::new(w[0], w[1])));
    }
    out
}

/// The points of `points` that Douglas-Peucker keeps with `tolerance_m` (the ends always).
fn douglas_peucker(points: &[Vec2], tolerance_m: Real) -> Vec<Vec2> {
    let mut keep = vec![false; points.len()];
    keep[0] = true;
    keep[points.len() - 1] = true;
    let mut stack = vec![(0, points.len() - 1)];
    while let Some((lo, hi)) = stack.pop() {
        if hi <= lo + 1 {
            continue;
        }
        let chord = Segment::new(points[lo], points[hi]);
        let (far, dist) = (lo + 1..hi)
            .map(|i| (i, chord.distance_to(points[i])))
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .expect("a point between");
        if dist > tolerance_m {
            keep[far] = true;
            stack.push((lo, far));
            stack.push((far, hi));
        }
    }
    points
        .iter()
        .zip(keep)
        .filter_map(|(p, k)| k.then_some(*p))
        .collect()
}

impl StaticWorld {
    /// Rasterises the walls into a grid of `cell_m` covering the bounds plus a margin: cells a
    /// wall passes through are occupied, the others free. (Reachability is the caller's business:
    /// see [`reachable_free`].)
    pub fn rasterize(&self, cell_m: Real, margin_m: Real) -> OccupancyGrid {
        let origin = (self.min_m - Vec2::splat(margin_m)) / cell_m;
        let origin_m = origin.floor() * cell_m;
        let size = ((self.max_m + Vec2::splat(margin_m) - origin_m) / cell_m).ceil();
        let geometry = GridGeometry::new(
            origin_m,
            cell_m,
            size.x.max(1.0) as u32,
            size.y.max(1.0) as u32,
        );
        let mut grid = OccupancyGrid::filled(geometry, Occupancy::Free);
        for s in &self.segments {
            mark_segment(&mut grid, s);
        }
        grid
    }
}

/// Marks every cell a segment passes through as occupied (a supercover walk).
fn mark_segment(grid: &mut OccupancyGrid, s: &Segment) {
    let g = grid.geometry;
    let pa = g.world_to_grid(s.a);
    let pb = g.world_to_grid(s.b);
    let len = (pb - pa).length();
    let steps = (len * 4.0).ceil().max(1.0) as usize;
    for k in 0..=steps {
        let p = pa + (pb - pa) * (k as Real / steps as Real);
        let (x, y) = (p.x.floor() as i64, p.y.floor() as i64);
        grid.set(x, y, Occupancy::Occupied);
        // A point on a cell boundary belongs to both sides: mark the neighbour too so that a
        // wall exactly on a grid line still separates the rooms.
        if (p.x - p.x.round()).abs() < 1e-4 {
            grid.set(p.x.round() as i64 - 1, y, Occupancy::Occupied);
        }
        if (p.y - p.y.round()).abs() < 1e-4 {
            grid.set(x, p.y.round() as i64 - 1, Occupancy::Occupied);
        }
    }
}

/// The free cells reachable (4-connected, through free cells) from any of `seeds_in_world`;
/// every other cell becomes `Occupied` (solid or unreachable) or stays as it was if occupied.
/// Returns the grid of reachable free space and the number of reachable free cells.
pub fn reachable_free(grid: &OccupancyGrid, seeds_in_world: &[Vec2]) -> (OccupancyGrid, usize) {
    let g = grid.geometry;
    let mut reached = vec![false; g.len()];
    let mut stack = Vec::new();
    for seed in seeds_in_world {
        if let Some((x, y)) = g.cell_of(*seed) {
            let i = g.index(x, y);
            if grid.cells[i] == Occupancy::Free && !reached[i] {
                reached[i] = true;
                stack.push(i);
            }
        }
    }
    let w = g.width as usize;
    while let Some(i) = stack.pop() {
        let (x, y) = (i % w, i / w);
        let mut visit = |j: usize| {
            if !reached[j] && grid.cells[j] == Occupancy::Free {
                reached[j] = true;
                stack.push(j);
            }
        };
        if x > 0 {
            visit(i - 1);
        }
        if x + 1 < w {
            visit(i + 1);
        }
        if y > 0 {
            visit(i - w);
        }
        if y + 1 < g.height as usize {
            visit(i + w);
        }
    }
    let mut out = OccupancyGrid::filled(g, Occupancy::Occupied);
    let mut count = 0;
    for (i, r) in reached.iter().enumerate() {
        if *r {
            out.cells[i] = Occupancy::Free;
            count += 1;
        }
    }
    (out, count)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Pose2;
    use crate::world::fixtures::square_room;
    use crate::world::{BeamPattern, Occluders, ScanScratch, cast_scan};

    #[test]
    fn collision_and_rasterization() {
        let world = square_room(2.0);
        let half = Vec2::new(0.4935, 0.285);
        assert!(!world.collides_rectangle(&Pose2::IDENTITY, half));
        assert!(
            world.collides_rectangle(&Pose2::new(1.7, 0.0, 0.0), half),
            "touches the east wall"
        );
        let grid = world.rasterize(0.1, 0.2);
        let (free, count) = reachable_free(&grid, &[Vec2::ZERO]);
        // Interior 4x4 m at 0.1 m minus the wall cells: about 38x38 cells.
        assert!((1300..=1600).contains(&count), "reachable cells {count}");
        assert_eq!(
            free.at_world(Vec2::new(2.1, 0.0)),
            Occupancy::Occupied,
            "outside is not reachable"
        );
    }

    #[test]
    fn a_simplified_staircase_stays_within_tolerance_and_keeps_its_corners() {
        // A free diagonal band (a staircase on both sides) plus a free cell touching another
        // only at a corner, in 0.1 m cells.
        let geometry = GridGeometry::new(Vec2::ZERO, 0.1, 40, 40);
        let mut grid = OccupancyGrid::filled(geometry, Occupancy::Occupied);
        for i in 2..38 {
            for w in 0..4 {
                grid.set(i, i + w - 2, Occupancy::Free);
            }
        }
        grid.set(1, 38, Occupancy::Free);
        grid.set(2, 37, Occupancy::Free);
        let exact = grid_boundary_segments(&grid);
        let simple = simplify_boundary(&exact, 0.08);
        assert!(
            simple.len() * 4 < exact.len(),
            "{} -> {}",
            exact.len(),
            simple.len()
        );
        assert_eq!(
            simplify_boundary(&exact, 0.0),
            exact,
            "zero tolerance changes nothing"
        );
        // Every original corner lies within the tolerance of the simplified outline, and every
        // simplified end point is an original corner.
        let near = |p: Vec2, set: &[Segment]| {
            set.iter()
                .map(|s| s.distance_to(p))
                .fold(Real::MAX, Real::min)
        };
        for s in &exact {
            assert!(near(s.a, &simple) <= 0.08 + 1e-5 && near(s.b, &simple) <= 0.08 + 1e-5);
        }
        for s in &simple {
            assert!(exact.iter().any(|e| e.a == s.a || e.b == s.a), "{s:?}");
        }
        // The touching corner (where four segments meet) is kept as an end point.
        let corner = Vec2::new(0.2, 3.8);
        assert_eq!(
            simple
                .iter()
                .filter(|s| s.a == corner || s.b == corner)
                .count(),
            4
        );
        // The outline still encloses the same free space.
        let world = StaticWorld::new(simple);
        let raster = world.rasterize(0.1, 0.2);
        let (_, inside) = reachable_free(&raster, &[Vec2::new(2.05, 2.05)]);
        assert!(
            inside > 50 && inside < 200,
            "{inside} cells inside the band"
        );
    }

    #[test]
    fn grid_boundaries_enclose_free_cells() {
        let geometry = GridGeometry::new(Vec2::ZERO, 1.0, 4, 3);
        let mut grid = OccupancyGrid::filled(geometry, Occupancy::Occupied);
        grid.set(1, 1, Occupancy::Free);
        grid.set(2, 1, Occupancy::Free);
        let segs = grid_boundary_segments(&grid);
        // A 2x1 free block: top and bottom runs merged, two side edges.
        assert_eq!(segs.len(), 4, "{segs:?}");
        let world = StaticWorld::new(segs);
        let pattern = BeamPattern::new(0.0, 0.0, 1);
        let mut ranges = Vec::new();
        cast_scan(
            Occluders::walls(&world),
            &Pose2::new(1.5, 1.5, 0.0),
            &pattern,
            10.0,
            &mut ScanScratch::default(),
            &mut ranges,
        );
        assert!((ranges[0] - 1.5).abs() < 1e-5, "{ranges:?}");
    }
}
