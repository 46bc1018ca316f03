//! Gauss-Newton scan-to-map matching (hector's `ScanMatcher`, eq. 4-12 of the paper), coarse to
//! fine through the map pyramid.
//!
//! For end points `s_i` (sensor frame) and pose `xi = (p_x, p_y, phi)`, the matcher minimises
//! `sum_i (1 - M(S_i(xi)))^2` with `S_i(xi) = R(phi) s_i + p` (eq. 5-6). One step solves
//! `H dxi = sum_i [grad M dS_i/dxi]^T (1 - M(S_i(xi)))` with `H = sum_i J_i^T J_i` (eq. 7-11) and
//! `dS_i/dxi = [[1, 0, -sin(phi) s_x - cos(phi) s_y], [0, 1, cos(phi) s_x - sin(phi) s_y]]` (eq. 12,
//! whose printed form in the paper misplaces the last column). Work happens in the cell units of
//! each level; the 3x3 system is accumulated and solved in f64.

use super::config::HectorConfig;
use super::pyramid::MapPyramid;
use rove_engine::math::{Pose2, Real, Vec2, wrap_angle};

/// Relative score gain an alternative guess needs over the first one to replace it.
pub const ALTERNATIVE_MIN_GAIN: f64 = 0.01;

/// The result of one scan match.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScanMatch {
    /// The matched pose of the sensor in the world.
    pub pose: Pose2,
    /// Gauss-Newton Hessian at the final estimate on the finest level, in world units (metres,
    /// radians), summed over the points: the information matrix of the match up to scale.
    pub hessian: [[f64; 3]; 3],
    /// Mean of `1 - M` over the points inside the map on the finest level (0 = perfect).
    pub mean_residual: f64,
    /// Number of points that fell inside the finest map at the final estimate.
    pub points_in_map: usize,
    /// Sum of the map values `M` at the points on the finest level (higher = better fit); compares
    /// matches of the same scan from different guesses.
    pub score: f64,
    /// Gauss-Newton iterations run, over all levels.
    pub iterations: usize,
    /// True when the finest level met the convergence test before its iteration limit.
    pub converged: bool,
}

/// The Gauss-Newton scan matcher. Holds only settings; `Send + Sync`.
#[derive(Clone, Debug, PartialEq)]
pub struct HectorMatcher {
    iterations_coarse: usize,
    iterations_finest: usize,
    convergence_epsilon: Real,
    max_rotation_step_rad: Real,
    prior_translation_weight: f64,
    prior_rotation_weight: f64,
}

/// The sums of one Gauss-Newton iteration.
#[derive(Clone, Copy)]
struct Normal {
    h: [[f64; 3]; 3],
    g: [f64; 3],
    residual_sum: f64,
    count: usize,
}

impl HectorMatcher {
    /// A matcher with the settings of `config`.
    pub fn new(config: &HectorConfig) -> Self {
        Self {
            iterations_coarse: config.iterations_coarse.max(1),
            iterations_finest: config.iterations_finest.max(1),
            convergence_epsilon: config.convergence_epsilon.max(0.0),
            max_rotation_step_rad: config.max_rotation_step_rad.abs(),
            prior_translation_weight: config.prior_translation_weight.max(0.0),
            prior_rotation_weight: config.prior_rotation_weight.max(0.0),
        }
    }

    /// Matches `points_in_sensor` (beam end points in the sensor frame) against `pyramid`,
    /// starting at `guess` (world from sensor), coarsest level first.
    pub fn match_scan(
        &self,
        points_in_sensor: &[Vec2],
        pyramid: &MapPyramid,
        guess: Pose2,
    ) -> ScanMatch {
        self.match_scan_from(points_in_sensor, pyramid, &[guess], None)
            .0
    }

    /// Like [`HectorMatcher::match_scan`] from several guesses: each is refined on the coarsest
    /// level, and only the best fit there is refined down to the finest. The first guess is the
    /// preferred one: another replaces it only with a score higher by [`ALTERNATIVE_MIN_GAIN`]
    /// (relative), so that ties (a corridor, where the score is flat along it) keep the first.
    /// Returns the match and the index of the guess it came from.
    ///
    /// With a `prior` pose (the odometry prediction) and non-zero prior weights, each step also
    /// pulls towards the prior, as Cartographer's `CeresScanMatcher2D` does: the cost is
    /// `sum_i (1 - M_i)^2 + N (w_t |t - t_prior|^2 + w_r (phi - phi_prior)^2)` for `N` points.
    /// The returned Hessian holds the scan terms only.
    pub fn match_scan_from(
        &self,
        points_in_sensor: &[Vec2],
        pyramid: &MapPyramid,
        guesses: &[Pose2],
        prior: Option<Pose2>,
    ) -> (ScanMatch, usize) {
        let coarsest = pyramid.num_levels() - 1;
        let mut iterations = 0;
        let mut best: Option<(LevelResult, usize)> = None;
        for (index, guess) in guesses.iter().enumerate() {
            let result = self.run_level(points_in_sensor, pyramid, coarsest, *guess, prior);
            iterations += result.iterations;
            let better = match &best {
                None => true,
                Some((b, _)) => result.score() > b.score() * (1.0 + ALTERNATIVE_MIN_GAIN),
            };
            if better {
                best = Some((result, index));
            }
        }
        let Some((mut result, index)) = best else {
            // No guess: nothing to match; report an empty match at the origin.
            let empty = Normal {
                h: [[0.0; 3]; 3],
                g: [0.0; 3],
                residual_sum: 0.0,
                count: 0,
            };
            let result = LevelResult {
                pose: Pose2::IDENTITY,
                last: empty,
                cell_m: 1.0,
                iterations: 0,
                converged: false,
            };
            return (result.into_match(0), 0);
        };
        for level in (0..coarsest).rev() {
            let next = self.run_level(points_in_sensor, pyramid, level, result.pose, prior);
            iterations += next.iterations;
            result = next;
        }
        (result.into_match(iterations), index)
    }

    /// Gauss-Newton iterations on one level from `guess`.
    fn run_level(
        &self,
        points_in_sensor: &[Vec2],
        pyramid: &MapPyramid,
        level: usize,
        guess: Pose2,
        prior: Option<Pose2>,
    ) -> LevelResult {
        let grid = pyramid.level(level);
        let geometry = *grid.geometry();
        let inv_cell = 1.0 / geometry.cell_m;
        let max_iterations = if level == 0 {
            self.iterations_finest
        } else {
            self.iterations_coarse
        };
        // Pose in the centre coordinates of this level: cell (i, j) sits at (i, j).
        let mut t = (guess.translation() - geometry.origin_m) * inv_cell - Vec2::splat(0.5);
        let mut theta = guess.theta;
        let mut converged = false;
        let mut iterations = 0;
        let mut last = Normal {
            h: [[0.0; 3]; 3],
            g: [0.0; 3],
            residual_sum: 0.0,
            count: 0,
        };
        let eps = self.convergence_epsilon as f64;
        let max_rot = self.max_rotation_step_rad as f64;
        let prior_in_cells = prior
            .filter(|_| self.prior_translation_weight > 0.0 || self.prior_rotation_weight > 0.0)
            .map(|p| {
                let c = (p.translation() - geometry.origin_m) * inv_cell - Vec2::splat(0.5);
                (c, p.theta)
            });
        // Per point, in this level's cell units: w_t is per square metre.
        let cell_sq = (geometry.cell_m as f64) * (geometry.cell_m as f64);
        for _ in 0..max_iterations {
            iterations += 1;
            last = accumulate(points_in_sensor, grid, t, theta, inv_cell);
            let step = match prior_in_cells {
                Some((prior_t, prior_theta)) if last.count > 0 => {
                    let n = last.count as f64;
                    let wt = n * self.prior_translation_weight * cell_sq;
                    let wr = n * self.prior_rotation_weight;
                    let mut with_prior = last;
                    with_prior.h[0][0] += wt;
                    with_prior.h[1][1] += wt;
                    with_prior.h[2][2] += wr;
                    with_prior.g[0] += wt * (prior_t.x - t.x) as f64;
                    with_prior.g[1] += wt * (prior_t.y - t.y) as f64;
                    with_prior.g[2] += wr * wrap_angle(prior_theta - theta) as f64;
                    solve(&with_prior)
                }
                _ => solve(&last),
            };
            let Some(mut step) = step else { break };
            step[2] = step[2].clamp(-max_rot, max_rot);
            t += Vec2::new(step[0] as Real, step[1] as Real);
            theta = wrap_angle(theta + step[2] as Real);
            // Rotation converges when it moves a point at 2 m by less than `eps` cells.
            let rotation_cells = step[2].abs() * 2.0 * inv_cell as f64;
            if step[0].abs() < eps && step[1].abs() < eps && rotation_cells < eps {
                converged = true;
                break;
            }
        }
        let translation = (t + Vec2::splat(0.5)) * geometry.cell_m + geometry.origin_m;
        LevelResult {
            pose: Pose2::new(translation.x, translation.y, theta),
            last,
            cell_m: geometry.cell_m,
            iterations,
            converged,
        }
    }
}

/// The outcome of the iterations on one level.
struct LevelResult {
    pose: Pose2,
    last: Normal,
    cell_m: Real,
    iterations: usize,
    converged: bool,
}

impl LevelResult {
    fn score(&self) -> f64 {
        self.last.count as f64 - self.last.residual_sum
    }

    fn into_match(self, iterations: usize) -> ScanMatch {
        // The Hessian in world units: translation derivatives are per cell, so divide by cell.
        let s = 1.0 / self.cell_m as f64;
        let mut hessian = self.last.h;
        for (r, row) in hessian.iter_mut().enumerate() {
            for (c, value) in row.iter_mut().enumerate() {
                let fr = if r < 2 { s } else { 1.0 };
                let fc = if c < 2 { s } else { 1.0 };
                *value *= fr * fc;
            }
        }
        let last = &self.last;
        ScanMatch {
            pose: self.pose,
            hessian,
            mean_residual: if last.count > 0 {
                last.residual_sum / last.count as f64
            } else {
                1.0
            },
            points_in_map: last.count,
            score: last.count as f64 - last.residual_sum,
            iterations,
            converged: self.converged,
        }
    }
}

/// Points per block of f32 partial sums; the blocks are summed in f64. Keeps the inner loop in
/// registers (nine f64 accumulators plus temporaries spill) at a rounding error of a few f32 ulps
/// per block, far below the f64 total's needs.
const BLOCK: usize = 32;

/// Accumulates `H` and `g` (eq. 10-11) for the pose `(t, theta)` in centre coordinates.
#[inline]
fn accumulate(
    points_in_sensor: &[Vec2],
    grid: &super::log_odds::LogOddsGrid,
    t: Vec2,
    theta: Real,
    inv_cell: Real,
) -> Normal {
    let (sin, cos) = theta.sin_cos();
    // The rotation scaled to cell units, applied to points in metres.
    let (sin_c, cos_c) = (sin * inv_cell, cos * inv_cell);
    let mut h = [0.0f64; 6];
    let mut g = [0.0f64; 3];
    let mut residual_sum = 0.0f64;
    let mut count = 0usize;
    let w = grid.geometry().width as usize;
    let max_x = (grid.geometry().width - 1) as Real;
    let max_y = (grid.geometry().height - 1) as Real;
    let probability = grid.centred_probabilities();
    for block in points_in_sensor.chunks(BLOCK) {
        let (mut h0, mut h1, mut h2, mut h3, mut h4, mut h5) =
            (0.0f32, 0.0f32, 0.0f32, 0.0f32, 0.0f32, 0.0f32);
        let (mut g0, mut g1, mut g2) = (0.0f32, 0.0f32, 0.0f32);
        let mut rb = 0.0f32;
        let mut nb = 0usize;
        for p in block {
            // Rotated point (cell units), relative to the pose.
            let rx = cos_c * p.x - sin_c * p.y;
            let ry = sin_c * p.x + cos_c * p.y;
            let (cx, cy) = (rx + t.x, ry + t.y);
            // Outside the grid (or NaN: every comparison is false): no contribution.
            if !(cx >= 0.0 && cy >= 0.0 && cx < max_x && cy < max_y) {
                continue;
            }
            let (ix, iy) = (cx as i32, cy as i32);
            let (fx, fy) = (cx - ix as Real, cy - iy as Real);
            let i = iy as usize * w + ix as usize;
            let (Some(lower), Some(upper)) =
                (probability.get(i..i + 2), probability.get(i + w..i + w + 2))
            else {
                continue;
            };
            let (p00, p10, p01, p11) = (lower[0], lower[1], upper[0], upper[1]);
            // Eq. 1-3 regrouped: M = p00 + b fx + c fy + d fx fy, dM/dx = b + d fy, dM/dy = c + d fx.
            let (b, c) = (p10 - p00, p01 - p00);
            let d = p11 - p10 - c;
            let d_dx = b + d * fy;
            let d_dy = c + d * fx;
            // The grid stores p - 0.5, so 1 - M = 0.5 - (interpolated centred value).
            let residual = 0.5 - (p00 + b * fx + d_dy * fy);
            // d(R p)/d(theta) = (-ry, rx).
            let dtheta = rx * d_dy - ry * d_dx;
            g0 += d_dx * residual;
            g1 += d_dy * residual;
            g2 += dtheta * residual;
            h0 += d_dx * d_dx;
            h1 += d_dx * d_dy;
            h2 += d_dx * dtheta;
            h3 += d_dy * d_dy;
            h4 += d_dy * dtheta;
            h5 += dtheta * dtheta;
            rb += residual;
            nb += 1;
        }
        for (sum, part) in h.iter_mut().zip([h0, h1, h2, h3, h4, h5]) {
            *sum += part as f64;
        }
        for (sum, part) in g.iter_mut().zip([g0, g1, g2]) {
            *sum += part as f64;
        }
        residual_sum += rb as f64;
        count += nb;
    }
    Normal {
        h: [[h[0], h[1], h[2]], [h[1], h[3], h[4]], [h[2], h[4], h[5]]],
        g,
        residual_sum,
        count,
    }
}

/// Solves `H x = g`; `None` when `H` is (numerically) singular, as hector skips the step when
/// `H(0,0)` or `H(1,1)` is zero.
fn solve(normal: &Normal) -> Option<[f64; 3]> {
    let h = &normal.h;
    if h[0][0] <= 0.0 || h[1][1] <= 0.0 || h[2][2] <= 0.0 {
        return None;
    }
    let det = h[0][0] * (h[1][1] * h[2][2] - h[1][2] * h[2][1])
        - h[0][1] * (h[1][0] * h[2][2] - h[1][2] * h[2][0])
        + h[0][2] * (h[1][0] * h[2][1] - h[1][1] * h[2][0]);
    let scale = h[0][0] * h[1][1] * h[2][2];
    if !(det.is_finite() && det.abs() > 1e-12 * scale) {
        return None;
    }
    let inv_det = 1.0 / det;
    let mut inv = [[0.0; 3]; 3];
    inv[0][0] = (h[1][1] * h[2][2] - h[1][2] * h[2][1]) * inv_det;
    inv[0][1] = (h[0][2] * h[2][1] - h[0][1] * h[2][2]) * inv_det;
    inv[0][2] = (h[0][1] * h[1][2] - h[0][2] * h[1][1]) * inv_det;
    inv[1][0] = inv[0][1];
    inv[1][1] = (h[0][0] * h[2][2] - h[0][2] * h[2][0]) * inv_det;
    inv[1][2] = (h[0][2] * h[1][0] - h[0][0] * h[1][2]) * inv_det;
    inv[2][0] = inv[0][2];
    inv[2][1] = inv[1][2];
    inv[2][2] = (h[0][0] * h[1][1] - h[0][1] * h[1][0]) * inv_det;
    let g = &normal.g;
    let x = [
        inv[0][0] * g[0] + inv[0][1] * g[1] + inv[0][2] * g[2],
        inv[1][0] * g[0] + inv[1][1] * g[1] + inv[1][2] * g[2],
        inv[2][0] * g[0] + inv[2][1] * g[1] + inv[2][2] * g[2],
    ];
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// Eigenvalues `(smaller, larger)` and the unit eigenvector of the larger one, of the symmetric
/// 2x2 matrix `[[a, b], [b, c]]`.
pub fn eigen_sym2(a: f64, b: f64, c: f64) -> (f64, f64, [f64; 2]) {
    let mean = 0.5 * (a + c);
    let diff = 0.5 * (a - c);
    let radius = (diff * diff + b * b).sqrt();
    let (small, large) = (mean - radius, mean + radius);
    let v = if b.abs() > 1e-300 {
        [large - c, b]
    } else if a >= c {
        [1.0, 0.0]
    } else {
        [0.0, 1.0]
    };
    let norm = (v[0] * v[0] + v[1] * v[1]).sqrt();
    let v = if norm > 0.0 {
        [v[0] / norm, v[1] / norm]
    } else {
        [1.0, 0.0]
    };
    (small, large, v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eigen_of_diagonal_and_rotated() {
        let (s, l, v) = eigen_sym2(4.0, 0.0, 1.0);
        assert_eq!((s, l), (1.0, 4.0));
        assert_eq!(v, [1.0, 0.0]);
        // [[2, 1], [1, 2]]: eigenvalues 1 and 3, large along (1, 1).
        let (s, l, v) = eigen_sym2(2.0, 1.0, 2.0);
        assert!((s - 1.0).abs() < 1e-12 && (l - 3.0).abs() < 1e-12);
        assert!((v[0] - v[1]).abs() < 1e-12 && v[0] > 0.0);
    }

    #[test]
    fn solve_rejects_singular() {
        let normal = Normal {
            h: [[1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
            g: [1.0; 3],
            residual_sum: 0.0,
            count: 1,
        };
        assert!(solve(&normal).is_none());
        let normal = Normal {
            h: [[2.0, 0.0, 0.0], [0.0, 4.0, 0.0], [0.0, 0.0, 1.0]],
            g: [2.0, 2.0, 1.0],
            residual_sum: 0.0,
            count: 1,
        };
        assert_eq!(solve(&normal), Some([1.0, 0.5, 1.0]));
    }
}
