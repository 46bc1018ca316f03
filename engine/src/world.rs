//! Static world geometry, built once from the scene: wall segments for ray casting (an exact
//! per-scan angular sweep into a 1D depth buffer, which culls hidden blocks and bins of the
//! wall index and hidden cells of robots whole, nearest first) and a parry2d polyline with its
//! BVH for collision queries, plus the ground-truth occupancy grid rasterised from the same
//! segments.

use crate::grid::{GridGeometry, Occupancy, OccupancyGrid};
use crate::math::{Pose2, Real, Vec2};
use parry2d::query::{Ray, RayCast};
use parry2d::shape::{Cuboid, Polyline};

/// A wall segment from `a` to `b`, world metres. Walls are two-sided.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment {
    /// First end point.
    pub a: Vec2,
    /// Second end point.
    pub b: Vec2,
}

impl Segment {
    /// A segment from its end points.
    pub fn new(a: Vec2, b: Vec2) -> Self {
        Self { a, b }
    }

    /// Distance from `point` to the closest point of the segment.
    #[inline]
    pub fn distance_to(&self, point: Vec2) -> Real {
        let e = self.b - self.a;
        let len2 = e.length_squared();
        let t = if len2 > 0.0 {
            ((point - self.a).dot(e) / len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        (self.a + e * t - point).length()
    }
}

/// The four edges of a rectangle of half extents `half_extents_m` placed at `pose`.
pub fn rectangle_segments(pose: &Pose2, half_extents_m: Vec2) -> [Segment; 4] {
    let h = half_extents_m;
    // `Pose2::transform_point`'s arithmetic, with one sin_cos for the four corners.
    let (sin, cos) = pose.theta.sin_cos();
    let corner = |p: Vec2| {
        Vec2::new(
            pose.x + cos * p.x - sin * p.y,
            pose.y + sin * p.x + cos * p.y,
        )
    };
    let c = [
        corner(Vec2::new(h.x, h.y)),
        corner(Vec2::new(-h.x, h.y)),
        corner(Vec2::new(-h.x, -h.y)),
        corner(Vec2::new(h.x, -h.y)),
    ];
    [
        Segment::new(c[0], c[1]),
        Segment::new(c[1], c[2]),
        Segment::new(c[2], c[3]),
        Segment::new(c[3], c[0]),
    ]
}

/// True when two rectangles (half extents, poses) overlap or touch (parry2d's SAT test).
pub fn rectangles_overlap(pose_a: &Pose2, half_a: Vec2, pose_b: &Pose2, half_b: Vec2) -> bool {
    let pos_ab = pose_a.to_parry().inv_mul(&pose_b.to_parry());
    parry2d::query::details::intersection_test_cuboid_cuboid(
        &pos_ab,
        &Cuboid::new(half_a),
        &Cuboid::new(half_b),
    )
}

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

/// Side of the square bins of the segment index, metres.
const BIN_M: Real = 4.0;

/// Bins per side of a block, the coarse level of the index that the ray casting culls first.
const BLOCK_BINS: usize = 4;

/// The static world: wall segments with a uniform-bin index for culling, a parry2d polyline for
/// collision, and the axis-aligned bounds.
pub struct StaticWorld {
    segments: Vec<Segment>,
    polyline: Option<Polyline>,
    bins_origin: Vec2,
    bins_w: usize,
    bins_h: usize,
    bin_start: Vec<u32>,
    bin_items: Vec<u32>,
    /// The lowest bin (x, y) of each segment's bounding box, to report a segment once only.
    segment_bin_lo: Vec<(u32, u32)>,
    /// Blocks of `BLOCK_BINS` x `BLOCK_BINS` bins, row-major: true when one holds a wall.
    block_occupied: Vec<bool>,
    blocks_w: usize,
    blocks_h: usize,
    /// Lower-left corner of the bounds of all walls, metres.
    pub min_m: Vec2,
    /// Upper-right corner of the bounds of all walls, metres.
    pub max_m: Vec2,
}

impl std::fmt::Debug for StaticWorld {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StaticWorld")
            .field("segments", &self.segments.len())
            .finish()
    }
}

impl StaticWorld {
    /// Builds the world from wall segments (degenerate ones are dropped).
    pub fn new(segments: Vec<Segment>) -> Self {
        let segments: Vec<Segment> = segments
            .into_iter()
            .filter(|s| (s.b - s.a).length_squared() > 1e-12 && s.a.is_finite() && s.b.is_finite())
            .collect();
        let (mut min_m, mut max_m) = (Vec2::splat(Real::MAX), Vec2::splat(Real::MIN));
        for s in &segments {
            min_m = min_m.min(s.a).min(s.b);
            max_m = max_m.max(s.a).max(s.b);
        }
        if segments.is_empty() {
            min_m = Vec2::ZERO;
            max_m = Vec2::ZERO;
        }
        let polyline = if segments.is_empty() {
            None
        } else {
            let mut vertices = Vec::with_capacity(segments.len() * 2);
            let mut indices = Vec::with_capacity(segments.len());
            for (i, s) in segments.iter().enumerate() {
                vertices.push(s.a);
                vertices.push(s.b);
                indices.push([2 * i as u32, 2 * i as u32 + 1]);
            }
            Some(Polyline::new(vertices, Some(indices)))
        };
        let bins_origin = min_m - Vec2::splat(BIN_M);
        let extent = max_m - bins_origin + Vec2::splat(BIN_M);
        let bins_w = ((extent.x / BIN_M).ceil() as usize).max(1);
        let bins_h = ((extent.y / BIN_M).ceil() as usize).max(1);
        // Counting sort of segment indices into the bins they touch (by bounding box).
        let bin_range = |s: &Segment| {
            let lo = ((s.a.min(s.b) - bins_origin) / BIN_M).floor();
            let hi = ((s.a.max(s.b) - bins_origin) / BIN_M).floor();
            (
                lo.x as usize,
                lo.y as usize,
                (hi.x as usize).min(bins_w - 1),
                (hi.y as usize).min(bins_h - 1),
            )
        };
        let mut counts = vec![0u32; bins_w * bins_h + 1];
        for s in &segments {
            let (x0, y0, x1, y1) = bin_range(s);
            for by in y0..=y1 {
                for bx in x0..=x1 {
                    counts[by * bins_w + bx + 1] += 1;
                }
            }
        }
        for i in 1..counts.len() {
            counts[i] += counts[i - 1];
        }
        let bin_start = counts.clone();
        let segment_bin_lo = segments
            .iter()
            .map(|s| {
                let (x0, y0, _, _) = bin_range(s);
                (x0 as u32, y0 as u32)
            })
            .collect();
        let mut fill = counts;
        let mut bin_items = vec![0u32; *bin_start.last().unwrap_or(&0) as usize];
        for (i, s) in segments.iter().enumerate() {
            let (x0, y0, x1, y1) = bin_range(s);
            for by in y0..=y1 {
                for bx in x0..=x1 {
                    let b = by * bins_w + bx;
                    bin_items[fill[b] as usize] = i as u32;
                    fill[b] += 1;
                }
            }
        }
        let (blocks_w, blocks_h) = (bins_w.div_ceil(BLOCK_BINS), bins_h.div_ceil(BLOCK_BINS));
        let mut block_occupied = vec![false; blocks_w * blocks_h];
        for by in 0..bins_h {
            for bx in 0..bins_w {
                let b = by * bins_w + bx;
                if bin_start[b] < bin_start[b + 1] {
                    block_occupied[by / BLOCK_BINS * blocks_w + bx / BLOCK_BINS] = true;
                }
            }
        }
        Self {
            segments,
            polyline,
            bins_origin,
            bins_w,
            bins_h,
            bin_start,
            bin_items,
            segment_bin_lo,
            block_occupied,
            blocks_w,
            blocks_h,
            min_m,
            max_m,
        }
    }

    /// The bins overlapping the square of half side `radius_m` around `center`.
    fn bins_around(&self, center: Vec2, radius_m: Real) -> Option<(usize, usize, usize, usize)> {
        crate::spatial::cell_rect_around(
            center,
            radius_m,
            self.bins_origin,
            BIN_M,
            self.bins_w,
            self.bins_h,
        )
    }

    /// The wall segments.
    pub fn segments(&self) -> &[Segment] {
        &self.segments
    }

    /// Indices of the segments whose bins overlap the square of half side `radius_m` around
    /// `center`, sorted and without duplicates, appended to `out` (which is cleared first).
    pub fn segments_near(&self, center: Vec2, radius_m: Real, out: &mut Vec<u32>) {
        out.clear();
        let Some((x0, y0, x1, y1)) = self.bins_around(center, radius_m) else {
            return;
        };
        if (x1 - x0 + 1) * (y1 - y0 + 1) >= self.bins_w * self.bins_h {
            out.extend(0..self.segments.len() as u32);
            return;
        }
        for by in y0..=y1 {
            let row = by * self.bins_w;
            let start = self.bin_start[row + x0] as usize;
            let end = self.bin_start[row + x1 + 1] as usize;
            out.extend_from_slice(&self.bin_items[start..end]);
        }
        out.sort_unstable();
        out.dedup();
    }

    /// Calls `visit` with the index and the segment once for each segment whose bins overlap
    /// the square of half side `radius_m` around `center`, in bin order (not sorted). A segment
    /// listed in several bins of the square is reported only from the lowest of them, so
    /// nothing is deduplicated.
    pub fn for_each_segment_near(
        &self,
        center: Vec2,
        radius_m: Real,
        mut visit: impl FnMut(u32, &Segment),
    ) {
        if self.segments.is_empty() {
            return;
        }
        let Some((x0, y0, x1, y1)) = self.bins_around(center, radius_m) else {
            return;
        };
        if (x1 - x0 + 1) * (y1 - y0 + 1) >= self.bins_w * self.bins_h {
            for (i, s) in self.segments.iter().enumerate() {
                visit(i as u32, s);
            }
            return;
        }
        for by in y0..=y1 {
            for bx in x0..=x1 {
                let b = by * self.bins_w + bx;
                let items =
                    &self.bin_items[self.bin_start[b] as usize..self.bin_start[b + 1] as usize];
                for &i in items {
                    let (sx, sy) = self.segment_bin_lo[i as usize];
                    if (sx as usize).max(x0) == bx && (sy as usize).max(y0) == by {
                        visit(i, &self.segments[i as usize]);
                    }
                }
            }
        }
    }

    /// Calls `visit(bin, bin centre)` for each bin holding walls whose square comes within
    /// `radius_m` of `center`.
    fn for_each_bin_near(&self, center: Vec2, radius_m: Real, mut visit: impl FnMut(u32, Vec2)) {
        let Some((x0, y0, x1, y1)) = self.bins_around(center, radius_m) else {
            return;
        };
        let radius2 = radius_m * radius_m;
        for by in y0..=y1 {
            for bx in x0..=x1 {
                if let Some((b, bin_center, _)) = self.bin_near(bx, by, center, radius2) {
                    visit(b, bin_center);
                }
            }
        }
    }

    /// Bin `(x, y)` with its centre and squared distance to `center`, when it holds walls and
    /// its square comes within `radius2` (squared) of `center`.
    #[inline]
    fn bin_near(
        &self,
        x: usize,
        y: usize,
        center: Vec2,
        radius2: Real,
    ) -> Option<(u32, Vec2, Real)> {
        let b = y * self.bins_w + x;
        if self.bin_start[b] == self.bin_start[b + 1] {
            return None;
        }
        let bin_center =
            self.bins_origin + (Vec2::new(x as Real, y as Real) + Vec2::splat(0.5)) * BIN_M;
        let dist2 = square_distance2(bin_center, 0.5 * BIN_M, center);
        (dist2 <= radius2).then_some((b as u32, bin_center, dist2))
    }

    /// True when the square of half side `radius_m` around `center` covers every bin.
    fn covers_all_bins(&self, center: Vec2, radius_m: Real) -> bool {
        self.bins_around(center, radius_m)
            .is_some_and(|(x0, y0, x1, y1)| {
                (x1 - x0 + 1) * (y1 - y0 + 1) >= self.bins_w * self.bins_h
            })
    }

    /// Calls `visit(block, block centre, distance)` for each block of bins holding walls whose
    /// square comes within `radius_m` of `center`, with the distance from `center` to the
    /// square (0 inside).
    fn for_each_block_near(
        &self,
        center: Vec2,
        radius_m: Real,
        mut visit: impl FnMut(u32, Vec2, Real),
    ) {
        let Some((x0, y0, x1, y1)) = crate::spatial::cell_rect_around(
            center,
            radius_m,
            self.bins_origin,
            BIN_M * BLOCK_BINS as Real,
            self.blocks_w,
            self.blocks_h,
        ) else {
            return;
        };
        let radius2 = radius_m * radius_m;
        for by in y0..=y1 {
            for bx in x0..=x1 {
                let b = (by * self.blocks_w + bx) as u32;
                if !self.block_occupied[b as usize] {
                    continue;
                }
                let block_center = self.bins_origin
                    + (Vec2::new(bx as Real, by as Real) + Vec2::splat(0.5))
                        * (BIN_M * BLOCK_BINS as Real);
                let dist2 =
                    square_distance2(block_center, 0.5 * BIN_M * BLOCK_BINS as Real, center);
                if dist2 <= radius2 {
                    visit(b, block_center, dist2.sqrt());
                }
            }
        }
    }

    /// Calls `visit(bin, bin centre, distance)` for each bin of `block` holding walls whose
    /// square comes within `radius_m` of `center`, with the distance from `center` to the
    /// square.
    fn for_each_bin_in_block(
        &self,
        block: u32,
        center: Vec2,
        radius_m: Real,
        mut visit: impl FnMut(u32, Vec2, Real),
    ) {
        let (bx, by) = (
            block as usize % self.blocks_w * BLOCK_BINS,
            block as usize / self.blocks_w * BLOCK_BINS,
        );
        let radius2 = radius_m * radius_m;
        for y in by..(by + BLOCK_BINS).min(self.bins_h) {
            for x in bx..(bx + BLOCK_BINS).min(self.bins_w) {
                if let Some((b, bin_center, dist2)) = self.bin_near(x, y, center, radius2) {
                    visit(b, bin_center, dist2.sqrt());
                }
            }
        }
    }

    /// Half the diagonal of a block, metres.
    fn block_half_diagonal_m(&self) -> Real {
        BIN_M * BLOCK_BINS as Real * core::f32::consts::FRAC_1_SQRT_2
    }

    /// The segments listed in bin `b` (those whose bounding box overlaps it).
    #[inline]
    fn bin_segments(&self, b: u32) -> &[u32] {
        let b = b as usize;
        &self.bin_items[self.bin_start[b] as usize..self.bin_start[b + 1] as usize]
    }

    /// Half the diagonal of a bin, metres.
    fn bin_half_diagonal_m(&self) -> Real {
        BIN_M * core::f32::consts::FRAC_1_SQRT_2
    }

    /// True when a rectangle of half extents `half_extents_m` at `pose` touches a wall.
    pub fn collides_rectangle(&self, pose: &Pose2, half_extents_m: Vec2) -> bool {
        let Some(polyline) = &self.polyline else {
            return false;
        };
        // Quick exact answer in open space: no wall within the circumscribed circle (plus a
        // millimetre, far beyond parry's rounding) cannot touch the rectangle. The binned
        // look-up is much cheaper than parry's BVH traversal of every wall.
        let center = pose.translation();
        let clear_m = half_extents_m.length() + 1e-3;
        let mut near_wall = false;
        if center.is_finite() {
            self.for_each_segment_near(center, clear_m, |_, s| {
                near_wall |= s.distance_to(center) <= clear_m;
            });
            if !near_wall {
                return false;
            }
        }
        Self::polyline_touches_rectangle(polyline, pose, half_extents_m)
    }

    /// parry2d's exact rectangle-polyline intersection test.
    fn polyline_touches_rectangle(polyline: &Polyline, pose: &Pose2, half_extents_m: Vec2) -> bool {
        let cuboid = Cuboid::new(half_extents_m);
        parry2d::query::intersection_test(
            &pose.to_parry(),
            &cuboid,
            &parry2d::math::Pose::IDENTITY,
            polyline,
        )
        .map(|hit| hit.intersecting)
        .unwrap_or(true)
    }

    /// Distance to the first wall along a ray with parry2d's BVH ray cast (the reference the
    /// angular sweep is benchmarked against), or `None` within `max_m`.
    pub fn cast_ray_parry(&self, origin: Vec2, dir: Vec2, max_m: Real) -> Option<Real> {
        let polyline = self.polyline.as_ref()?;
        polyline.cast_local_ray(&Ray::new(origin, dir), max_m, true)
    }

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

/// A fixed beam pattern: the directions of every beam in the sensor frame.
#[derive(Clone, Debug)]
pub struct BeamPattern {
    /// Angle of the first beam, radians.
    pub angle_min_rad: Real,
    /// Angle between beams, radians.
    pub angle_increment_rad: Real,
    /// Unit direction of each beam in the sensor frame.
    dirs_in_sensor: Vec<Vec2>,
    /// The same directions' x and y components apart, for the sweep's vectorised beam loop.
    dir_x: Vec<Real>,
    dir_y: Vec<Real>,
}

impl BeamPattern {
    /// `beams` beams spread evenly from `angle_min_rad` to `angle_max_rad` inclusive.
    pub fn new(angle_min_rad: Real, angle_max_rad: Real, beams: usize) -> Self {
        let inc = if beams > 1 {
            (angle_max_rad - angle_min_rad) / (beams - 1) as Real
        } else {
            0.0
        };
        let dirs: Vec<Vec2> = (0..beams)
            .map(|i| {
                let a = angle_min_rad as f64 + inc as f64 * i as f64;
                Vec2::new(a.cos() as Real, a.sin() as Real)
            })
            .collect();
        Self {
            angle_min_rad,
            angle_increment_rad: inc,
            dir_x: dirs.iter().map(|d| d.x).collect(),
            dir_y: dirs.iter().map(|d| d.y).collect(),
            dirs_in_sensor: dirs,
        }
    }

    /// Unit direction of each beam in the sensor frame.
    pub fn dirs_in_sensor(&self) -> &[Vec2] {
        &self.dirs_in_sensor
    }

    /// Number of beams.
    pub fn len(&self) -> usize {
        self.dirs_in_sensor.len()
    }

    /// True for a pattern with no beams.
    pub fn is_empty(&self) -> bool {
        self.dirs_in_sensor.is_empty()
    }
}

/// Beams per block of the coarse depth bound used to cull hidden segments.
const BLOCK_BEAMS: usize = 32;

/// Angular margin around a segment's ends, radians: beams this close to an end (or beyond it)
/// get the exact ray-segment test, the beams strictly between get the fast one (range only).
/// It covers the error of [`fast_atan2`] (below 1e-5 rad) and the f32 rounding of angles up to
/// a full turn (about 5e-7 rad) with a wide safety factor.
const END_MARGIN_RAD: Real = 1e-4;

/// Relative slack of the culling tests: a segment (or the rest of the scan) is culled only when
/// the depth buffer is closer than its nearest point by more than float rounding could blur.
const CULL_SLACK: Real = 1e-5;

/// Absolute padding of the discs that bound bins and boxes, metres: far more than the
/// rounding of their corners or the 1e-6 end slack of the ray-segment test on long walls.
const DISC_PAD_M: Real = 1e-3;

/// Distance buckets of the nearest-first order (a counting sort, not a full sort).
const DIST_BUCKETS: usize = 16;

/// The kind of an [`Item`], in the top two bits of its id: a bin of walls (0), a block of
/// bins, a box, or a cell of boxes.
const BLOCK_KIND: u32 = 1 << 30;
const BOX_KIND: u32 = 2 << 30;
const CELL_KIND: u32 = 3 << 30;
const KIND_BITS: u32 = 3 << 30;

/// Ranges up to this take the walls near the sensor one by one instead of culling bins of
/// them, metres.
const DIRECT_RANGE_M: Real = 10.0;

/// Side of the cells that bin a [`BoxSet`], metres.
const BOX_CELL_M: Real = 12.0;

/// An oriented rectangle that blocks beams, such as another robot's footprint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoxObstacle {
    /// Centre and heading of the rectangle.
    pub pose: Pose2,
    /// Half length and half width, metres.
    pub half_extents_m: Vec2,
}

/// Boxes binned for the ray casting, which culls whole cells of them.
#[derive(Clone, Debug)]
pub struct BoxSet {
    boxes: Vec<BoxObstacle>,
    /// Each box's edges, counter-clockwise (computed once, not for every scan that meets it).
    edges: Vec<[Segment; 4]>,
    /// Each box's half diagonal, metres.
    reach_m: Vec<Real>,
    grid: crate::spatial::PointGrid,
    /// The largest half diagonal of any box, metres.
    max_reach_m: Real,
}

impl Default for BoxSet {
    fn default() -> Self {
        Self::new(Vec::new())
    }
}

impl BoxSet {
    /// Bins `boxes` by their centres.
    pub fn new(boxes: Vec<BoxObstacle>) -> Self {
        let grid =
            crate::spatial::PointGrid::new(boxes.iter().map(|b| b.pose.translation()), BOX_CELL_M);
        let reach_m: Vec<Real> = boxes.iter().map(|b| b.half_extents_m.length()).collect();
        let max_reach_m = reach_m.iter().copied().fold(0.0, Real::max);
        let edges = boxes
            .iter()
            .map(|b| rectangle_segments(&b.pose, b.half_extents_m))
            .collect();
        Self {
            boxes,
            edges,
            reach_m,
            grid,
            max_reach_m,
        }
    }

    /// The boxes, in the order given.
    pub fn boxes(&self) -> &[BoxObstacle] {
        &self.boxes
    }

    /// Calls `visit` with the index and the box for each box that may lie within `range_m` of
    /// `center` (by its centre and half diagonal), except box `skip`.
    pub fn for_each_near(
        &self,
        center: Vec2,
        range_m: Real,
        skip: Option<usize>,
        mut visit: impl FnMut(u32, &BoxObstacle),
    ) {
        self.grid
            .for_each_near_unsorted(center, range_m + self.max_reach_m, |j| {
                let b = &self.boxes[j as usize];
                // (With a millimetre to spare for the rounding of the squares: a box a little
                // beyond is only tested edge by edge.)
                let within_m = range_m + self.reach_m[j as usize] + DISC_PAD_M;
                if Some(j as usize) != skip
                    && (b.pose.translation() - center).length_squared() <= within_m * within_m
                {
                    visit(j, b);
                }
            });
    }
}

/// What a scan can hit: the static walls and a set of boxes (other robots), less the box of
/// the sensor's own robot.
#[derive(Clone, Copy, Debug)]
pub struct Occluders<'a> {
    /// The walls.
    pub walls: &'a StaticWorld,
    /// The boxes.
    pub boxes: &'a BoxSet,
    /// The index of a box to leave out (the sensor's own robot).
    pub skip_box: Option<usize>,
}

impl<'a> Occluders<'a> {
    /// The walls alone.
    pub fn walls(walls: &'a StaticWorld) -> Self {
        static NO_BOXES: std::sync::LazyLock<BoxSet> = std::sync::LazyLock::new(BoxSet::default);
        Self {
            walls,
            boxes: &NO_BOXES,
            skip_box: None,
        }
    }
}

/// Reusable buffers for [`cast_scan`], one per worker thread.
#[derive(Default, Debug)]
pub struct ScanScratch {
    /// Items waiting for their distance bucket.
    items: Vec<Vec<Item>>,
    /// Candidate segments waiting for their distance bucket.
    pending: Vec<Vec<Candidate>>,
    /// `seen[i] == generation` when wall segment `i` was already taken this scan.
    seen: Vec<u32>,
    /// `box_seen[j] == generation` when box `j` was already taken this scan.
    box_seen: Vec<u32>,
    generation: u32,
    /// The occluders swept this scan, the next [`ScanHint`].
    swept: Vec<u32>,
    block_max_m: Vec<Real>,
    block_dirty: Vec<bool>,
    /// What the scans cast with this scratch did, summed.
    pub stats: ScanStats,
}

/// What a scan swept (its wall segments and boxes that were not culled, nearest first), for
/// the next scan from the same sensor: [`cast_scan_hinted`] sweeps those first, which fills the
/// depth buffer at once with what is most likely still in view, so that the rest is culled
/// sooner. It changes how fast a scan is, never a range: a hint from anywhere, even a stale
/// or foreign one, gives the same ranges.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ScanHint {
    /// Wall segment indices, and box indices tagged with `BOX_KIND`.
    ids: Vec<u32>,
}

impl ScanHint {
    /// Number of occluders hinted.
    pub fn len(&self) -> usize {
        self.ids.len()
    }

    /// True for no hint (a first scan).
    pub fn is_empty(&self) -> bool {
        self.ids.is_empty()
    }
}

/// Counts of the work of [`cast_scan`], summed over the scans of one [`ScanScratch`]: where a
/// scan's time goes, and how much the culling saves.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ScanStats {
    /// Scans cast.
    pub scans: u64,
    /// Blocks of bins, bins, cells of boxes and boxes within range.
    pub items: u64,
    /// Of those, the ones not culled whole.
    pub items_visible: u64,
    /// Segments in range, in the field of view and not seen edge-on.
    pub segments: u64,
    /// Of those, the ones intersected with their beams (not culled).
    pub segments_swept: u64,
}

/// Something to visit in distance order: a bin of the wall index, or a box.
#[derive(Clone, Copy, Debug, Default)]
struct Item {
    /// A lower bound of the distance from the sensor to anything the item holds, metres.
    dist_m: Real,
    /// The index of the bin, block, box or cell, with its kind in the top two bits.
    id: u32,
    /// The centre of the bin, block, box or cell, world frame.
    center: Vec2,
}

/// A segment in range of the sensor, in the sensor frame.
#[derive(Clone, Copy, Debug, Default)]
struct Candidate {
    /// Distance from the sensor to the closest point of the segment, metres.
    dist_m: Real,
    /// First end point, sensor frame.
    ra: Vec2,
    /// Second end point, sensor frame.
    rb: Vec2,
    /// `ra x rb`: its sign tells which way the segment turns around the sensor.
    cross_ab: Real,
    /// The wall segment's index, or the box's tagged with `BOX_KIND`.
    id: u32,
}

/// `atan2(y, x)` by a degree-11 odd polynomial on the first octant, error below 1e-5 rad
/// (checked by a test); 0 at the origin. The sweep only uses it to choose which beams to test,
/// with [`END_MARGIN_RAD`] of slack, so the ranges stay exact.
#[inline]
pub fn fast_atan2(y: Real, x: Real) -> Real {
    use core::f32::consts::{FRAC_PI_2, PI};
    let (ax, ay) = (x.abs(), y.abs());
    // Branch-free: the octant, the half-plane and the sign are selected with masks, because
    // the sweep calls this for segments all around the sensor, whose signs no predictor guesses.
    let (num, den) = (ax.min(ay), ax.max(ay));
    if den == 0.0 {
        return 0.0;
    }
    let r = atan_octant(num / den, |c| c);
    let r = select(ay > ax, FRAC_PI_2 - r, r);
    let r = select(x < 0.0, PI - r, r);
    Real::from_bits(r.to_bits() ^ (((y < 0.0) as u32) << 31))
}

/// `atan(z)` for `z` in `[0, 1]` by the odd polynomial of [`fast_atan2`], in `f32` or in the
/// lanes of a vector (`splat` makes a coefficient one): the same operations in the same order
/// either way.
#[inline(always)]
fn atan_octant<T>(z: T, splat: impl Fn(Real) -> T) -> T
where
    T: Copy + core::ops::Mul<Output = T> + core::ops::Add<Output = T>,
{
    let z2 = z * z;
    z * (splat(0.999_977_26)
        + z2 * (splat(-0.332_623_47)
            + z2 * (splat(0.193_543_46)
                + z2 * (splat(-0.116_432_87)
                    + z2 * (splat(0.052_653_32) + z2 * splat(-0.011_721_2))))))
}

/// [`fast_atan2`] of two points at once (`(atan2(p.y, p.x), atan2(q.y, q.x))`), bit for bit
/// the same: the same operations in the lanes of one vector, for the two ends of a segment.
#[inline]
pub fn fast_atan2_pair(p: Vec2, q: Vec2) -> (Real, Real) {
    use core::f32::consts::{FRAC_PI_2, PI};
    use glam::Vec4;
    let c = Vec4::splat;
    // (The upper lanes repeat the lower ones, so that no lane divides 0 by 0 needlessly.)
    let y = Vec4::new(p.y, q.y, p.y, q.y);
    let x = Vec4::new(p.x, q.x, p.x, q.x);
    let (ax, ay) = (x.abs(), y.abs());
    let (num, den) = (ax.min(ay), ax.max(ay));
    let r = atan_octant(num / den, c);
    let r = Vec4::select(ay.cmpgt(ax), c(FRAC_PI_2) - r, r);
    let r = Vec4::select(x.cmplt(Vec4::ZERO), c(PI) - r, r);
    let r = Vec4::select(y.cmplt(Vec4::ZERO), -r, r);
    let r = Vec4::select(den.cmpeq(Vec4::ZERO), Vec4::ZERO, r);
    (r.x, r.y)
}

/// `if cond { a } else { b }` by a bit mask, without a branch.
#[inline(always)]
fn select(cond: bool, a: Real, b: Real) -> Real {
    let mask = (cond as u32).wrapping_neg();
    Real::from_bits((a.to_bits() & mask) | (b.to_bits() & !mask))
}

/// `floor` for values well inside the `i32` range (no libm call on baseline x86-64).
#[inline]
fn floor_i32(x: Real) -> i32 {
    let i = x as i32;
    if (i as Real) > x { i - 1 } else { i }
}

/// `ceil` for values well inside the `i32` range.
#[inline]
fn ceil_i32(x: Real) -> i32 {
    let i = x as i32;
    if (i as Real) < x { i + 1 } else { i }
}

/// How far past half a turn a pattern may span and still have segments behind it culled.
const BEHIND_SLACK_RAD: Real = 1e-5;

/// The sensor pose and range, and the segment-level culling that needs no depth buffer.
struct SensorFrame {
    origin: Vec2,
    sin: Real,
    cos: Real,
    range2: Real,
    /// For a pattern of at most half a turn, the direction behind the sensor: segments wholly
    /// behind the line through the sensor across the middle beam are seen by no beam.
    behind: Option<Vec2>,
}

impl SensorFrame {
    fn new(world_from_sensor: &Pose2, pattern: &BeamPattern, range_max_m: Real) -> Self {
        let (sin, cos) = world_from_sensor.theta.sin_cos();
        let pattern_span_rad =
            pattern.angle_increment_rad * pattern.len().saturating_sub(1) as Real;
        // (A pattern of exactly half a turn spans a little more in f32, by rounding; its end
        // beams are then BEHIND_SLACK_RAD / 2 at most behind that line, well inside the 1e-4
        // rad margin of `candidate`'s test.)
        let behind = (pattern.angle_increment_rad >= 0.0
            && pattern_span_rad <= core::f32::consts::PI + BEHIND_SLACK_RAD)
            .then(|| {
                let middle_rad = pattern.angle_min_rad + 0.5 * pattern_span_rad;
                -Vec2::new(middle_rad.cos(), middle_rad.sin())
            });
        Self {
            origin: world_from_sensor.translation(),
            sin,
            cos,
            range2: range_max_m * range_max_m,
            behind,
        }
    }

    #[inline]
    fn to_sensor(&self, p: Vec2) -> Vec2 {
        let d = p - self.origin;
        Vec2::new(
            self.cos * d.x + self.sin * d.y,
            self.cos * d.y - self.sin * d.x,
        )
    }

    /// True when the disc of radius `radius_m` around `center` (world frame) lies wholly
    /// behind a pattern of at most half a turn, with the margin of [`SensorFrame::candidate`]'s
    /// test for every point of it: no beam meets anything in it.
    #[inline]
    fn disc_behind(&self, center: Vec2, radius_m: Real) -> bool {
        let Some(back) = self.behind else {
            return false;
        };
        // Each point q of the disc has q.back >= p.back - r and |q|_1 <= |p|_1 + sqrt(2) r.
        let p = self.to_sensor(center);
        p.dot(back) - radius_m > 1e-4 * (p.x.abs() + p.y.abs() + 1.5 * radius_m)
    }

    /// The segment in the sensor frame, unless it is behind the sensor, out of range or seen
    /// edge-on.
    #[inline]
    fn candidate(&self, s: &Segment, id: u32) -> Option<Candidate> {
        let ra = self.to_sensor(s.a);
        let rb = self.to_sensor(s.b);
        // (With 1e-4 rad of margin for the rounding of the beam directions.)
        let is_behind = |p: Vec2, back: Vec2| p.dot(back) > 1e-4 * (p.x.abs() + p.y.abs());
        if let Some(back) = self.behind
            && is_behind(ra, back)
            && is_behind(rb, back)
        {
            return None;
        }
        let e = rb - ra;
        let len2 = e.length_squared();
        let t = if len2 > 0.0 {
            (-ra.dot(e) / len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let dist2 = (ra + e * t).length_squared();
        if dist2 > self.range2 {
            return None; // Range culling: the whole segment is out of range.
        }
        let cross_ab = ra.perp_dot(rb);
        if cross_ab.abs() < 1e-12 {
            return None; // The segment points at the sensor: it is seen edge-on.
        }
        Some(Candidate {
            dist_m: dist2.sqrt(),
            ra,
            rb,
            cross_ab,
            id,
        })
    }
}

/// The squared distance from `point` to the axis-aligned square of half side `half_m` around
/// `center` (0 inside).
#[inline]
fn square_distance2(center: Vec2, half_m: Real, point: Vec2) -> Real {
    ((center - point).abs() - Vec2::splat(half_m))
        .max(Vec2::ZERO)
        .length_squared()
}

/// The edges of a box that face `origin` (seen from outside a rectangle, its far edges are
/// always hidden by its near ones).
fn facing_edges(edges: &[Segment; 4], origin: Vec2) -> impl Iterator<Item = &Segment> {
    // The rectangle's edges run counter-clockwise: an edge faces the sensor when the sensor
    // lies on its right (outer) side.
    edges
        .iter()
        .filter(move |s| (s.a - origin).perp_dot(s.b - origin) < 0.0)
}

/// Up to three runs of beams (a span may cross the seam of a full-circle pattern), each as
/// (exact from, fast from, fast to, exact to).
type Runs = ([(usize, usize, usize, usize); 3], usize);

/// The largest of `depths` (0 when empty), in two four-lane vectors: a single running maximum
/// is a chain of dependent steps, and the compiler does not vectorise it by itself. Depths are
/// never NaN, so the order of the comparisons does not change the result.
#[inline]
fn max_depth(depths: &[Real]) -> Real {
    use glam::Vec4;
    let (mut lo, mut hi) = (Vec4::ZERO, Vec4::ZERO);
    let mut chunks = depths.chunks_exact(8);
    for chunk in &mut chunks {
        lo = lo.max(Vec4::from_slice(&chunk[..4]));
        hi = hi.max(Vec4::from_slice(&chunk[4..]));
    }
    let m = lo.max(hi).max_element();
    chunks
        .remainder()
        .iter()
        .fold(m, |m, &d| if d > m { d } else { m })
}

/// The depth buffer of one scan with its per-block bounds, and the beam geometry.
struct DepthBuffer<'a> {
    dirs: &'a [Vec2],
    dir_x: &'a [Real],
    dir_y: &'a [Real],
    depth: &'a mut [Real],
    block_max: &'a mut [Real],
    block_dirty: &'a mut [bool],
    /// The first beam's angle, wrapped into [-PI, PI].
    base_rad: Real,
    inv_inc: Real,
    last: i32,
    last_beam_rad: Real,
}

impl DepthBuffer<'_> {
    /// The largest depth of block `b` of beams, recomputed if the block changed since.
    #[inline]
    fn block_bound(&mut self, b: usize) -> Real {
        if self.block_dirty[b] {
            let beams = &self.depth[b * BLOCK_BEAMS..((b + 1) * BLOCK_BEAMS).min(self.depth.len())];
            self.block_max[b] = max_depth(beams);
            self.block_dirty[b] = false;
        }
        self.block_max[b]
    }

    /// True when some beam is deeper than `dist_m`. A block's bound only falls as the scan
    /// goes on, so a stale one that is not deeper needs no update; the search stops at the
    /// first block that is.
    fn any_beam_deeper(&mut self, dist_m: Real) -> bool {
        (0..self.block_max.len())
            .any(|b| self.block_max[b] > dist_m && self.block_bound(b) > dist_m)
    }

    /// `from_rad` (in `[-2 TAU, 2 TAU)`) from the first beam, wrapped into `[0, TAU)`.
    #[inline(always)]
    fn wrap_start(&self, from_rad: Real) -> Real {
        use core::f32::consts::TAU;
        let mut start_rad = from_rad - self.base_rad;
        if start_rad < 0.0 {
            start_rad += TAU;
        }
        if start_rad < 0.0 {
            start_rad += TAU;
        }
        if start_rad >= TAU {
            start_rad -= TAU;
        }
        start_rad
    }

    /// The beams within the angles `start_rad ..= start_rad + span_rad` from the first beam
    /// (`start_rad` from [`DepthBuffer::wrap_start`], `span_rad` in `[0, PI)`), widened by
    /// [`END_MARGIN_RAD`]; `main` is `widened_beams(start_rad, span_rad)`.
    #[inline(always)]
    fn runs(&self, start_rad: Real, span_rad: Real, main: Option<(i32, i32)>) -> Runs {
        use core::f32::consts::TAU;
        let mut runs = [(0usize, 0usize, 0usize, 0usize); 3];
        let mut run_count = 0;
        for shift in [-TAU, 0.0, TAU] {
            if !self.copy_may_meet_beams(start_rad, span_rad, shift) {
                continue;
            }
            let lo = start_rad + shift;
            let hi = lo + span_rad;
            let beams = if shift == 0.0 {
                main
            } else {
                self.widened_beams(lo, span_rad)
            };
            let Some((i0, i1)) = beams else {
                continue;
            };
            let j0 = ceil_i32((lo + END_MARGIN_RAD) * self.inv_inc).max(i0);
            let j1 = floor_i32((hi - END_MARGIN_RAD) * self.inv_inc).min(i1);
            let (j0, j1) = if j0 <= j1 {
                (j0, j1 + 1)
            } else {
                (i1 + 1, i1 + 1)
            };
            runs[run_count] = (i0 as usize, j0 as usize, j1 as usize, i1 as usize + 1);
            run_count += 1;
        }
        (runs, run_count)
    }

    /// True when a block of the beams within the angles `from_rad ..= from_rad + span_rad`
    /// (widened by [`END_MARGIN_RAD`], and with the copies of the span a turn away, exactly as
    /// [`DepthBuffer::runs`] takes them) holds a beam deeper than `dist_m` (less the culling
    /// slack). The occlusion test, by block indices alone: most of what it is asked about is
    /// culled, and needs no beam runs.
    #[inline(always)]
    fn span_deeper(&mut self, from_rad: Real, span_rad: Real, dist_m: Real) -> bool {
        let start_rad = self.wrap_start(from_rad);
        let main = self.widened_beams(start_rad, span_rad);
        self.wrapped_span_deeper(start_rad, span_rad, main, dist_m)
    }

    /// [`DepthBuffer::span_deeper`] from `start_rad` already wrapped by
    /// [`DepthBuffer::wrap_start`], with its `main = widened_beams(start_rad, span_rad)`.
    #[inline(always)]
    fn wrapped_span_deeper(
        &mut self,
        start_rad: Real,
        span_rad: Real,
        main: Option<(i32, i32)>,
        dist_m: Real,
    ) -> bool {
        use core::f32::consts::TAU;
        let cull_below_m = dist_m * (1.0 - CULL_SLACK);
        // The span itself first: the copies a turn away rarely meet any beam.
        self.beams_deeper(main, cull_below_m)
            || (self.copy_may_meet_beams(start_rad, span_rad, -TAU)
                && self.blocks_deeper(start_rad - TAU, span_rad, cull_below_m))
            || (self.copy_may_meet_beams(start_rad, span_rad, TAU)
                && self.blocks_deeper(start_rad + TAU, span_rad, cull_below_m))
    }

    /// False for a copy of the span `shift` (`-TAU`, 0 or `TAU`) away that surely meets no
    /// beam: the copies a turn away only matter for spans across the seam of a (nearly)
    /// full-circle pattern. `start_rad` is from the first beam, in `[0, TAU)`.
    #[inline(always)]
    fn copy_may_meet_beams(&self, start_rad: Real, span_rad: Real, shift: Real) -> bool {
        use core::f32::consts::TAU;
        !((shift < 0.0 && start_rad + span_rad + END_MARGIN_RAD < TAU)
            || (shift > 0.0 && start_rad + TAU - END_MARGIN_RAD > self.last_beam_rad))
    }

    /// The first and last beam within `lo_rad ..= lo_rad + span_rad` from the first beam,
    /// widened by [`END_MARGIN_RAD`] (beams more than the margin outside cannot meet it);
    /// `None` when there is none.
    #[inline(always)]
    fn widened_beams(&self, lo_rad: Real, span_rad: Real) -> Option<(i32, i32)> {
        let i0 = ceil_i32((lo_rad - END_MARGIN_RAD) * self.inv_inc).max(0);
        let i1 = floor_i32((lo_rad + span_rad + END_MARGIN_RAD) * self.inv_inc).min(self.last);
        (i0 <= i1).then_some((i0, i1))
    }

    /// True when a block of the beams within `lo_rad ..= lo_rad + span_rad` from the first
    /// beam (widened by [`END_MARGIN_RAD`]) holds a beam deeper than `cull_below_m`.
    #[inline(always)]
    fn blocks_deeper(&mut self, lo_rad: Real, span_rad: Real, cull_below_m: Real) -> bool {
        let beams = self.widened_beams(lo_rad, span_rad);
        self.beams_deeper(beams, cull_below_m)
    }

    /// True when a block of the beams `i0 ..= i1` holds a beam deeper than `cull_below_m`.
    #[inline(always)]
    fn beams_deeper(&mut self, beams: Option<(i32, i32)>, cull_below_m: Real) -> bool {
        let Some((i0, i1)) = beams else {
            return false;
        };
        for b in i0 as usize / BLOCK_BEAMS..=i1 as usize / BLOCK_BEAMS {
            if self.block_bound(b) > cull_below_m {
                return true;
            }
        }
        false
    }

    /// True when a beam could still reach something in the disc of radius `radius_m` around
    /// `center` (sensor frame) at `dist_m` or beyond: false only when every beam through the
    /// disc is already closer.
    #[inline(always)]
    fn disc_visible(&mut self, center: Vec2, radius_m: Real, dist_m: Real) -> bool {
        let d2 = center.length_squared();
        let r2 = radius_m * radius_m;
        if d2 <= r2 * 1.001 {
            return true; // The sensor is (nearly) inside.
        }
        // The disc subtends +-asin(r / d) <= +-tan(asin(r / d)).
        let half_rad = radius_m / (d2 - r2).sqrt();
        if half_rad.is_nan() || half_rad >= 1.5 {
            return true;
        }
        self.span_deeper(
            fast_atan2(center.y, center.x) - half_rad,
            2.0 * half_rad,
            dist_m,
        )
    }

    /// Lowers the depth of every beam that meets the candidate segment closer; false when the
    /// segment was culled.
    #[inline(always)]
    fn sweep(&mut self, c: &Candidate) -> bool {
        let (mut ang_a, mut ang_b) = fast_atan2_pair(c.ra, c.rb);
        if c.cross_ab < 0.0 {
            core::mem::swap(&mut ang_a, &mut ang_b);
        }
        // Now the segment spans counter-clockwise from ang_a to ang_b (less than half a turn).
        let mut span_rad = ang_b - ang_a;
        if span_rad < 0.0 {
            span_rad += core::f32::consts::TAU;
        }
        // Occlusion culling: skip when every beam of the span is already closer.
        let start_rad = self.wrap_start(ang_a);
        let main = self.widened_beams(start_rad, span_rad);
        if !self.wrapped_span_deeper(start_rad, span_rad, main, c.dist_m) {
            return false;
        }
        let runs = self.runs(start_rad, span_rad, main);
        let e = c.rb - c.ra;
        let num = c.ra.perp_dot(e);
        for &(i0, j0, j1, i1) in &runs.0[..runs.1] {
            for i in (i0..j0).chain(j1..i1) {
                exact_hit(c.ra, e, self.dirs[i], &mut self.depth[i]);
            }
            // Strictly inside the span: every beam meets the segment, only the range decides
            // (a loop the compiler vectorises).
            // (Directions by component, so that the loop loads whole lanes; the same
            // arithmetic as `d.perp_dot(e)`.)
            let beams = self.dir_x[j0..j1]
                .iter()
                .zip(&self.dir_y[j0..j1])
                .zip(&mut self.depth[j0..j1]);
            for ((dx, dy), r) in beams {
                let t = num / (dx * e.y - dy * e.x);
                *r = if t > 0.0 && t < *r { t } else { *r };
            }
            // (A loop over the few blocks, not a `fill`, which may call memset.)
            for b in i0 / BLOCK_BEAMS..=(i1 - 1) / BLOCK_BEAMS {
                self.block_dirty[b] = true;
            }
        }
        true
    }
}

/// Casts every beam of `pattern` from `world_from_sensor` against the static walls plus
/// `boxes` (other robots), writing the range to the first hit into `ranges_m` (`INFINITY`
/// when nothing lies within `range_max_m`). Exact, by an angular sweep: each segment in range
/// is projected onto the beam angles it subtends and intersected with just those beams (a 1D
/// depth buffer). Bins of the wall index and boxes are visited nearest first; a bin or box
/// whose beams are all already closer than its nearest point (by a per-block bound on the
/// depth buffer) is skipped whole, and so is each such segment: the culling never changes a
/// range.
pub fn cast_scan(
    occluders: Occluders<'_>,
    world_from_sensor: &Pose2,
    pattern: &BeamPattern,
    range_max_m: Real,
    scratch: &mut ScanScratch,
    ranges_m: &mut Vec<Real>,
) {
    cast_scan_hinted(
        occluders,
        world_from_sensor,
        pattern,
        range_max_m,
        scratch,
        None,
        ranges_m,
    );
}

/// [`cast_scan`] for a sensor that scans again and again: it sweeps what `hint` holds (from
/// this sensor's previous scan) first, and leaves in it what this scan swept. The ranges are
/// the same as [`cast_scan`]'s (and without a hint it is [`cast_scan`]), bit for bit; a scan
/// from near the previous pose is faster.
pub fn cast_scan_hinted(
    occluders: Occluders<'_>,
    world_from_sensor: &Pose2,
    pattern: &BeamPattern,
    range_max_m: Real,
    scratch: &mut ScanScratch,
    hint: Option<&mut ScanHint>,
    ranges_m: &mut Vec<Real>,
) {
    let n = pattern.len();
    // Start just beyond the range so that a hit at exactly `range_max_m` still counts.
    let far_m = range_max_m.next_up();
    ranges_m.clear();
    ranges_m.resize(n, far_m);
    if n == 0 {
        return;
    }
    let frame = SensorFrame::new(world_from_sensor, pattern, range_max_m);
    let origin = frame.origin;
    let inc = pattern.angle_increment_rad;
    if !(inc > 0.0 && n > 1) {
        // All beams share one direction: test every beam of everything in range exactly.
        let mut visit = |s: &Segment| {
            if let Some(c) = frame.candidate(s, 0) {
                for (d, r) in pattern.dirs_in_sensor.iter().zip(ranges_m.iter_mut()) {
                    exact_hit(c.ra, c.rb - c.ra, *d, r);
                }
            }
        };
        occluders
            .walls
            .for_each_segment_near(origin, range_max_m, |_, s| visit(s));
        occluders
            .boxes
            .for_each_near(origin, range_max_m, occluders.skip_box, |j, _| {
                facing_edges(&occluders.boxes.edges[j as usize], origin).for_each(&mut visit);
            });
    } else {
        sweep_scan(
            occluders,
            &frame,
            pattern,
            range_max_m,
            scratch,
            hint,
            ranges_m,
        );
    }
    // (A select rather than a conditional store, so that it vectorises.)
    for r in ranges_m.iter_mut() {
        *r = if *r > range_max_m { Real::INFINITY } else { *r };
    }
}

/// The angular sweep of [`cast_scan`] for patterns of distinct beam directions.
fn sweep_scan(
    occluders: Occluders<'_>,
    frame: &SensorFrame,
    pattern: &BeamPattern,
    range_max_m: Real,
    scratch: &mut ScanScratch,
    hint: Option<&mut ScanHint>,
    ranges_m: &mut [Real],
) {
    let Occluders {
        walls: world,
        boxes,
        skip_box,
    } = occluders;
    let n = pattern.len();
    let origin = frame.origin;
    let bucket_m = range_max_m.max(1e-6) / DIST_BUCKETS as Real;
    let per_bucket = 1.0 / bucket_m;
    // (Distances are never negative; the clamp comes first so that the conversion is short.)
    let bucket_of =
        |dist_m: Real| (dist_m * per_bucket).min((DIST_BUCKETS - 1) as Real) as u32 as usize;
    // The work, nearest first by buckets of distance: items (blocks of bins, bins, boxes) by
    // a lower bound of their distance, and candidate segments by theirs. Work found while
    // bucket k is processed goes into bucket k at the earliest. The order never changes a
    // range, only how much is culled.
    let items = &mut scratch.items;
    items.resize_with(DIST_BUCKETS, Vec::new);
    items.iter_mut().for_each(Vec::clear);
    let pending = &mut scratch.pending;
    pending.resize_with(DIST_BUCKETS, Vec::new);
    pending.iter_mut().for_each(Vec::clear);
    // A wall listed in several bins, or swept from the hint, is taken once; so is a box.
    let (segment_count, box_count) = (world.segments().len(), boxes.boxes.len());
    if scratch.seen.len() < segment_count || scratch.box_seen.len() < box_count {
        scratch.seen.clear();
        scratch.seen.resize(segment_count, 0);
        scratch.box_seen.clear();
        scratch.box_seen.resize(box_count, 0);
        scratch.generation = 0;
    }
    scratch.generation = scratch.generation.wrapping_add(1);
    if scratch.generation == 0 {
        scratch.seen.fill(0);
        scratch.box_seen.fill(0);
        scratch.generation = 1;
    }
    let generation = scratch.generation;
    let seen = &mut scratch.seen;
    let box_seen = &mut scratch.box_seen;
    let swept = &mut scratch.swept;
    swept.clear();
    let stats = &mut scratch.stats;
    stats.scans += 1;
    let blocks = n.div_ceil(BLOCK_BEAMS);
    scratch.block_max_m.clear();
    scratch.block_max_m.resize(blocks, range_max_m.next_up());
    scratch.block_dirty.clear();
    scratch.block_dirty.resize(blocks, false);
    let inc = pattern.angle_increment_rad;
    let last = n as i32 - 1;
    let mut buffer = DepthBuffer {
        dirs: &pattern.dirs_in_sensor,
        dir_x: &pattern.dir_x,
        dir_y: &pattern.dir_y,
        depth: ranges_m,
        block_max: &mut scratch.block_max_m,
        block_dirty: &mut scratch.block_dirty,
        base_rad: (pattern.angle_min_rad + core::f32::consts::PI)
            .rem_euclid(core::f32::consts::TAU)
            - core::f32::consts::PI,
        inv_inc: 1.0 / inc,
        last,
        last_beam_rad: last as Real * inc,
    };
    // The hint first: what the previous scan swept is most likely still in view, and with it
    // in the depth buffer the rest is culled sooner. Each is taken (once), so that the index
    // does not offer it again.
    if let Some(hint) = hint.as_deref() {
        for &id in &hint.ids {
            let (kind, index) = (id & KIND_BITS, (id & !KIND_BITS) as usize);
            let mut take = |c: Option<Candidate>| {
                if let Some(c) = c {
                    stats.segments += 1;
                    sweep_into(&mut buffer, &c, stats, swept);
                }
            };
            if kind == BOX_KIND
                && index < box_count
                && first_visit(&mut box_seen[index], generation)
            {
                if Some(index) != skip_box {
                    for s in facing_edges(&boxes.edges[index], origin) {
                        take(frame.candidate(s, id));
                    }
                }
            } else if kind == 0
                && index < segment_count
                && first_visit(&mut seen[index], generation)
            {
                take(frame.candidate(&world.segments[index], id));
            }
        }
    }
    let bin_radius_m = world.bin_half_diagonal_m() + DISC_PAD_M;
    // Within a short range, or where the range covers the whole index, the walls are few
    // enough to take one by one: culling bins would cost more than it saves.
    let covers_all = world.covers_all_bins(origin, range_max_m);
    let direct = range_max_m <= DIRECT_RANGE_M || covers_all;
    if covers_all {
        for (i, s) in world.segments.iter().enumerate() {
            if seen[i] != generation
                && let Some(c) = frame.candidate(s, i as u32)
            {
                stats.segments += 1;
                pending[bucket_of(c.dist_m)].push(c);
            }
        }
    } else if direct {
        // The walls of the bins within range (each once, by `seen`; those the hint took are
        // seen already).
        world.for_each_bin_near(origin, range_max_m, |bin, center| {
            // A bin wholly behind a half-turn pattern holds nothing in view there: a wall
            // through it that is in view somewhere is listed in that bin too.
            if frame.disc_behind(center, bin_radius_m) {
                return;
            }
            for &i in world.bin_segments(bin) {
                if !first_visit(&mut seen[i as usize], generation) {
                    continue;
                }
                if let Some(c) = frame.candidate(&world.segments[i as usize], i) {
                    stats.segments += 1;
                    pending[bucket_of(c.dist_m)].push(c);
                }
            }
        });
    } else {
        world.for_each_block_near(origin, range_max_m, |id, center, dist_m| {
            let dist_m = (dist_m - DISC_PAD_M).max(0.0);
            items[bucket_of(dist_m)].push(Item {
                dist_m,
                id: id | BLOCK_KIND,
                center,
            });
        });
    }
    let range_reach = range_max_m + DISC_PAD_M;
    let box_reach_m = boxes.max_reach_m + DISC_PAD_M;
    let cell_half_m = 0.5 * boxes.grid.cell_m();
    if direct {
        // Likewise the few boxes in a short range.
        boxes.for_each_near(origin, range_max_m, skip_box, |j, b| {
            if box_seen[j as usize] == generation
                || frame.disc_behind(b.pose.translation(), boxes.reach_m[j as usize] + DISC_PAD_M)
            {
                return;
            }
            for s in facing_edges(&boxes.edges[j as usize], origin) {
                if let Some(c) = frame.candidate(s, j | BOX_KIND) {
                    stats.segments += 1;
                    pending[bucket_of(c.dist_m)].push(c);
                }
            }
        });
    } else {
        boxes
            .grid
            .for_each_cell_near(origin, range_max_m + box_reach_m, |cell, center| {
                let dist_m = square_distance2(center, cell_half_m, origin).sqrt() - box_reach_m;
                if dist_m <= range_reach {
                    let dist_m = dist_m.max(0.0);
                    items[bucket_of(dist_m)].push(Item {
                        dist_m,
                        id: cell | CELL_KIND,
                        center,
                    });
                }
            });
    }
    let block_radius_m = world.block_half_diagonal_m() + DISC_PAD_M;
    let cell_radius_m = boxes.grid.cell_m() * core::f32::consts::FRAC_1_SQRT_2 + box_reach_m;
    for k in 0..DIST_BUCKETS {
        if items[k].is_empty() && pending[k].is_empty() {
            continue;
        }
        // Early stop: every beam is already closer than anything left (every item and
        // candidate from here on is at least this far).
        if !buffer.any_beam_deeper(k as Real * bucket_m * (1.0 - CULL_SLACK)) {
            break;
        }
        loop {
            // Sweep the candidates first, so that the items are tested against them.
            if let Some(c) = pending[k].pop() {
                sweep_into(&mut buffer, &c, stats, swept);
                continue;
            }
            let Some(it) = items[k].pop() else {
                break;
            };
            stats.items += 1;
            let id = it.id & !KIND_BITS;
            let kind = it.id & KIND_BITS;
            if kind == CELL_KIND {
                // A cell of one box is not worth testing whole.
                let cell_boxes = boxes.grid.cell_items(id);
                if cell_boxes.len() <= 1
                    || buffer.disc_visible(frame.to_sensor(it.center), cell_radius_m, it.dist_m)
                {
                    stats.items_visible += 1;
                    for &j in cell_boxes {
                        let b = &boxes.boxes[j as usize];
                        let dist_m =
                            (b.pose.translation() - origin).length() - boxes.reach_m[j as usize];
                        if Some(j as usize) != skip_box
                            && box_seen[j as usize] != generation
                            && dist_m <= range_reach
                        {
                            let dist_m = (dist_m - DISC_PAD_M).max(0.0);
                            items[bucket_of(dist_m).max(k)].push(Item {
                                dist_m,
                                id: j | BOX_KIND,
                                center: b.pose.translation(),
                            });
                        }
                    }
                }
            } else if kind == BOX_KIND {
                let center = frame.to_sensor(it.center);
                let radius_m = boxes.reach_m[id as usize] + DISC_PAD_M;
                if buffer.disc_visible(center, radius_m, it.dist_m) {
                    stats.items_visible += 1;
                    for s in facing_edges(&boxes.edges[id as usize], origin) {
                        if let Some(c) = frame.candidate(s, id | BOX_KIND) {
                            stats.segments += 1;
                            let at = bucket_of(c.dist_m);
                            sweep_or_defer(c, at, k, &mut buffer, pending, stats, swept);
                        }
                    }
                }
            } else if kind == BLOCK_KIND {
                let center = frame.to_sensor(it.center);
                if buffer.disc_visible(center, block_radius_m, it.dist_m) {
                    stats.items_visible += 1;
                    world.for_each_bin_in_block(id, origin, range_max_m, |bin, center, dist_m| {
                        let dist_m = (dist_m - DISC_PAD_M).max(0.0);
                        items[bucket_of(dist_m).max(k)].push(Item {
                            dist_m,
                            id: bin,
                            center,
                        });
                    });
                }
            } else {
                // A bin of one or two walls, or one next to the sensor, is not worth testing
                // whole: its walls' own tests cost no more.
                let walls = world.bin_segments(id);
                if walls.len() <= 2
                    || it.dist_m < BIN_M
                    || buffer.disc_visible(frame.to_sensor(it.center), bin_radius_m, it.dist_m)
                {
                    stats.items_visible += 1;
                    for &s in walls {
                        if !first_visit(&mut seen[s as usize], generation) {
                            continue;
                        }
                        if let Some(c) = frame.candidate(&world.segments[s as usize], s) {
                            stats.segments += 1;
                            let at = bucket_of(c.dist_m);
                            sweep_or_defer(c, at, k, &mut buffer, pending, stats, swept);
                        }
                    }
                }
            }
        }
    }
    // What this scan swept is the next one's hint (and the old hint's buffer is reused).
    if let Some(hint) = hint {
        core::mem::swap(&mut hint.ids, swept);
    }
}

/// True the first time in a scan that the item with mark `mark` is visited (marking it so):
/// a wall listed in several bins, or taken from the hint, is taken once; so is a box.
#[inline(always)]
fn first_visit(mark: &mut u32, generation: u32) -> bool {
    let first = *mark != generation;
    *mark = generation;
    first
}

/// A candidate found while bucket `k` is processed, `at` its own bucket: one of this bucket
/// (or a nearer one) is swept at once, one farther away waits for its bucket.
#[inline(always)]
fn sweep_or_defer(
    c: Candidate,
    at: usize,
    k: usize,
    buffer: &mut DepthBuffer<'_>,
    pending: &mut [Vec<Candidate>],
    stats: &mut ScanStats,
    swept: &mut Vec<u32>,
) {
    if at > k {
        pending[at].push(c);
    } else {
        sweep_into(buffer, &c, stats, swept);
    }
}

/// Sweeps candidate `c` into the depth buffer; when it was not culled, counts it and records
/// it for the next scan's hint.
#[inline(always)]
fn sweep_into(
    buffer: &mut DepthBuffer<'_>,
    c: &Candidate,
    stats: &mut ScanStats,
    swept: &mut Vec<u32>,
) {
    if buffer.sweep(c) {
        stats.segments_swept += 1;
        swept.push(c.id);
    }
}

/// The exact ray-segment test of one beam: lowers `depth_m` to the hit distance when the beam
/// along `dir` meets the segment `ra + u e` (`u` in `[0, 1]`, with 1e-6 of slack) closer.
#[inline]
fn exact_hit(ra: Vec2, e: Vec2, dir: Vec2, depth_m: &mut Real) {
    let denom = dir.perp_dot(e);
    if denom.abs() < 1e-12 {
        return;
    }
    // origin + t d = a + u e  =>  t = (ra x e) / (d x e), u = (ra x d) / (d x e)
    let t = ra.perp_dot(e) / denom;
    let u = ra.perp_dot(dir) / denom;
    if t > 0.0 && (-1e-6..=1.0 + 1e-6).contains(&u) && t < *depth_m {
        *depth_m = t;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f32::consts::PI;

    fn square_room(half: Real) -> StaticWorld {
        let c = [
            Vec2::new(-half, -half),
            Vec2::new(half, -half),
            Vec2::new(half, half),
            Vec2::new(-half, half),
        ];
        StaticWorld::new((0..4).map(|i| Segment::new(c[i], c[(i + 1) % 4])).collect())
    }

    #[test]
    fn sweep_matches_parry_ray_cast_everywhere() {
        // A room with an inner pillar and a diagonal wall.
        let mut segs = square_room(5.0).segments().to_vec();
        segs.extend(rectangle_segments(
            &Pose2::new(1.0, 1.5, 0.3),
            Vec2::new(0.5, 0.8),
        ));
        segs.push(Segment::new(Vec2::new(-4.0, -1.0), Vec2::new(-1.0, -4.0)));
        let world = StaticWorld::new(segs);
        let pattern = BeamPattern::new(-135f32.to_radians(), 135f32.to_radians(), 1081);
        let mut scratch = ScanScratch::default();
        let mut ranges = Vec::new();
        for (k, pose) in [
            Pose2::new(0.1, 0.23, 0.05),
            Pose2::new(-2.0, 3.0, 2.0),
            Pose2::new(3.9, -4.2, -PI),
        ]
        .iter()
        .enumerate()
        {
            cast_scan(
                Occluders::walls(&world),
                pose,
                &pattern,
                30.0,
                &mut scratch,
                &mut ranges,
            );
            for (i, r) in ranges.iter().enumerate() {
                let dir = pose.rotate_vector(pattern.dirs_in_sensor()[i]);
                let reference = world
                    .cast_ray_parry(pose.translation(), dir, 30.0)
                    .unwrap_or(Real::INFINITY);
                assert!(
                    (r - reference).abs() < 1e-3,
                    "pose {k} beam {i}: sweep {r} parry {reference}"
                );
            }
        }
    }

    #[test]
    fn fast_atan2_is_within_its_error_bound() {
        let mut worst = 0.0f64;
        for i in 0..20_000 {
            let a = i as f64 / 20_000.0 * std::f64::consts::TAU - std::f64::consts::PI;
            for r in [1e-3f64, 0.7, 31.0] {
                let (y, x) = ((a.sin() * r) as Real, (a.cos() * r) as Real);
                let reference = (y as f64).atan2(x as f64);
                let mut err = (fast_atan2(y, x) as f64 - reference).abs();
                if err > std::f64::consts::PI {
                    err = std::f64::consts::TAU - err; // -PI and PI are the same direction
                }
                worst = worst.max(err);
            }
        }
        assert!(worst < 1e-5, "fast_atan2 error {worst:e} rad");
        assert_eq!(fast_atan2(0.0, 0.0), 0.0);
    }

    #[test]
    fn branch_free_atan2_equals_the_branching_one_bit_for_bit() {
        // The earlier form of `fast_atan2`, with branches: the masks must not change a bit.
        fn branching(y: Real, x: Real) -> Real {
            use core::f32::consts::{FRAC_PI_2, PI};
            let (ax, ay) = (x.abs(), y.abs());
            let (num, den) = if ay > ax { (ax, ay) } else { (ay, ax) };
            if den == 0.0 {
                return 0.0;
            }
            let z = num / den;
            let z2 = z * z;
            let mut r = z
                * (0.999_977_26
                    + z2 * (-0.332_623_47
                        + z2 * (0.193_543_46
                            + z2 * (-0.116_432_87 + z2 * (0.052_653_32 + z2 * -0.011_721_2)))));
            if ay > ax {
                r = FRAC_PI_2 - r;
            }
            if x < 0.0 {
                r = PI - r;
            }
            if y < 0.0 { -r } else { r }
        }
        let mut rng = crate::rng::RngStream::from_seed(11);
        let mut values: Vec<Real> = vec![0.0, -0.0, 1.0, -1.0, 1e-30, -1e-30, 30.0, -30.0];
        values.extend((0..400).map(|_| rng.uniform_range(-40.0, 40.0) as Real));
        for &y in &values {
            for &x in &values {
                assert_eq!(
                    fast_atan2(y, x).to_bits(),
                    branching(y, x).to_bits(),
                    "atan2({y}, {x})"
                );
            }
        }
        // The two-lane form, with every pair of points of a grid.
        let points: Vec<Vec2> = values
            .iter()
            .step_by(7)
            .flat_map(|&y| values.iter().step_by(5).map(move |&x| Vec2::new(x, y)))
            .collect();
        for (i, &p) in points.iter().enumerate() {
            let q = points[(i * 7919 + 13) % points.len()];
            let (a, b) = fast_atan2_pair(p, q);
            assert_eq!(a.to_bits(), fast_atan2(p.y, p.x).to_bits(), "atan2 of {p}");
            assert_eq!(b.to_bits(), fast_atan2(q.y, q.x).to_bits(), "atan2 of {q}");
        }
    }

    #[test]
    fn lane_maximum_equals_a_running_maximum() {
        let mut rng = crate::rng::RngStream::from_seed(5);
        for len in 0..70 {
            let depths: Vec<Real> = (0..len)
                .map(|_| rng.uniform_range(0.0, 30.0) as Real)
                .collect();
            let running = depths.iter().fold(0.0, |m: Real, &d| m.max(d));
            assert_eq!(
                max_depth(&depths).to_bits(),
                running.to_bits(),
                "{len} depths"
            );
        }
    }

    /// The range of every beam by testing every segment exactly (no culling, no fast path),
    /// in the same sensor frame as `cast_scan`.
    fn brute_force_scan(
        segments: &[Segment],
        pose: &Pose2,
        pattern: &BeamPattern,
        range_max_m: Real,
    ) -> Vec<Real> {
        let origin = pose.translation();
        let (sin, cos) = pose.theta.sin_cos();
        let to_sensor = |p: Vec2| {
            let d = p - origin;
            Vec2::new(cos * d.x + sin * d.y, cos * d.y - sin * d.x)
        };
        pattern
            .dirs_in_sensor
            .iter()
            .map(|d| {
                let mut r = range_max_m.next_up();
                for s in segments {
                    let ra = to_sensor(s.a);
                    let rb = to_sensor(s.b);
                    if ra.perp_dot(rb).abs() >= 1e-12 {
                        exact_hit(ra, rb - ra, *d, &mut r);
                    }
                }
                if r > range_max_m { Real::INFINITY } else { r }
            })
            .collect()
    }

    /// Compares `cast_scan` bit for bit with the brute-force scan (walls plus the boxes'
    /// facing edges) from `poses` random poses in the square of half side `half_m`, for
    /// full circles (the seam), 270 degrees, half turns and narrow patterns.
    fn assert_sweep_is_exact(
        segs: Vec<Segment>,
        boxes: &[BoxObstacle],
        half_m: f64,
        seed: u64,
    ) -> (ScanStats, ScanStats) {
        let world = StaticWorld::new(segs);
        let box_set = BoxSet::new(boxes.to_vec());
        let patterns = [
            BeamPattern::new(-135f32.to_radians(), 135f32.to_radians(), 1081),
            BeamPattern::new(-PI, PI, 720),
            BeamPattern::new(0.0, core::f32::consts::TAU * 719.0 / 720.0, 720),
            BeamPattern::new(-0.1, 0.1, 7),
            BeamPattern::new(-90f32.to_radians(), 90f32.to_radians(), 180),
            BeamPattern::new(0.3, 0.3, 1),
        ];
        let mut rng = crate::rng::RngStream::from_seed(seed);
        let mut scratch = ScanScratch::default();
        let mut hinted_scratch: [ScanScratch; 3] = Default::default();
        let mut ranges = Vec::new();
        let mut hinted = Vec::new();
        let mut other_ranges = Vec::new();
        // The hint a scan 30 cm and 0.1 rad away left (what a moving robot's next scan gets),
        // one left by the previous case (from anywhere), and one of random indices, some out
        // of range or the skipped box.
        let mut near_hint = ScanHint::default();
        let mut foreign_hint = ScanHint::default();
        for k in 0..120 {
            let pose = Pose2::new(
                rng.uniform_range(-half_m, half_m) as Real,
                rng.uniform_range(-half_m, half_m) as Real,
                rng.uniform_range(-7.0, 7.0) as Real,
            );
            // Every pattern with every range (and from inside a box or not).
            let pattern = &patterns[(k / 3) % patterns.len()];
            let range = [30.0, 8.0, 3.5][k % 3];
            // Every third scan is cast from inside the first box, skipping it.
            let (pose, skip) = if k % 3 == 1 && !boxes.is_empty() {
                (
                    Pose2 {
                        theta: pose.theta,
                        ..boxes[0].pose
                    },
                    Some(0),
                )
            } else {
                (pose, None)
            };
            let occluders = Occluders {
                walls: &world,
                boxes: &box_set,
                skip_box: skip,
            };
            cast_scan(occluders, &pose, pattern, range, &mut scratch, &mut ranges);
            let before = Pose2::new(pose.x - 0.3, pose.y + 0.1, pose.theta - 0.1);
            let mut other = ScanScratch::default();
            cast_scan_hinted(
                occluders,
                &before,
                pattern,
                range,
                &mut other,
                Some(&mut near_hint),
                &mut other_ranges,
            );
            let mut random_hint = ScanHint {
                ids: (0..40)
                    .map(|_| {
                        let box_id = (rng.uniform() * (boxes.len() + 2) as f64) as u32;
                        let wall_id = (rng.uniform() * (world.segments().len() + 5) as f64) as u32;
                        if rng.uniform() < 0.3 {
                            box_id | BOX_KIND
                        } else {
                            wall_id
                        }
                    })
                    .collect(),
            };
            let mut hinted_cases = [
                ("near", &mut near_hint),
                ("foreign", &mut foreign_hint),
                ("random", &mut random_hint),
            ];
            for ((what, hint), scratch) in hinted_cases.iter_mut().zip(&mut hinted_scratch) {
                cast_scan_hinted(
                    occluders,
                    &pose,
                    pattern,
                    range,
                    scratch,
                    Some(hint),
                    &mut hinted,
                );
                assert_eq!(
                    ranges.iter().map(|r| r.to_bits()).collect::<Vec<_>>(),
                    hinted.iter().map(|r| r.to_bits()).collect::<Vec<_>>(),
                    "case {k}: the {what} hint changed a range"
                );
            }
            let mut all = world.segments().to_vec();
            all.extend(
                boxes
                    .iter()
                    .enumerate()
                    .filter(|(j, _)| Some(*j) != skip)
                    .flat_map(|(_, b)| {
                        let edges = rectangle_segments(&b.pose, b.half_extents_m);
                        facing_edges(&edges, pose.translation())
                            .copied()
                            .collect::<Vec<_>>()
                    }),
            );
            let reference = brute_force_scan(&all, &pose, pattern, range);
            for (i, (r, b)) in ranges.iter().zip(&reference).enumerate() {
                assert_eq!(
                    r.to_bits(),
                    b.to_bits(),
                    "case {k} beam {i}: sweep {r} exact {b}"
                );
            }
        }
        (scratch.stats, hinted_scratch[0].stats)
    }

    /// `count` robot-sized boxes at random poses in the square of half side `half_m`.
    fn random_boxes(count: usize, half_m: f64, seed: u64) -> Vec<BoxObstacle> {
        let mut rng = crate::rng::RngStream::from_seed(seed);
        (0..count)
            .map(|_| BoxObstacle {
                pose: Pose2::new(
                    rng.uniform_range(-half_m, half_m) as Real,
                    rng.uniform_range(-half_m, half_m) as Real,
                    rng.uniform_range(-3.2, 3.2) as Real,
                ),
                half_extents_m: Vec2::new(0.5, 0.3),
            })
            .collect()
    }

    #[test]
    fn sweep_equals_brute_force_bit_for_bit() {
        // Random clutter in one room (many hidden segments, so the culling is exercised).
        let mut rng = crate::rng::RngStream::from_seed(11);
        let mut u = |lo: f64, hi: f64| rng.uniform_range(lo, hi) as Real;
        let mut segs = square_room(12.0).segments().to_vec();
        for _ in 0..300 {
            let a = Vec2::new(u(-12.0, 12.0), u(-12.0, 12.0));
            let b = a + Vec2::new(u(-2.0, 2.0), u(-2.0, 2.0));
            segs.push(Segment::new(a, b));
        }
        assert_sweep_is_exact(segs, &random_boxes(20, 10.0, 12), 11.0, 13);
    }

    #[test]
    fn a_half_turn_pattern_culls_what_is_behind_it() {
        // -90..90 degrees spans a little more than PI in f32; its back is still culled.
        let pattern = BeamPattern::new(-90f32.to_radians(), 90f32.to_radians(), 180);
        let frame = SensorFrame::new(&Pose2::IDENTITY, &pattern, 8.0);
        let back = frame.behind.expect("a half-turn pattern has a back");
        assert!((back - Vec2::new(-1.0, 0.0)).length() < 1e-6, "{back}");
        let behind = Segment::new(Vec2::new(-1.0, -2.0), Vec2::new(-1.0, 2.0));
        assert!(frame.candidate(&behind, 0).is_none());
        let beside = Segment::new(Vec2::new(-1.0, 1.0), Vec2::new(1.0, 1.0));
        assert!(frame.candidate(&beside, 0).is_some());
        let wider = BeamPattern::new(-91f32.to_radians(), 91f32.to_radians(), 180);
        assert!(
            SensorFrame::new(&Pose2::IDENTITY, &wider, 8.0)
                .behind
                .is_none()
        );
    }

    #[test]
    fn a_hint_is_what_the_scan_swept() {
        let world = square_room(5.0);
        let pattern = BeamPattern::new(-PI, PI * 0.999, 360);
        let (mut scratch, mut ranges, mut hint) =
            (ScanScratch::default(), Vec::new(), ScanHint::default());
        let occluders = Occluders::walls(&world);
        let mut cast = |scratch: &mut ScanScratch, hint: &mut ScanHint| {
            let origin = Pose2::IDENTITY;
            cast_scan_hinted(
                occluders,
                &origin,
                &pattern,
                30.0,
                scratch,
                Some(hint),
                &mut ranges,
            );
        };
        cast(&mut scratch, &mut hint);
        // From the middle of a square room every wall is in view, and nothing else is there.
        let mut ids = hint.ids.clone();
        ids.sort_unstable();
        assert_eq!(ids, [0, 1, 2, 3]);
        assert_eq!(scratch.stats.segments_swept, 4);
        // Swept first from the hint, each wall is taken once, not again from the index.
        cast(&mut scratch, &mut hint);
        assert_eq!(scratch.stats.segments, 8);
        assert_eq!(hint.len(), 4);
    }

    #[test]
    fn sweep_culls_exactly_across_a_large_floor() {
        // A 120 m floor of 6 m rooms with door gaps, long corridors and clutter, larger than
        // the LiDAR's range, and a crowd of boxes: bins and boxes are culled whole here.
        let mut rng = crate::rng::RngStream::from_seed(21);
        let mut segs = square_room(60.0).segments().to_vec();
        for i in -9..=9 {
            let c = i as Real * 6.0;
            for j in -10..10 {
                let (lo, hi) = (j as Real * 6.0, (j + 1) as Real * 6.0);
                // A wall along x = c and one along y = c, each with a door gap most of the
                // time; every third line is a corridor edge with long open stretches.
                let door = rng.uniform_range(1.0, 4.0) as Real;
                if rng.uniform() < 0.8 {
                    segs.push(Segment::new(Vec2::new(c, lo), Vec2::new(c, lo + door)));
                    segs.push(Segment::new(
                        Vec2::new(c, lo + door + 1.0),
                        Vec2::new(c, hi),
                    ));
                }
                if i % 3 != 0 || rng.uniform() < 0.5 {
                    segs.push(Segment::new(Vec2::new(lo, c), Vec2::new(lo + door, c)));
                    segs.push(Segment::new(
                        Vec2::new(lo + door + 1.0, c),
                        Vec2::new(hi, c),
                    ));
                }
            }
        }
        for _ in 0..400 {
            let a = Vec2::new(
                rng.uniform_range(-60.0, 60.0) as Real,
                rng.uniform_range(-60.0, 60.0) as Real,
            );
            let d = Vec2::new(
                rng.uniform_range(-1.0, 1.0) as Real,
                rng.uniform_range(-1.0, 1.0) as Real,
            );
            segs.push(Segment::new(a, a + d));
        }
        let (stats, hinted) = assert_sweep_is_exact(segs, &random_boxes(600, 58.0, 22), 58.0, 23);
        // And the culling works: a good share of the blocks, bins, cells and boxes in range
        // is skipped whole (a third here, through the many doors), and most walls taken are
        // hidden.
        assert!(stats.items_visible * 4 < stats.items * 3, "{stats:?}");
        assert!(stats.segments_swept * 3 < stats.segments * 2, "{stats:?}");
        // A hint from a nearby pose culls more: fewer blocks, bins and boxes are opened (at
        // the price of sweeping the hinted walls that are no longer in view).
        assert!(
            hinted.items_visible < stats.items_visible,
            "{hinted:?} vs {stats:?}"
        );
    }

    #[test]
    fn out_of_range_is_infinite_and_boxes_occlude() {
        let world = square_room(5.0);
        let pattern = BeamPattern::new(-0.1, 0.1, 3);
        let mut scratch = ScanScratch::default();
        let mut ranges = Vec::new();
        cast_scan(
            Occluders::walls(&world),
            &Pose2::IDENTITY,
            &pattern,
            3.0,
            &mut scratch,
            &mut ranges,
        );
        assert!(ranges.iter().all(|r| r.is_infinite()), "{ranges:?}");
        let blocker = BoxSet::new(vec![BoxObstacle {
            pose: Pose2::new(1.5, 0.0, 0.0),
            half_extents_m: Vec2::new(0.5, 1.0),
        }]);
        cast_scan(
            Occluders {
                walls: &world,
                boxes: &blocker,
                skip_box: None,
            },
            &Pose2::IDENTITY,
            &pattern,
            3.0,
            &mut scratch,
            &mut ranges,
        );
        assert!((ranges[1] - 1.0).abs() < 1e-5, "{ranges:?}");
    }

    #[test]
    fn binned_collision_check_agrees_with_parry() {
        let mut rng = crate::rng::RngStream::from_seed(17);
        let mut u = |lo: f64, hi: f64| rng.uniform_range(lo, hi) as Real;
        let mut segs = square_room(10.0).segments().to_vec();
        for _ in 0..200 {
            let a = Vec2::new(u(-10.0, 10.0), u(-10.0, 10.0));
            segs.push(Segment::new(a, a + Vec2::new(u(-1.5, 1.5), u(-1.5, 1.5))));
        }
        let world = StaticWorld::new(segs);
        let polyline = world.polyline.as_ref().expect("walls");
        let mut hits = 0;
        for k in 0..5000 {
            let pose = Pose2::new(u(-11.0, 11.0), u(-11.0, 11.0), u(-3.2, 3.2));
            let half = Vec2::new(u(0.05, 0.6), u(0.05, 0.4));
            let reference = StaticWorld::polyline_touches_rectangle(polyline, &pose, half);
            assert_eq!(
                world.collides_rectangle(&pose, half),
                reference,
                "pose {k}: {pose:?}"
            );
            hits += reference as usize;
        }
        assert!(
            (500..4500).contains(&hits),
            "both outcomes exercised: {hits}"
        );
    }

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
