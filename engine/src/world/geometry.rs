//! The static world and its index: wall segments, rectangles, the binned [`StaticWorld`] (for
//! culling and collision) and the boxes (other robots) that block beams, binned in a [`BoxSet`].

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

/// Side of the square bins of the segment index, metres.
pub(super) const BIN_M: Real = 4.0;

/// Bins per side of a block, the coarse level of the index that the ray casting culls first.
const BLOCK_BINS: usize = 4;

/// The static world: wall segments with a uniform-bin index for culling, a parry2d polyline for
/// collision, and the axis-aligned bounds.
pub struct StaticWorld {
    pub(super) segments: Vec<Segment>,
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
    pub(super) fn for_each_bin_near(
        &self,
        center: Vec2,
        radius_m: Real,
        mut visit: impl FnMut(u32, Vec2),
    ) {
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
    pub(super) fn covers_all_bins(&self, center: Vec2, radius_m: Real) -> bool {
        self.bins_around(center, radius_m)
            .is_some_and(|(x0, y0, x1, y1)| {
                (x1 - x0 + 1) * (y1 - y0 + 1) >= self.bins_w * self.bins_h
            })
    }

    /// Calls `visit(block, block centre, distance)` for each block of bins holding walls whose
    /// square comes within `radius_m` of `center`, with the distance from `center` to the
    /// square (0 inside).
    pub(super) fn for_each_block_near(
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
    pub(super) fn for_each_bin_in_block(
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
    pub(super) fn block_half_diagonal_m(&self) -> Real {
        BIN_M * BLOCK_BINS as Real * core::f32::consts::FRAC_1_SQRT_2
    }

    /// The segments listed in bin `b` (those whose bounding box overlaps it).
    #[inline]
    pub(super) fn bin_segments(&self, b: u32) -> &[u32] {
        let b = b as usize;
        &self.bin_items[self.bin_start[b] as usize..self.bin_start[b + 1] as usize]
    }

    /// Half the diagonal of a bin, metres.
    pub(super) fn bin_half_diagonal_m(&self) -> Real {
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
}

/// The squared distance from `point` to the axis-aligned square of half side `half_m` around
/// `center` (0 inside).
#[inline]
pub(super) fn square_distance2(center: Vec2, half_m: Real, point: Vec2) -> Real {
    ((center - point).abs() - Vec2::splat(half_m))
        .max(Vec2::ZERO)
        .length_squared()
}

/// Absolute padding of the discs that bound bins and boxes, metres: far more than the
/// rounding of their corners or the 1e-6 end slack of the ray-segment test on long walls.
pub(super) const DISC_PAD_M: Real = 1e-3;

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
    pub(super) boxes: Vec<BoxObstacle>,
    /// Each box's edges, counter-clockwise (computed once, not for every scan that meets it).
    pub(super) edges: Vec<[Segment; 4]>,
    /// Each box's half diagonal, metres.
    pub(super) reach_m: Vec<Real>,
    pub(super) grid: crate::spatial::PointGrid,
    /// The largest half diagonal of any box, metres.
    pub(super) max_reach_m: Real,
}

impl Default for BoxSet {
    fn default() -> Self {
        Self::new(Vec::new())
    }
}

impl BoxSet {
    /// Bins `boxes` by their centres, in cells for scans of any range.
    pub fn new(boxes: Vec<BoxObstacle>) -> Self {
        Self::with_cell_m(boxes, BOX_CELL_M)
    }

    /// Bins `boxes` for scans that reach no farther than `range_m`: a short range (whose
    /// boxes the ray casting takes one by one) gets cells of a quarter of it, at least 1 m, so
    /// that a scan in a dense crowd looks at the boxes of a few small cells around it instead
    /// of the hundreds in a 12 m cell; a long range gets the cells it culls whole. The cells
    /// change how fast a scan is, never a range.
    pub fn for_range(boxes: Vec<BoxObstacle>, range_m: Real) -> Self {
        let cell_m = if range_m <= super::sweep::DIRECT_RANGE_M {
            (0.25 * range_m).clamp(1.0, BOX_CELL_M)
        } else {
            BOX_CELL_M
        };
        Self::with_cell_m(boxes, cell_m)
    }

    fn with_cell_m(boxes: Vec<BoxObstacle>, cell_m: Real) -> Self {
        let grid =
            crate::spatial::PointGrid::new(boxes.iter().map(|b| b.pose.translation()), cell_m);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::fixtures::cluttered_room;

    #[test]
    fn binned_collision_check_agrees_with_parry() {
        let mut rng = crate::rng::RngStream::from_seed(17);
        let world = StaticWorld::new(cluttered_room(10.0, 200, 1.5, &mut rng));
        let mut u = |lo: f64, hi: f64| rng.uniform_range(lo, hi) as Real;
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
}
