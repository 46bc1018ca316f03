//! A uniform grid over points (robot positions), rebuilt every tick by one counting sort:
//! flat arrays instead of a hash map of vectors, and a square query is one slice per row.

use crate::math::{Real, Vec2};

/// Points binned into square cells covering their bounding box. Cells hold point indices in
/// increasing order.
#[derive(Clone, Debug)]
pub struct PointGrid {
    origin_m: Vec2,
    cell_m: Real,
    width: usize,
    height: usize,
    /// `cell_start[c]..cell_start[c + 1]` are the items of cell `c` (row-major).
    cell_start: Vec<u32>,
    items: Vec<u32>,
}

impl PointGrid {
    /// Bins `points` (indexed in iteration order) into cells of side `cell_m` metres, widened
    /// when the points are so spread out that the grid would have many more cells than points.
    /// A non-finite point lands in an arbitrary cell (queries filter by distance anyway).
    pub fn new(points: impl IntoIterator<Item = Vec2> + Clone, cell_m: Real) -> Self {
        let (mut lo, mut hi) = (Vec2::splat(Real::MAX), Vec2::splat(Real::MIN));
        let mut count = 0usize;
        for p in points.clone() {
            lo = lo.min(p);
            hi = hi.max(p);
            count += 1;
        }
        if count == 0 || !(lo.is_finite() && hi.is_finite()) {
            lo = Vec2::ZERO;
            hi = Vec2::ZERO;
        }
        let mut cell_m = cell_m.max(1e-3);
        let cells_for = |cell_m: Real| {
            let size = (hi - lo) / cell_m;
            (size.x as usize + 1, size.y as usize + 1)
        };
        let mut dims = cells_for(cell_m);
        while dims.0 * dims.1 > 4 * count + 64 {
            cell_m *= 2.0;
            dims = cells_for(cell_m);
        }
        let (width, height) = dims;
        let cell_of = |p: Vec2| {
            let c = (p - lo) / cell_m;
            let x = (c.x as usize).min(width - 1);
            let y = (c.y as usize).min(height - 1);
            y * width + x
        };
        let mut cell_start = vec![0u32; width * height + 1];
        for p in points.clone() {
            cell_start[cell_of(p) + 1] += 1;
        }
        for c in 1..cell_start.len() {
            cell_start[c] += cell_start[c - 1];
        }
        let mut fill = cell_start.clone();
        let mut items = vec![0u32; count];
        for (i, p) in points.into_iter().enumerate() {
            let c = cell_of(p);
            items[fill[c] as usize] = i as u32;
            fill[c] += 1;
        }
        Self {
            origin_m: lo,
            cell_m,
            width,
            height,
            cell_start,
            items,
        }
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.items.len()
    }

    /// True when there are no points.
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// The cells overlapping the square of half side `radius_m` around `center`.
    fn cells_around(&self, center: Vec2, radius_m: Real) -> Option<(usize, usize, usize, usize)> {
        cell_rect_around(
            center,
            radius_m,
            self.origin_m,
            self.cell_m,
            self.width,
            self.height,
        )
    }

    /// Calls `visit` with the index of every point in the cells overlapping the square of half
    /// side `radius_m` around `center` (a superset of the points within `radius_m`), cell by
    /// cell, row by row: not sorted by index.
    pub fn for_each_near_unsorted(&self, center: Vec2, radius_m: Real, mut visit: impl FnMut(u32)) {
        if self.items.is_empty() {
            return;
        }
        let Some((x0, y0, x1, y1)) = self.cells_around(center, radius_m) else {
            return;
        };
        for y in y0..=y1 {
            let row = y * self.width;
            let start = self.cell_start[row + x0] as usize;
            let end = self.cell_start[row + x1 + 1] as usize;
            self.items[start..end].iter().for_each(|&i| visit(i));
        }
    }
    /// Calls `visit(cell, centre)` for every occupied cell overlapping the square of half side
    /// `radius_m` around `center`.
    pub fn for_each_cell_near(
        &self,
        center: Vec2,
        radius_m: Real,
        mut visit: impl FnMut(u32, Vec2),
    ) {
        if self.items.is_empty() {
            return;
        }
        let Some((x0, y0, x1, y1)) = self.cells_around(center, radius_m) else {
            return;
        };
        for y in y0..=y1 {
            for x in x0..=x1 {
                let c = y * self.width + x;
                if self.cell_start[c] < self.cell_start[c + 1] {
                    let center = self.origin_m
                        + (Vec2::new(x as Real, y as Real) + Vec2::splat(0.5)) * self.cell_m;
                    visit(c as u32, center);
                }
            }
        }
    }

    /// The points of cell `cell`, in increasing order.
    pub fn cell_items(&self, cell: u32) -> &[u32] {
        let c = cell as usize;
        &self.items[self.cell_start[c] as usize..self.cell_start[c + 1] as usize]
    }

    /// Side of the cells, metres (possibly wider than asked, see [`PointGrid::new`]).
    pub fn cell_m(&self) -> Real {
        self.cell_m
    }
}

/// The cells of a `width` x `height` grid of square `cell_m` cells with its lower-left corner
/// at `origin_m` that overlap the square of half side `radius_m` around `center`, as inclusive
/// column and row ranges `(x0, y0, x1, y1)`; `None` when the square misses the grid or is not
/// finite.
pub fn cell_rect_around(
    center: Vec2,
    radius_m: Real,
    origin_m: Vec2,
    cell_m: Real,
    width: usize,
    height: usize,
) -> Option<(usize, usize, usize, usize)> {
    // In cell units, not floored: a value below 0 floors below 0, and the conversion of one
    // at or above 0 truncates, which is its floor (and `floor` is a libm call on baseline
    // x86-64, in a function every neighbour query calls).
    let lo = (center - Vec2::splat(radius_m) - origin_m) / cell_m;
    let hi = (center + Vec2::splat(radius_m) - origin_m) / cell_m;
    if !(lo.is_finite() && hi.is_finite()) || hi.x < 0.0 || hi.y < 0.0 || width == 0 || height == 0
    {
        return None;
    }
    let x0 = lo.x.max(0.0) as usize;
    let y0 = lo.y.max(0.0) as usize;
    let x1 = (hi.x as usize).min(width - 1);
    let y1 = (hi.y as usize).min(height - 1);
    (x0 <= x1 && y0 <= y1).then_some((x0, y0, x1, y1))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cell_rectangles_equal_the_floored_ones() {
        let floored = |center: Vec2,
                       radius_m: Real,
                       origin_m: Vec2,
                       cell_m: Real,
                       w: usize,
                       h: usize| {
            let lo = ((center - Vec2::splat(radius_m) - origin_m) / cell_m).floor();
            let hi = ((center + Vec2::splat(radius_m) - origin_m) / cell_m).floor();
            if !(lo.is_finite() && hi.is_finite()) || hi.x < 0.0 || hi.y < 0.0 || w == 0 || h == 0 {
                return None;
            }
            let (x0, y0) = (lo.x.max(0.0) as usize, lo.y.max(0.0) as usize);
            let (x1, y1) = ((hi.x as usize).min(w - 1), (hi.y as usize).min(h - 1));
            (x0 <= x1 && y0 <= y1).then_some((x0, y0, x1, y1))
        };
        let mut rng = crate::rng::RngStream::from_seed(8);
        let origin = Vec2::new(-3.0, 2.0);
        for _ in 0..20000 {
            let center = Vec2::new(
                rng.uniform_range(-40.0, 40.0) as Real,
                rng.uniform_range(-40.0, 40.0) as Real,
            );
            // Radii that put the square's edges on cell boundaries now and then.
            let radius = if rng.uniform() < 0.3 {
                (rng.uniform() * 8.0).round() as Real * 0.5
            } else {
                rng.uniform_range(0.0, 30.0) as Real
            };
            let (w, h) = (
                1 + (rng.uniform() * 30.0) as usize,
                (rng.uniform() * 30.0) as usize,
            );
            assert_eq!(
                cell_rect_around(center, radius, origin, 2.0, w, h),
                floored(center, radius, origin, 2.0, w, h),
                "{center} {radius} {w}x{h}"
            );
        }
        let nan = Vec2::new(Real::NAN, 0.0);
        assert_eq!(cell_rect_around(nan, 1.0, origin, 2.0, 4, 4), None);
        assert_eq!(
            cell_rect_around(Vec2::ZERO, Real::INFINITY, origin, 2.0, 4, 4),
            None
        );
    }

    #[test]
    fn square_queries_find_every_point_in_range() {
        let mut rng = crate::rng::RngStream::from_seed(5);
        let points: Vec<Vec2> = (0..500)
            .map(|_| {
                Vec2::new(
                    rng.uniform_range(-50.0, 90.0) as Real,
                    rng.uniform_range(-20.0, 30.0) as Real,
                )
            })
            .collect();
        let grid = PointGrid::new(points.iter().copied(), 2.0);
        assert_eq!(grid.len(), 500);
        for q in 0..100 {
            let center = points[q * 5] + Vec2::new(0.3, -0.7);
            let radius = [0.5, 3.0, 31.0][q % 3];
            let mut found = Vec::new();
            grid.for_each_near_unsorted(center, radius, |i| found.push(i));
            let mut sorted = found.clone();
            sorted.sort_unstable();
            sorted.dedup();
            assert_eq!(sorted.len(), found.len(), "each point once");
            for (i, p) in points.iter().enumerate() {
                if (*p - center).abs().max_element() <= radius {
                    assert!(
                        sorted.binary_search(&(i as u32)).is_ok(),
                        "query {q} misses {i}"
                    );
                }
            }
        }
        // Far-flung points widen the cells instead of allocating a huge grid.
        let sparse = PointGrid::new([Vec2::ZERO, Vec2::splat(1e6)], 2.0);
        assert!(
            sparse.cell_start.len() < 200,
            "{} cells",
            sparse.cell_start.len()
        );
        let mut found = Vec::new();
        sparse.for_each_near_unsorted(Vec2::splat(1e6), 1.0, |i| found.push(i));
        assert!(found.contains(&1));
    }
}
