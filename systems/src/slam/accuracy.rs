//! SLAM accuracy against the ground truth of a simulated run:
//!
//! - [`trajectory_error`]: the absolute trajectory error (ATE, Sturm et al. 2012): the RMSE of
//!   the estimated positions after the rigid SE(2) alignment that fits them best to the true
//!   ones (Horn's closed form in 2D), with the largest and the final aligned error;
//! - [`map_accuracy`]: the occupied cells of a SLAM map against the true walls. Precision is the
//!   share of occupied cells whose centre lies within a tolerance of a true wall; recall is the
//!   share of the true wall surface (sampled along the walls at the map's resolution, only where
//!   it bounds the reachable free space, so walls no robot could ever see do not count) that has
//!   an occupied cell centre within the tolerance. A map that is locally right but globally bent
//!   loses both, which the relative pose errors of the relations metric do not show.

use rove_engine::grid::{Occupancy, OccupancyGrid};
use rove_engine::math::{Pose2, Real, Vec2};
use rove_engine::world::StaticWorld;
use serde::Serialize;

/// The tolerance of [`map_accuracy`] the targets use, metres.
pub const MAP_TOLERANCE_M: Real = 0.10;

/// The absolute trajectory error of one trajectory.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct TrajectoryError {
    /// RMSE of the aligned positions, metres.
    pub ate_m: f64,
    /// The largest aligned position error, metres.
    pub max_m: f64,
    /// The aligned position error of the last pose, metres.
    pub final_m: f64,
    /// RMSE of the aligned headings, degrees.
    pub heading_rmse_deg: f64,
    /// The alignment applied to the estimate: `truth ~ alignment * estimate`.
    #[serde(skip)]
    pub alignment: Pose2,
    /// Poses compared.
    pub poses: usize,
}

/// The rigid SE(2) transform `T` minimising `sum |truth_i - T * estimate_i|^2` (Horn 1987 /
/// Umeyama 1991 without scale). `None` for no points.
pub fn align_se2(estimate: &[Vec2], truth: &[Vec2]) -> Option<Pose2> {
    let n = estimate.len().min(truth.len());
    if n == 0 {
        return None;
    }
    let mean = |v: &[Vec2]| {
        let (sx, sy) = v[..n].iter().fold((0.0f64, 0.0f64), |(sx, sy), p| {
            (sx + p.x as f64, sy + p.y as f64)
        });
        (sx / n as f64, sy / n as f64)
    };
    let (ex, ey) = mean(estimate);
    let (tx, ty) = mean(truth);
    // The rotation maximising sum truth' . R estimate' (primes: centred).
    let (mut s_cos, mut s_sin) = (0.0f64, 0.0f64);
    for (e, t) in estimate[..n].iter().zip(&truth[..n]) {
        let (ax, ay) = (e.x as f64 - ex, e.y as f64 - ey);
        let (bx, by) = (t.x as f64 - tx, t.y as f64 - ty);
        s_cos += ax * bx + ay * by;
        s_sin += ax * by - ay * bx;
    }
    let theta = if s_cos == 0.0 && s_sin == 0.0 {
        0.0
    } else {
        s_sin.atan2(s_cos)
    };
    let (s, c) = theta.sin_cos();
    let x = tx - (c * ex - s * ey);
    let y = ty - (s * ex + c * ey);
    Some(Pose2::new(x as Real, y as Real, theta as Real))
}

/// The ATE of `estimate` against `truth` (the same poses, in order). `None` for no poses.
pub fn trajectory_error(estimate: &[Pose2], truth: &[Pose2]) -> Option<TrajectoryError> {
    let n = estimate.len().min(truth.len());
    let e: Vec<Vec2> = estimate[..n].iter().map(Pose2::translation).collect();
    let t: Vec<Vec2> = truth[..n].iter().map(Pose2::translation).collect();
    let alignment = align_se2(&e, &t)?;
    let (s, c) = (alignment.theta as f64).sin_cos();
    let mut sum_sq = 0.0f64;
    let mut heading_sq = 0.0f64;
    let mut max_m = 0.0f64;
    let mut last = 0.0f64;
    for (pe, pt) in estimate[..n].iter().zip(&truth[..n]) {
        let (x, y) = (pe.x as f64, pe.y as f64);
        let ax = c * x - s * y + alignment.x as f64;
        let ay = s * x + c * y + alignment.y as f64;
        let d = ((ax - pt.x as f64).powi(2) + (ay - pt.y as f64).powi(2)).sqrt();
        sum_sq += d * d;
        max_m = max_m.max(d);
        last = d;
        let dh = rove_engine::math::wrap_angle(pe.theta + alignment.theta - pt.theta) as f64;
        heading_sq += dh * dh;
    }
    Some(TrajectoryError {
        ate_m: (sum_sq / n as f64).sqrt(),
        max_m,
        final_m: last,
        heading_rmse_deg: (heading_sq / n as f64).sqrt().to_degrees(),
        alignment,
        poses: n,
    })
}

/// Precision and recall of a map's occupied cells against the true walls.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct MapAccuracy {
    /// Share of occupied cells within the tolerance of a true wall (1 for a map with none).
    pub precision: f64,
    /// Share of the visible true wall surface within the tolerance of an occupied cell.
    pub recall: f64,
    /// Occupied cells of the map.
    pub occupied_cells: usize,
    /// Samples of the visible true wall surface (one per map cell length of wall).
    pub wall_samples: usize,
    /// The tolerance, metres.
    pub tolerance_m: f64,
}

/// Compares `map` (in the world frame) with the walls of `world`. Wall samples count only
/// where a reachable free cell of `reachable` (the ground truth's reachable free space) lies
/// within one `reachable` cell plus the tolerance: the wall surface a robot could see.
pub fn map_accuracy(
    map: &OccupancyGrid,
    world: &StaticWorld,
    reachable: &OccupancyGrid,
    tolerance_m: Real,
) -> MapAccuracy {
    let g = map.geometry;
    let tol_sq = tolerance_m * tolerance_m;
    let near_wall = |p: Vec2| {
        let mut hit = false;
        world.for_each_segment_near(p, tolerance_m, |_, s| {
            hit = hit || s.distance_to(p) <= tolerance_m;
        });
        hit
    };
    let mut occupied = 0usize;
    let mut precise = 0usize;
    for (i, cell) in map.cells.iter().enumerate() {
        if *cell != Occupancy::Occupied {
            continue;
        }
        occupied += 1;
        let (x, y) = g.coords(i);
        if near_wall(g.cell_center(x, y)) {
            precise += 1;
        }
    }
    // Wall samples: every cell length along each wall, at the middle of its piece.
    let visible_within = reachable.geometry.cell_m + tolerance_m;
    let visible = |p: Vec2| {
        let rg = reachable.geometry;
        let c = rg.world_to_grid(p);
        let r = (visible_within / rg.cell_m).ceil() as i64;
        let (cx, cy) = (c.x.floor() as i64, c.y.floor() as i64);
        (cy - r..=cy + r).any(|y| {
            (cx - r..=cx + r).any(|x| {
                reachable.get(x, y) == Occupancy::Free
                    && rg.cell_center(x as u32, y as u32).distance(p) <= visible_within
            })
        })
    };
    let reach_cells = (tolerance_m / g.cell_m).ceil() as i64 + 1;
    let recalled_at = |p: Vec2| {
        let c = g.world_to_grid(p);
        let (cx, cy) = (c.x.floor() as i64, c.y.floor() as i64);
        (cy - reach_cells..=cy + reach_cells).any(|y| {
            (cx - reach_cells..=cx + reach_cells).any(|x| {
                map.get(x, y) == Occupancy::Occupied
                    && g.cell_center(x as u32, y as u32).distance_squared(p) <= tol_sq
            })
        })
    };
    let mut samples = 0usize;
    let mut recalled = 0usize;
    for s in world.segments() {
        let len = s.a.distance(s.b);
        let pieces = (len / g.cell_m).ceil().max(1.0) as usize;
        for k in 0..pieces {
            let p = s.a + (s.b - s.a) * ((k as Real + 0.5) / pieces as Real);
            if !visible(p) {
                continue;
            }
            samples += 1;
            if recalled_at(p) {
                recalled += 1;
            }
        }
    }
    let share = |n: usize, d: usize| if d == 0 { 1.0 } else { n as f64 / d as f64 };
    MapAccuracy {
        precision: share(precise, occupied),
        recall: share(recalled, samples),
        occupied_cells: occupied,
        wall_samples: samples,
        tolerance_m: tolerance_m as f64,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rove_engine::grid::GridGeometry;
    use rove_engine::world::Segment;

    #[test]
    fn the_alignment_undoes_a_rigid_motion_and_the_error_is_what_remains() {
        let truth: Vec<Pose2> = (0..50)
            .map(|i| {
                let t = i as Real * 0.2;
                Pose2::new(t.cos() * 3.0, t.sin() * 2.0 + t, t)
            })
            .collect();
        let moved = Pose2::new(1.5, -2.0, 0.7);
        let estimate: Vec<Pose2> = truth.iter().map(|p| moved.compose(p)).collect();
        let e = trajectory_error(&estimate, &truth).expect("poses");
        assert!(e.ate_m < 1e-4, "a rigidly moved copy aligns exactly: {e:?}");
        assert!(e.heading_rmse_deg < 1e-2);
        // A bent copy (the second half shifted 0.3 m) cannot be aligned away.
        let bent: Vec<Pose2> = truth
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let shift = if i >= 25 { 0.3 } else { 0.0 };
                Pose2::new(p.x + shift, p.y, p.theta)
            })
            .collect();
        let e = trajectory_error(&bent, &truth).expect("poses");
        assert!(e.ate_m > 0.1 && e.ate_m < 0.2, "{e:?}");
        assert!(trajectory_error(&[], &[]).is_none());
    }

    /// A 4 x 4 m square room.
    fn room() -> (StaticWorld, OccupancyGrid) {
        let c = [
            Vec2::new(0.0, 0.0),
            Vec2::new(4.0, 0.0),
            Vec2::new(4.0, 4.0),
            Vec2::new(0.0, 4.0),
        ];
        let world = StaticWorld::new((0..4).map(|i| Segment::new(c[i], c[(i + 1) % 4])).collect());
        let raster = world.rasterize(0.05, 1.0);
        let (free, _) = rove_engine::world::reachable_free(&raster, &[Vec2::new(2.0, 2.0)]);
        (world, free)
    }

    fn map_of(walls: &[(Vec2, Vec2)]) -> OccupancyGrid {
        let g = GridGeometry::new(Vec2::new(-1.0, -1.0), 0.05, 120, 120);
        let mut map = OccupancyGrid::filled(g, Occupancy::Unknown);
        for (a, b) in walls {
            let n = (a.distance(*b) / 0.01) as usize;
            for k in 0..=n {
                let p = *a + (*b - *a) * (k as Real / n.max(1) as Real);
                if let Some((x, y)) = g.cell_of(p) {
                    map.set(x as i64, y as i64, Occupancy::Occupied);
                }
            }
        }
        map
    }

    #[test]
    fn a_true_map_scores_one_and_a_bent_or_partial_map_less() {
        let (world, free) = room();
        let exact = map_of(&[
            (Vec2::new(0.0, 0.0), Vec2::new(4.0, 0.0)),
            (Vec2::new(4.0, 0.0), Vec2::new(4.0, 4.0)),
            (Vec2::new(4.0, 4.0), Vec2::new(0.0, 4.0)),
            (Vec2::new(0.0, 4.0), Vec2::new(0.0, 0.0)),
        ]);
        let a = map_accuracy(&exact, &world, &free, MAP_TOLERANCE_M);
        assert!(a.precision > 0.99 && a.recall > 0.99, "{a:?}");
        // Only the walls inside the room count: 4 walls of 4 m at 5 cm.
        assert!((300..=340).contains(&a.wall_samples), "{a:?}");
        // Half the room seen: recall halves, precision stays.
        let half = map_of(&[
            (Vec2::new(0.0, 0.0), Vec2::new(4.0, 0.0)),
            (Vec2::new(4.0, 0.0), Vec2::new(4.0, 4.0)),
        ]);
        let a = map_accuracy(&half, &world, &free, MAP_TOLERANCE_M);
        assert!(
            a.precision > 0.99 && (0.45..0.56).contains(&a.recall),
            "{a:?}"
        );
        // The top wall drawn 0.3 m low (a bent map): a quarter of the cells and wall are off.
        let bent = map_of(&[
            (Vec2::new(0.0, 0.0), Vec2::new(4.0, 0.0)),
            (Vec2::new(4.0, 0.0), Vec2::new(4.0, 3.7)),
            (Vec2::new(4.0, 3.7), Vec2::new(0.0, 3.7)),
            (Vec2::new(0.0, 3.7), Vec2::new(0.0, 0.0)),
        ]);
        let a = map_accuracy(&bent, &world, &free, MAP_TOLERANCE_M);
        assert!(a.precision < 0.8 && a.recall < 0.8, "{a:?}");
    }
}
