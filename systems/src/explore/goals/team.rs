//! Multi-robot assignment of frontier targets: [`assign_greedy_burgard`] (Burgard et al. 2005,
//! "Coordinated multi-robot exploration": each assigned target discounts the utility of the
//! targets its sensor would also cover) and [`assign_hungarian`] (the optimal one-to-one
//! assignment of the same utilities by Kuhn-Munkres, [`hungarian_min_cost`]), with their
//! [`CoordinationConfig`], the [`AssignmentProblem`] inputs and [`assignment_costs`] from one
//! distance field per robot.

use crate::explore::distance_field::DistanceField;
use rove_engine::math::{Real, Vec2};

/// Settings of multi-robot assignment.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CoordinationConfig {
    /// lambda: gain units given up per metre of path. Default 0.5.
    pub cost_weight_per_m: Real,
    /// Sensor range used for the overlap of two targets, metres. Default 3.0.
    pub sensor_range_m: Real,
    /// Fraction of a target's gain removed when another robot is sent to the same place
    /// (scaled by the overlap of the two sensor discs). Default 1.0.
    pub discount: Real,
    /// With more robots than targets, the robots left over share targets (greedy: a target
    /// may be chosen again after discounting). Default true.
    pub allow_shared_targets: bool,
    /// Hysteresis: utility added to each robot's current target
    /// ([`AssignmentProblem::current`]), gain units. Default 2.0.
    pub keep_bonus: Real,
}

impl Default for CoordinationConfig {
    fn default() -> Self {
        Self {
            cost_weight_per_m: 0.5,
            sensor_range_m: 3.0,
            discount: 1.0,
            allow_shared_targets: true,
            keep_bonus: 2.0,
        }
    }
}

/// The inputs of a multi-robot assignment.
#[derive(Clone, Copy, Debug)]
pub struct AssignmentProblem<'a> {
    /// Target points, world metres.
    pub targets_m: &'a [Vec2],
    /// Information gain of each target.
    pub gains: &'a [Real],
    /// Path costs, metres, row-major `robots x targets`; `None` where unreachable.
    pub costs_m: &'a [Option<Real>],
    /// Number of robots (rows).
    pub robots: usize,
    /// Each robot's current target, for hysteresis ([`CoordinationConfig::keep_bonus`]); may be
    /// empty (no robot has one) or shorter than `robots`.
    pub current: &'a [Option<usize>],
}

impl AssignmentProblem<'_> {
    fn cost(&self, robot: usize, target: usize) -> Option<Real> {
        self.costs_m[robot * self.targets_m.len() + target]
    }

    fn bonus(&self, config: &CoordinationConfig, robot: usize, target: usize) -> Real {
        if self.current.get(robot).copied().flatten() == Some(target) {
            config.keep_bonus
        } else {
            0.0
        }
    }
}

/// The row-major `robots x targets` cost matrix of an [`AssignmentProblem`] from one distance
/// field per robot (each computed from that robot's position on the shared map).
pub fn assignment_costs(fields: &[DistanceField], targets_m: &[Vec2]) -> Vec<Option<Real>> {
    fields
        .iter()
        .flat_map(|field| targets_m.iter().map(move |t| field.cost_m_to(*t)))
        .collect()
}

/// The fraction of a disc of radius `r` covered by another disc of radius `r` whose centre is
/// `d` away: 1 at `d = 0`, 0 from `d = 2r` on.
pub fn disc_overlap_fraction(d: Real, r: Real) -> Real {
    if r <= 0.0 || d >= 2.0 * r {
        return 0.0;
    }
    let q = (d / (2.0 * r)).clamp(0.0, 1.0);
    (2.0 / core::f32::consts::PI) * (q.acos() - q * (1.0 - q * q).sqrt())
}

/// Burgard et al. 2005 greedy assignment: repeatedly gives the (robot, target) pair of highest
/// `U_t - lambda * cost` to that robot, then lowers the utility of every target `t'` by
/// `discount * overlap(t, t') * gain_t'`. Returns each robot's target index; `None` for a
/// robot that reaches no target (or finds every target taken when sharing is off).
pub fn assign_greedy_burgard(
    config: &CoordinationConfig,
    problem: &AssignmentProblem,
) -> Vec<Option<usize>> {
    let n_targets = problem.targets_m.len();
    let mut utility: Vec<Real> = problem.gains.to_vec();
    let mut taken = vec![false; n_targets];
    let mut assignment: Vec<Option<usize>> = vec![None; problem.robots];
    for _ in 0..problem.robots {
        let mut best: Option<(usize, usize, Real)> = None;
        for (r, assigned) in assignment.iter().enumerate() {
            if assigned.is_some() {
                continue;
            }
            for t in 0..n_targets {
                if taken[t] && !config.allow_shared_targets {
                    continue;
                }
                let Some(cost) = problem.cost(r, t) else {
                    continue;
                };
                let score =
                    utility[t] - config.cost_weight_per_m * cost + problem.bonus(config, r, t);
                if best.is_none_or(|b| score > b.2) {
                    best = Some((r, t, score));
                }
            }
        }
        let Some((r, t, _)) = best else { break };
        assignment[r] = Some(t);
        taken[t] = true;
        for (k, u) in utility.iter_mut().enumerate() {
            let overlap = disc_overlap_fraction(
                (problem.targets_m[k] - problem.targets_m[t]).length(),
                config.sensor_range_m,
            );
            *u -= config.discount * overlap * problem.gains[k];
        }
    }
    assignment
}

/// The assignment of highest total utility `gain - lambda * cost` with each target given to at
/// most one robot (Kuhn-Munkres). Robots left over when there are more robots than targets get
/// their best target by utility if sharing is allowed. Unreachable pairs are never assigned.
pub fn assign_hungarian(
    config: &CoordinationConfig,
    problem: &AssignmentProblem,
) -> Vec<Option<usize>> {
    let (rows, cols) = (problem.robots, problem.targets_m.len());
    if rows == 0 {
        return Vec::new();
    }
    if cols == 0 {
        return vec![None; rows];
    }
    let mut utilities = vec![None; rows * cols];
    let mut max_abs: f64 = 1.0;
    for r in 0..rows {
        for t in 0..cols {
            if let Some(c) = problem.cost(r, t) {
                let u = (problem.gains[t] - config.cost_weight_per_m * c
                    + problem.bonus(config, r, t)) as f64;
                max_abs = max_abs.max(u.abs());
                utilities[r * cols + t] = Some(u);
            }
        }
    }
    // An unreachable pair costs more than any set of reachable ones.
    let forbidden = max_abs * 4.0 * (rows.max(cols) as f64 + 1.0);
    let cost: Vec<f64> = utilities
        .iter()
        .map(|u| u.map_or(forbidden, |u| -u))
        .collect();
    let mut assignment = hungarian_min_cost(&cost, rows, cols);
    for (r, a) in assignment.iter_mut().enumerate() {
        if let Some(t) = *a
            && utilities[r * cols + t].is_none()
        {
            *a = None;
        }
    }
    if config.allow_shared_targets && rows > cols {
        for r in 0..rows {
            if assignment[r].is_some() {
                continue;
            }
            let mut best: Option<(usize, f64)> = None;
            for t in 0..cols {
                if let Some(u) = utilities[r * cols + t]
                    && best.is_none_or(|b| u > b.1)
                {
                    best = Some((t, u));
                }
            }
            assignment[r] = best.map(|b| b.0);
        }
    }
    assignment
}

/// Each robot to the target of least path cost, with no regard for the others (Explore-Bench's
/// cost-based baseline); its current target counts `keep_bonus / cost_weight_per_m` metres
/// nearer (hysteresis).
pub fn assign_nearest(
    config: &CoordinationConfig,
    problem: &AssignmentProblem,
) -> Vec<Option<usize>> {
    let keep_m = config.keep_bonus / config.cost_weight_per_m.max(1e-6);
    (0..problem.robots)
        .map(|r| {
            best_target(problem, |t| {
                let cost = problem.cost(r, t)?;
                let keep = if problem.current.get(r).copied().flatten() == Some(t) {
                    keep_m
                } else {
                    0.0
                };
                Some(cost - keep)
            })
        })
        .collect()
}

/// The target of least `score` (`None` where it is not defined); ties to the lower index.
fn best_target(
    problem: &AssignmentProblem,
    score: impl Fn(usize) -> Option<Real>,
) -> Option<usize> {
    let mut best: Option<(usize, Real)> = None;
    for t in 0..problem.targets_m.len() {
        if let Some(v) = score(t)
            && best.is_none_or(|b| v < b.1)
        {
            best = Some((t, v));
        }
    }
    best.map(|b| b.0)
}

/// The seed paper's rule, per robot and uncoordinated: the targets on the robot's left (bearing
/// from its heading in `[0, pi)`, counter-clockwise) first, nearest by path first; the right
/// side only when none is on the left. A robot keeps its current target while it is still one.
/// `poses` holds each robot's position and heading.
pub fn assign_anticlockwise(
    problem: &AssignmentProblem,
    poses: &[(Vec2, Real)],
) -> Vec<Option<usize>> {
    (0..problem.robots)
        .map(|r| {
            if let Some(t) = problem.current.get(r).copied().flatten()
                && problem.cost(r, t).is_some()
            {
                return Some(t);
            }
            let (position, heading) = poses[r];
            let left = |t: usize| {
                let d = problem.targets_m[t] - position;
                let bearing = rove_engine::math::wrap_angle(d.y.atan2(d.x) - heading);
                (0.0..core::f32::consts::PI).contains(&bearing)
            };
            best_target(problem, |t| problem.cost(r, t).filter(|_| left(t)))
                .or_else(|| best_target(problem, |t| problem.cost(r, t)))
        })
        .collect()
}

/// Explore-Bench's multi-robot potential field, per robot: the potential at a target is its path
/// cost minus its gain over the cost weight (frontiers attract), plus `repulsion_m` times
/// `1 - d / radius_m` for every teammate `d < radius_m` from it (teammates repel); each robot
/// descends to the target of least potential (its current one `keep_bonus / cost_weight`
/// metres lower). `positions` holds each robot's position.
pub fn assign_potential_field(
    config: &CoordinationConfig,
    problem: &AssignmentProblem,
    positions: &[Vec2],
    radius_m: Real,
    repulsion_m: Real,
) -> Vec<Option<usize>> {
    let w = config.cost_weight_per_m.max(1e-6);
    let keep_m = config.keep_bonus / w;
    (0..problem.robots)
        .map(|r| {
            best_target(problem, |t| {
                let cost = problem.cost(r, t)?;
                let target = problem.targets_m[t];
                let repulsion: Real = positions
                    .iter()
                    .enumerate()
                    .filter(|(j, _)| *j != r)
                    .map(|(_, p)| {
                        let d = (*p - target).length();
                        repulsion_m * (1.0 - d / radius_m.max(1e-6)).max(0.0)
                    })
                    .sum();
                let keep = if problem.current.get(r).copied().flatten() == Some(t) {
                    keep_m
                } else {
                    0.0
                };
                Some(cost - problem.gains[t] / w + repulsion - keep)
            })
        })
        .collect()
}

/// Kuhn-Munkres (Hungarian algorithm with potentials, O(n^2 m)) on a rectangular `rows x cols`
/// row-major cost matrix: the assignment of least total cost with each row given at most one
/// column and each column at most one row; every row gets a column when `rows <= cols`,
/// otherwise every column gets a row. Returns each row's column. Deterministic: ties go to the
/// lower index. Costs must be finite.
pub fn hungarian_min_cost(cost: &[f64], rows: usize, cols: usize) -> Vec<Option<usize>> {
    assert_eq!(
        cost.len(),
        rows * cols,
        "the cost matrix holds rows * cols entries"
    );
    if rows == 0 || cols == 0 {
        return vec![None; rows];
    }
    if rows > cols {
        let transposed: Vec<f64> = (0..cols * rows)
            .map(|k| cost[(k % rows) * cols + k / rows])
            .collect();
        let by_col = hungarian_min_cost(&transposed, cols, rows);
        let mut by_row = vec![None; rows];
        for (c, r) in by_col.iter().enumerate() {
            if let Some(r) = r {
                by_row[*r] = Some(c);
            }
        }
        return by_row;
    }
    let (n, m) = (rows, cols);
    let a = |i: usize, j: usize| cost[(i - 1) * m + (j - 1)];
    let mut u = vec![0.0f64; n + 1];
    let mut v = vec![0.0f64; m + 1];
    let mut p = vec![0usize; m + 1];
    let mut way = vec![0usize; m + 1];
    let mut minv = vec![0.0f64; m + 1];
    let mut used = vec![false; m + 1];
    for i in 1..=n {
        p[0] = i;
        let mut j0 = 0usize;
        minv.fill(f64::INFINITY);
        used.fill(false);
        loop {
            used[j0] = true;
            let i0 = p[j0];
            let mut delta = f64::INFINITY;
            let mut j1 = 0usize;
            for j in 1..=m {
                if !used[j] {
                    let cur = a(i0, j) - u[i0] - v[j];
                    if cur < minv[j] {
                        minv[j] = cur;
                        way[j] = j0;
                    }
                    if minv[j] < delta {
                        delta = minv[j];
                        j1 = j;
                    }
                }
            }
            for j in 0..=m {
                if used[j] {
                    u[p[j]] += delta;
                    v[j] -= delta;
                } else {
                    minv[j] -= delta;
                }
            }
            j0 = j1;
            if p[j0] == 0 {
                break;
            }
        }
        loop {
            let j1 = way[j0];
            p[j0] = p[j1];
            j0 = j1;
            if j0 == 0 {
                break;
            }
        }
    }
    let mut by_row = vec![None; n];
    for j in 1..=m {
        if p[j] != 0 {
            by_row[p[j] - 1] = Some(j - 1);
        }
    }
    by_row
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::explore::goals::gain::{GainModel, information_gain};
    use crate::explore::goals::test_support::{corridor, field, frontiers_of};
    use rove_engine::rng::RngStream;

    /// The row-major `robots x targets` costs of straight lines.
    fn straight_line_costs(robots: &[Vec2], targets: &[Vec2]) -> Vec<Option<Real>> {
        robots
            .iter()
            .flat_map(|r| targets.iter().map(move |t| Some((*t - *r).length())))
            .collect()
    }

    #[test]
    fn uncoordinated_strategies_pick_per_robot_and_the_field_spreads_the_team() {
        // Two robots at x = 1 and 2, targets at x = 0 and x = 10 (costs are distances).
        let targets = [Vec2::new(0.0, 0.0), Vec2::new(10.0, 0.0)];
        let gains = [5.0, 5.0];
        let positions = [Vec2::new(1.0, 0.0), Vec2::new(2.0, 0.0)];
        let costs = straight_line_costs(&positions, &targets);
        let problem = AssignmentProblem {
            targets_m: &targets,
            gains: &gains,
            costs_m: &costs,
            robots: 2,
            current: &[],
        };
        let config = CoordinationConfig::default();
        // Nearest: both to the same near target.
        assert_eq!(assign_nearest(&config, &problem), vec![Some(0), Some(0)]);
        // The potential field: the second robot is repelled from the target next to the first.
        let field = assign_potential_field(&config, &problem, &positions, 7.0, 10.0);
        assert_eq!(field, vec![Some(0), Some(1)]);
        // Anticlockwise: a robot facing +y has x = 0 on its left, x = 10 on its right.
        let poses = [
            (positions[0], core::f32::consts::FRAC_PI_2),
            (positions[1], -core::f32::consts::FRAC_PI_2),
        ];
        assert_eq!(
            assign_anticlockwise(&problem, &poses),
            vec![Some(0), Some(1)]
        );
        // Hysteresis: a current target is kept by nearest while within the bonus.
        let current = [Some(1), None];
        let keep = AssignmentProblem {
            current: &current,
            ..problem
        };
        let far_keep = CoordinationConfig {
            keep_bonus: 10.0,
            ..config
        };
        assert_eq!(assign_nearest(&far_keep, &keep)[0], Some(1));
        assert_eq!(assign_nearest(&config, &keep)[0], Some(0));
    }

    #[test]
    fn burgard_spreads_robots_out() {
        // Two robots side by side, two targets close together on the left and one far right.
        let targets = [
            Vec2::new(0.0, 0.0),
            Vec2::new(0.5, 0.0),
            Vec2::new(20.0, 0.0),
        ];
        let gains = [10.0, 10.0, 10.0];
        let robots = [Vec2::new(5.0, 0.0), Vec2::new(5.0, 1.0)];
        let costs = straight_line_costs(&robots, &targets);
        let problem = AssignmentProblem {
            targets_m: &targets,
            gains: &gains,
            costs_m: &costs,
            robots: 2,
            current: &[],
        };
        let greedy = assign_greedy_burgard(&CoordinationConfig::default(), &problem);
        assert_eq!(greedy[0], Some(1), "robot 0 takes the nearest target");
        assert_eq!(
            greedy[1],
            Some(2),
            "robot 1 goes far instead of next to robot 0's target: {greedy:?}"
        );
        let no_discount = assign_greedy_burgard(
            &CoordinationConfig {
                discount: 0.0,
                ..Default::default()
            },
            &problem,
        );
        assert_eq!(
            no_discount,
            vec![Some(1), Some(1)],
            "without coordination both go to the same place"
        );
    }

    #[test]
    fn two_robots_on_a_shared_map_take_both_ends() {
        let map = corridor();
        let frontiers = frontiers_of(&map);
        let targets: Vec<Vec2> = frontiers.frontiers().iter().map(|f| f.goal_m).collect();
        let gains: Vec<Real> = frontiers
            .frontiers()
            .iter()
            .map(|f| information_gain(&GainModel::FrontierLength, &map, f))
            .collect();
        // Both robots are nearer the left end; robot 1 only slightly.
        let mut fields = vec![field(), field()];
        fields[0].compute(&map, Vec2::new(3.0, 2.0));
        fields[1].compute(&map, Vec2::new(4.5, 2.0));
        let costs = assignment_costs(&fields, &targets);
        let problem = AssignmentProblem {
            targets_m: &targets,
            gains: &gains,
            costs_m: &costs,
            robots: 2,
            current: &[],
        };
        let config = CoordinationConfig::default();
        assert_eq!(
            assign_greedy_burgard(&config, &problem),
            vec![Some(0), Some(1)],
            "the second robot goes to the other end"
        );
        assert_eq!(assign_hungarian(&config, &problem), vec![Some(0), Some(1)]);
        // Hysteresis: robots already driving to the other ends keep them.
        let current = [Some(1), Some(0)];
        let keep = AssignmentProblem {
            current: &current,
            ..problem
        };
        assert_eq!(
            assign_greedy_burgard(&config, &keep),
            vec![Some(1), Some(0)]
        );
        assert_eq!(assign_hungarian(&config, &keep), vec![Some(1), Some(0)]);
    }

    #[test]
    fn hungarian_handles_unreachable_and_surplus_robots() {
        let targets = [Vec2::ZERO, Vec2::new(10.0, 0.0)];
        let gains = [5.0, 5.0];
        let costs = [Some(1.0), None, Some(2.0), Some(3.0), None, None];
        let problem = AssignmentProblem {
            targets_m: &targets,
            gains: &gains,
            costs_m: &costs,
            robots: 3,
            current: &[],
        };
        let a = assign_hungarian(&CoordinationConfig::default(), &problem);
        assert_eq!(
            a,
            vec![Some(0), Some(1), None],
            "robot 2 reaches nothing; robot 1 takes the far one"
        );
    }

    #[test]
    fn hungarian_matches_pathfinding_kuhn_munkres() {
        let mut rng = RngStream::from_seed(3);
        for trial in 0..40 {
            let rows = 1 + (rng.uniform() * 6.0) as usize;
            let cols = rows + (rng.uniform() * 4.0) as usize;
            let weights: Vec<i64> = (0..rows * cols)
                .map(|_| (rng.uniform() * 100.0) as i64)
                .collect();
            let matrix = pathfinding::matrix::Matrix::from_vec(rows, cols, weights.clone())
                .expect("rows * cols");
            let (best, _) = pathfinding::kuhn_munkres::kuhn_munkres(&matrix);
            let cost: Vec<f64> = weights.iter().map(|w| -(*w as f64)).collect();
            let ours = hungarian_min_cost(&cost, rows, cols);
            let total: i64 = ours
                .iter()
                .enumerate()
                .map(|(r, c)| weights[r * cols + c.expect("every row assigned")])
                .sum();
            assert_eq!(total, best, "trial {trial}: {rows}x{cols}");
            let mut cols_used: Vec<usize> = ours.iter().flatten().copied().collect();
            cols_used.sort_unstable();
            cols_used.dedup();
            assert_eq!(cols_used.len(), rows, "one column per row");
            // The transposed problem gives the same total.
            let transposed: Vec<f64> = (0..rows * cols)
                .map(|k| cost[(k % rows) * cols + k / rows])
                .collect();
            let by_col = hungarian_min_cost(&transposed, cols, rows);
            let total_t: i64 = by_col
                .iter()
                .enumerate()
                .filter_map(|(c, r)| r.map(|r| weights[r * cols + c]))
                .sum();
            assert_eq!(total_t, best, "trial {trial} transposed");
        }
    }
}
