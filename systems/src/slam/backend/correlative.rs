//! The loop-closure matcher: correlative scan matching over a search window by branch and bound
//! over a pyramid of max-pooled grids (Olson 2009, "Real-time correlative scan matching";
//! Hess et al. 2016, "Real-time loop closure in 2D LIDAR SLAM", section V).
//!
//! The score of a pose is the mean, over the scan's points, of the submap's occupancy
//! probability at the cell each point falls in. Level `h` of the pyramid holds, at each cell,
//! the largest probability of the `2^h x 2^h` cells starting there, so the score of a pose
//! evaluated on level `h` bounds the score of every pose whose offset lies in that square: a
//! branch whose bound is below the best score found so far is cut.

use rayon::prelude::*;
use rove_engine::math::{Real, Vec2, floor_i32};

/// A probability grid with its max-pooled levels.
#[derive(Clone, Debug)]
pub struct MatchGrid {
    /// Lower corner of cell (0, 0), metres (submap frame).
    origin_m: Vec2,
    cell_m: Real,
    width: usize,
    height: usize,
    /// `levels[h][y * width + x]`: the max over `[x, x + 2^h) x [y, y + 2^h)` of level 0,
    /// probabilities scaled to 0..=255.
    levels: Vec<Vec<u8>>,
}

/// One rotation's points, as cells of the grid at the search's zero offset.
#[derive(Clone, Debug, Default)]
struct RotatedCells {
    /// Row-major indices of the points that stay inside the grid at every offset searched.
    inside: Vec<u32>,
    /// The other points' cells `(x, y)`, checked at each offset.
    near_edge: Vec<(i32, i32)>,
}

/// A match found by [`MatchGrid::search`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CorrelativeMatch {
    /// The pose of the scan in the grid's frame: `(x, y, theta)`.
    pub x: Real,
    /// y, metres.
    pub y: Real,
    /// Heading, radians.
    pub theta: Real,
    /// Mean probability of the points at that pose, 0..1.
    pub score: Real,
    /// True when the pose lies on the edge of the search window (the best pose may be
    /// outside it).
    pub on_edge: bool,
}

/// The poses [`MatchGrid::second_best`] leaves out: within `radius_m` and `radius_rad` of
/// `around`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Exclusion {
    /// The match whose neighbourhood is left out.
    pub around: CorrelativeMatch,
    /// Translation radius, metres.
    pub radius_m: Real,
    /// Rotation radius, radians.
    pub radius_rad: Real,
}

/// The search window around the initial guess.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SearchWindow {
    /// Half width of the translation window, metres.
    pub linear_m: Real,
    /// Half width of the rotation window, radians.
    pub angular_rad: Real,
}

impl MatchGrid {
    /// From probabilities (0..1, row-major, `width x height` cells of `cell_m` from
    /// `origin_m`) with `depth` levels (1 = no pyramid).
    pub fn new(
        origin_m: Vec2,
        cell_m: Real,
        width: usize,
        height: usize,
        probabilities: &[Real],
        depth: usize,
    ) -> Self {
        assert_eq!(probabilities.len(), width * height);
        let base: Vec<u8> = probabilities
            .iter()
            .map(|p| (p.clamp(0.0, 1.0) * 255.0).round() as u8)
            .collect();
        let mut levels = vec![base];
        for h in 1..depth.max(1) {
            let prev = &levels[h - 1];
            let half = 1usize << (h - 1);
            // max over [x, x + 2^h) = max(prev[x], prev[x + 2^(h-1)]) in each direction (beyond
            // the grid counts as 0); rows on rayon tasks.
            let mut rows = vec![0u8; width * height];
            rows.par_chunks_mut(width)
                .zip(prev.par_chunks(width))
                .for_each(|(out, row)| {
                    let split = width.saturating_sub(half);
                    for ((o, a), b) in out[..split].iter_mut().zip(&row[..split]).zip(&row[half..])
                    {
                        *o = (*a).max(*b);
                    }
                    out[split..].copy_from_slice(&row[split..]);
                });
            let mut next = vec![0u8; width * height];
            next.par_chunks_mut(width).enumerate().for_each(|(y, out)| {
                let row = &rows[y * width..(y + 1) * width];
                if y + half < height {
                    let below = &rows[(y + half) * width..(y + half + 1) * width];
                    for ((o, a), b) in out.iter_mut().zip(row).zip(below) {
                        *o = (*a).max(*b);
                    }
                } else {
                    out.copy_from_slice(row);
                }
            });
            levels.push(next);
        }
        Self {
            origin_m,
            cell_m,
            width,
            height,
            levels,
        }
    }

    /// The grid's lower and upper corners, metres (grid frame).
    pub fn bounds_m(&self) -> (Vec2, Vec2) {
        let size = Vec2::new(self.width as Real, self.height as Real) * self.cell_m;
        (self.origin_m, self.origin_m + size)
    }

    /// Number of pyramid levels.
    pub fn depth(&self) -> usize {
        self.levels.len()
    }

    /// The sum of level `level` over a rotation's points shifted by `(dx, dy)` cells.
    fn score_at(&self, level: usize, cells: &RotatedCells, dx: i32, dy: i32) -> u32 {
        let grid = &self.levels[level];
        // Points inside the grid at every offset of the window: no bounds to check.
        let offset = dy as isize * self.width as isize + dx as isize;
        let mut sum = 0u32;
        for &i in &cells.inside {
            sum += grid[(i as isize + offset) as usize] as u32;
        }
        let (w, h) = (self.width as i32, self.height as i32);
        for &(cx, cy) in &cells.near_edge {
            let (x, y) = (cx + dx, cy + dy);
            // Cells left of or below the grid may still reach into it on coarse levels (the
            // pooled square starts at the cell), so only the far sides are hard limits.
            if x >= 0 && y >= 0 && x < w && y < h {
                sum += grid[(y * w + x) as usize] as u32;
            }
        }
        sum
    }

    /// The sums of [`MatchGrid::score_at`] at the four offsets `(dx, dy) + (0 | step, 0 | step)`
    /// (a branch's children), in one pass over the points: the same integers, with one read of
    /// each point's index for four gathers from nearby memory.
    fn score_at_quad(
        &self,
        level: usize,
        cells: &RotatedCells,
        dx: i32,
        dy: i32,
        step: i32,
    ) -> [u32; 4] {
        let grid = &self.levels[level];
        let w = self.width as isize;
        let offset = dy as isize * w + dx as isize;
        let (right, up) = (step as isize, step as isize * w);
        // `inside` points stay inside at every offset of the window and a child's beyond it.
        let mut sums = [0u32; 4];
        let (right, up) = (right as usize, up as usize);
        for &i in &cells.inside {
            // One range check for the four reads.
            let base = (i as isize + offset) as usize;
            let square = &grid[base..=base + up + right];
            sums[0] += square[0] as u32;
            sums[1] += square[right] as u32;
            sums[2] += square[up] as u32;
            sums[3] += square[up + right] as u32;
        }
        let (w, h) = (self.width as i32, self.height as i32);
        for &(cx, cy) in &cells.near_edge {
            for (k, (ox, oy)) in [(0, 0), (step, 0), (0, step), (step, step)]
                .into_iter()
                .enumerate()
            {
                let (x, y) = (cx + dx + ox, cy + dy + oy);
                if x >= 0 && y >= 0 && x < w && y < h {
                    sums[k] += grid[(y * w + x) as usize] as u32;
                }
            }
        }
        sums
    }

    /// A rotation's points as cells at the guess's translation, split by whether every offset
    /// from `-window` to `window + reach` cells (each way) keeps them inside the grid.
    fn rotated_cells(
        &self,
        cells: impl Iterator<Item = (i32, i32)>,
        window: i32,
        reach: i32,
    ) -> RotatedCells {
        let (w, h) = (self.width as i32, self.height as i32);
        let far = window + reach;
        let mut rotated = RotatedCells::default();
        for (cx, cy) in cells {
            if cx >= window && cy >= window && cx + far < w && cy + far < h {
                rotated.inside.push((cy * w + cx) as u32);
            } else {
                rotated.near_edge.push((cx, cy));
            }
        }
        rotated
    }

    /// The best pose of `points_in_sensor` within `window` around `(x, y, theta)` (grid frame)
    /// whose score is at least `min_score`; `None` when there is none. Exhaustive over the
    /// window at the grid's resolution and an angular step of one cell at the farthest point.
    pub fn search(
        &self,
        points_in_sensor: &[Vec2],
        guess: (Real, Real, Real),
        window: SearchWindow,
        min_score: Real,
    ) -> Option<CorrelativeMatch> {
        self.search_with(points_in_sensor, guess, window, min_score, None, false)
    }

    /// As [`MatchGrid::search`], but leaving out the poses near `exclude.around`: the best
    /// *other* match, to tell a unique match from one that slides (along a corridor, between
    /// alike rooms).
    pub fn second_best(
        &self,
        points_in_sensor: &[Vec2],
        guess: (Real, Real, Real),
        window: SearchWindow,
        min_score: Real,
        exclude: &Exclusion,
    ) -> Option<CorrelativeMatch> {
        self.search_with(
            points_in_sensor,
            guess,
            window,
            min_score,
            Some(exclude),
            false,
        )
    }

    /// Whether any pose outside `exclude` scores at least `min_score`: what
    /// [`MatchGrid::second_best`] finds, or not, without looking for the best of them (the
    /// search stops at the first).
    pub fn has_rival(
        &self,
        points_in_sensor: &[Vec2],
        guess: (Real, Real, Real),
        window: SearchWindow,
        min_score: Real,
        exclude: &Exclusion,
    ) -> bool {
        self.search_with(
            points_in_sensor,
            guess,
            window,
            min_score,
            Some(exclude),
            true,
        )
        .is_some()
    }

    /// The search; with `first_only`, the first pose found at or above `min_score` in the
    /// branch-and-bound order instead of the best.
    fn search_with(
        &self,
        points_in_sensor: &[Vec2],
        guess: (Real, Real, Real),
        window: SearchWindow,
        min_score: Real,
        exclude: Option<&Exclusion>,
        first_only: bool,
    ) -> Option<CorrelativeMatch> {
        if points_in_sensor.is_empty() {
            return None;
        }
        let max_range = points_in_sensor
            .iter()
            .map(|p| p.length())
            .fold(0.0, Real::max)
            .max(self.cell_m);
        // The angle that moves the farthest point by one cell (Hess et al., eq. 7).
        let step = (1.0 - self.cell_m * self.cell_m / (2.0 * max_range * max_range))
            .clamp(-1.0, 1.0)
            .acos()
            .max(1e-4);
        let n_angles = (window.angular_rad / step).ceil() as i32;
        let wx = (window.linear_m / self.cell_m).ceil() as i32;
        let n = points_in_sensor.len() as u32;
        let need = (min_score.clamp(0.0, 1.0) * 255.0 * n as Real).ceil() as u32;
        // A branch's children are scored together (`score_at_quad`), also those beyond the
        // window (dropped after): up to half the top level's square beyond it.
        let reach = (1i32 << (self.depth() - 1)) / 2;
        // Each rotation's points, as cells at the guess's translation.
        let rotations: Vec<(Real, RotatedCells)> = (-n_angles..=n_angles)
            .map(|k| {
                let theta = guess.2 + k as Real * step;
                let (s, c) = theta.sin_cos();
                let cells = points_in_sensor.iter().map(|p| {
                    let wxp = guess.0 + c * p.x - s * p.y;
                    let wyp = guess.1 + s * p.x + c * p.y;
                    (
                        floor_i32((wxp - self.origin_m.x) / self.cell_m),
                        floor_i32((wyp - self.origin_m.y) / self.cell_m),
                    )
                });
                (theta, self.rotated_cells(cells, wx, reach))
            })
            .collect();
        let top = self.depth() - 1;
        let size = 1i32 << top;
        // The top-level candidates: offsets stepping by 2^top over the window.
        let mut candidates: Vec<(u32, usize, i32, i32)> = Vec::new();
        for (r, (_, cells)) in rotations.iter().enumerate() {
            let mut dy = -wx;
            while dy <= wx {
                let mut dx = -wx;
                while dx <= wx {
                    let s = self.score_at(top, cells, dx, dy);
                    if s >= need {
                        candidates.push((s, r, dx, dy));
                    }
                    dx += size;
                }
                dy += size;
            }
        }
        let mut best: Option<(u32, usize, i32, i32)> = None;
        // Whether every offset of the square `[dx, dx + side) x [dy, dy + side)` at rotation `r`
        // is excluded (the disc is convex: its corners are enough). A branch wholly inside is
        // never expanded: near the best match every pose scores well, so the search for the best
        // other pose would otherwise descend to each of them.
        let excluded = |r: usize, dx: i32, dy: i32, side: i32| {
            exclude.is_some_and(|e| {
                let t = rove_engine::math::wrap_angle(rotations[r].0 - e.around.theta);
                t.abs() <= e.radius_rad
                    && [(0, 0), (side - 1, 0), (0, side - 1), (side - 1, side - 1)]
                        .iter()
                        .all(|&(ox, oy)| {
                            let x = guess.0 + (dx + ox) as Real * self.cell_m - e.around.x;
                            let y = guess.1 + (dy + oy) as Real * self.cell_m - e.around.y;
                            x.hypot(y) <= e.radius_m
                        })
            })
        };
        let search = Search {
            rotations: &rotations,
            window: wx,
            need,
            excluded: &excluded,
            first_only,
        };
        self.branch(&search, top, candidates, &mut best);
        best.map(|(s, r, dx, dy)| CorrelativeMatch {
            x: guess.0 + dx as Real * self.cell_m,
            y: guess.1 + dy as Real * self.cell_m,
            theta: rotations[r].0,
            score: s as Real / (255.0 * n as Real),
            on_edge: dx.abs() >= wx || dy.abs() >= wx || r == 0 || r + 1 == rotations.len(),
        })
    }

    /// Depth-first branch and bound below `level` (candidates best first; ties by rotation
    /// and offset, so the result never depends on anything but the input).
    fn branch(
        &self,
        search: &Search<'_>,
        level: usize,
        mut candidates: Vec<(u32, usize, i32, i32)>,
        best: &mut Option<(u32, usize, i32, i32)>,
    ) {
        candidates.sort_by(|a, b| {
            b.0.cmp(&a.0)
                .then(a.1.cmp(&b.1))
                .then(a.2.cmp(&b.2))
                .then(a.3.cmp(&b.3))
        });
        for c in candidates {
            if search.first_only && best.is_some() {
                return;
            }
            let bar = best.map_or(search.need, |b| b.0 + 1);
            if c.0 < bar {
                // Sorted: nothing further down can beat the best either.
                return;
            }
            if level == 0 {
                if !(search.excluded)(c.1, c.2, c.3, 1) {
                    *best = Some(c);
                }
                continue;
            }
            let half = 1i32 << (level - 1);
            let mut children = Vec::with_capacity(4);
            let sums = self.score_at_quad(level - 1, &search.rotations[c.1].1, c.2, c.3, half);
            for (s, (ox, oy)) in sums
                .into_iter()
                .zip([(0, 0), (half, 0), (0, half), (half, half)])
            {
                let (dx, dy) = (c.2 + ox, c.3 + oy);
                if dx > search.window || dy > search.window || (search.excluded)(c.1, dx, dy, half)
                {
                    continue;
                }
                if s >= bar {
                    children.push((s, c.1, dx, dy));
                }
            }
            self.branch(search, level - 1, children, best);
        }
    }
}

/// The fixed inputs of one branch-and-bound search.
struct Search<'a> {
    /// Each rotation's heading and points.
    rotations: &'a [(Real, RotatedCells)],
    /// Half width of the translation window, cells.
    window: i32,
    /// The smallest score accepted (points x 255 x the minimum mean).
    need: u32,
    /// Whether a square of offsets `(rotation, dx, dy, side)` is wholly excluded.
    excluded: &'a dyn Fn(usize, i32, i32, i32) -> bool,
    /// Stop at the first pose found.
    first_only: bool,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An L-shaped room corner drawn into a 10 x 10 m grid at 5 cm.
    fn corner_grid(depth: usize) -> MatchGrid {
        let (w, h, cell) = (200usize, 200usize, 0.05);
        let mut p = vec![0.1; w * h];
        for i in 20..180 {
            p[20 * w + i] = 0.95; // y = 1 m wall
            p[i * w + 20] = 0.95; // x = 1 m wall
            p[i * w + 150] = 0.95; // x = 7.5 m wall
        }
        MatchGrid::new(Vec2::ZERO, cell, w, h, &p, depth)
    }

    /// The scan a sensor at `(x, y, theta)` would see of those walls (sensor frame).
    fn scan_of(x: Real, y: Real, theta: Real) -> Vec<Vec2> {
        let mut world = Vec::new();
        for i in 20..180 {
            let t = i as Real * 0.05 + 0.025;
            world.push(Vec2::new(t, 1.025));
            world.push(Vec2::new(1.025, t));
            world.push(Vec2::new(7.525, t));
        }
        let (s, c) = theta.sin_cos();
        world
            .into_iter()
            // Every other point: the three walls interleave, so all three are kept.
            .step_by(2)
            .map(|q| {
                let d = q - Vec2::new(x, y);
                Vec2::new(c * d.x + s * d.y, -s * d.x + c * d.y)
            })
            .collect()
    }

    #[test]
    fn each_level_is_the_max_over_its_square() {
        // A pseudo-random grid, odd sizes so that squares run over the far edges.
        let (w, h) = (37usize, 29usize);
        let p: Vec<Real> = (0..w * h)
            .map(|i| ((i * 7919 + 13) % 101) as Real / 100.0)
            .collect();
        let grid = MatchGrid::new(Vec2::ZERO, 0.05, w, h, &p, 5);
        for (level, values) in grid.levels.iter().enumerate() {
            let side = 1usize << level;
            for y in 0..h {
                for x in 0..w {
                    let want = (y..(y + side).min(h))
                        .flat_map(|yy| (x..(x + side).min(w)).map(move |xx| (xx, yy)))
                        .map(|(xx, yy)| grid.levels[0][yy * w + xx])
                        .max()
                        .unwrap_or(0);
                    assert_eq!(values[y * w + x], want, "level {level} at ({x}, {y})");
                }
            }
        }
    }

    #[test]
    fn branch_and_bound_finds_the_pose_the_exhaustive_search_finds() {
        let truth = (4.0, 5.0, 0.1);
        let points = scan_of(truth.0, truth.1, truth.2);
        let window = SearchWindow {
            linear_m: 1.0,
            angular_rad: 0.3,
        };
        let guess = (4.6, 4.4, -0.05);
        let exhaustive = corner_grid(1)
            .search(&points, guess, window, 0.5)
            .expect("a match");
        let fast = corner_grid(6)
            .search(&points, guess, window, 0.5)
            .expect("a match");
        // The bound never cuts the best pose (ties may pick another pose of the same score).
        assert_eq!(exhaustive.score, fast.score);
        assert!(
            (fast.x - truth.0).abs() < 0.06
                && (fast.y - truth.1).abs() < 0.06
                && (fast.theta - truth.2).abs() < 0.02
                && fast.score > 0.9,
            "{fast:?}"
        );
        // The corner fixes the pose: nothing half a metre away scores nearly as well.
        let second = corner_grid(6)
            .second_best(
                &points,
                guess,
                window,
                0.5,
                &Exclusion {
                    around: fast,
                    radius_m: 0.3,
                    radius_rad: 0.05,
                },
            )
            .map_or(0.0, |m| m.score);
        assert!(second < 0.8 * fast.score, "{second} against {}", fast.score);
        // The existence test agrees with the search for the best rival, either way.
        let exclusion = Exclusion {
            around: fast,
            radius_m: 0.3,
            radius_rad: 0.05,
        };
        for bar in [
            0.5 * second,
            0.99 * second,
            second,
            1.01 * second,
            0.8 * fast.score,
        ] {
            let best_rival = corner_grid(6).second_best(&points, guess, window, bar, &exclusion);
            let any = corner_grid(6).has_rival(&points, guess, window, bar, &exclusion);
            assert_eq!(any, best_rival.is_some(), "at {bar}");
        }
        // Out of the window (2 m off) nothing good enough is found.
        let far = (6.0, 7.0, 0.1);
        let none = corner_grid(6).search(
            &points,
            far,
            SearchWindow {
                linear_m: 0.5,
                ..window
            },
            0.8,
        );
        assert!(none.is_none(), "{none:?}");
    }
}
