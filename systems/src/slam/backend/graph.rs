//! A pose graph on SE(2) and its optimisation: Levenberg-Marquardt over the relative-pose
//! errors of the edges (Grisetti et al. 2010, "A tutorial on graph-based SLAM"), with a Huber
//! loss on the loop-closure edges so that one false match cannot bend the map, and the sparse
//! normal equations solved by [`super::sparse::BlockSystem`]. The first node is held by a
//! strong prior (the map frame stays where the first scan put it).

#![allow(
    clippy::needless_range_loop,
    reason = "3 x 3 block arithmetic reads clearest with indices"
)]

use super::sparse::{Block, BlockSystem, ZERO};

/// A pose in double precision: `(x, y, theta)`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Pose {
    /// x, metres.
    pub x: f64,
    /// y, metres.
    pub y: f64,
    /// Heading, radians.
    pub theta: f64,
}

fn wrap(a: f64) -> f64 {
    let mut w = a.rem_euclid(std::f64::consts::TAU);
    if w > std::f64::consts::PI {
        w -= std::f64::consts::TAU;
    }
    w
}

impl Pose {
    /// A pose.
    pub fn new(x: f64, y: f64, theta: f64) -> Self {
        Self { x, y, theta }
    }

    /// `self * other`.
    pub fn compose(&self, other: &Pose) -> Pose {
        let (s, c) = self.theta.sin_cos();
        Pose::new(
            self.x + c * other.x - s * other.y,
            self.y + s * other.x + c * other.y,
            wrap(self.theta + other.theta),
        )
    }

    /// `self^-1 * other`.
    pub fn between(&self, other: &Pose) -> Pose {
        let (s, c) = self.theta.sin_cos();
        let (dx, dy) = (other.x - self.x, other.y - self.y);
        Pose::new(
            c * dx + s * dy,
            -s * dx + c * dy,
            wrap(other.theta - self.theta),
        )
    }
}

/// What an edge stands for (loop closures get the robust loss).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EdgeKind {
    /// Consecutive keyframes: the front end's relative motion.
    Odometry,
    /// A scan matched against an older submap.
    LoopClosure,
}

/// A measured relative pose `from^-1 * to` with its information (inverse covariance) as
/// standard deviations along x, y (in the `from` frame) and theta.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Edge {
    /// Index of the first node.
    pub from: usize,
    /// Index of the second node.
    pub to: usize,
    /// The measurement.
    pub measured: Pose,
    /// Standard deviations `(x, y, theta)`, metres and radians.
    pub sigma: [f64; 3],
    /// Odometry or loop closure.
    pub kind: EdgeKind,
}

/// Settings of [`PoseGraph::optimize`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OptimizeSettings {
    /// Largest number of Levenberg-Marquardt iterations.
    pub max_iterations: usize,
    /// The Huber threshold of loop-closure edges, in standard deviations (of the whitened
    /// error norm).
    pub huber_sigmas: f64,
    /// Stop when the step's largest translation is below this, metres.
    pub tolerance_m: f64,
}

impl Default for OptimizeSettings {
    fn default() -> Self {
        Self {
            max_iterations: 20,
            huber_sigmas: 2.0,
            tolerance_m: 1e-4,
        }
    }
}

/// What [`PoseGraph::optimize`] did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct OptimizeReport {
    /// Iterations run.
    pub iterations: usize,
    /// The robust cost before and after.
    pub cost_before: f64,
    /// The robust cost after.
    pub cost_after: f64,
}

/// Nodes (poses) and edges (relative-pose measurements).
#[derive(Clone, Debug, Default)]
pub struct PoseGraph {
    /// The current estimate of every node.
    pub nodes: Vec<Pose>,
    /// The measurements.
    pub edges: Vec<Edge>,
}

/// The whitened error of an edge (its error over its standard deviations).
fn whitened_error(nodes: &[Pose], e: &Edge) -> [f64; 3] {
    let xi = nodes[e.from];
    let xj = nodes[e.to];
    let (si, ci) = xi.theta.sin_cos();
    let (sz, cz) = e.measured.theta.sin_cos();
    let (dx, dy) = (xj.x - xi.x, xj.y - xi.y);
    // R_i^T (t_j - t_i)
    let (lx, ly) = (ci * dx + si * dy, -si * dx + ci * dy);
    // e_t = R_z^T (R_i^T (t_j - t_i) - t_z), e_theta = theta_j - theta_i - theta_z
    let (ux, uy) = (lx - e.measured.x, ly - e.measured.y);
    let err = [
        cz * ux + sz * uy,
        -sz * ux + cz * uy,
        wrap(xj.theta - xi.theta - e.measured.theta),
    ];
    let mut we = err;
    for r in 0..3 {
        we[r] *= 1.0 / e.sigma[r];
    }
    we
}

/// Whitened error, Jacobians (of the whitened error) with respect to both nodes.
fn linearize(nodes: &[Pose], e: &Edge) -> ([f64; 3], Block, Block) {
    let xi = nodes[e.from];
    let xj = nodes[e.to];
    let (si, ci) = xi.theta.sin_cos();
    let (sz, cz) = e.measured.theta.sin_cos();
    let (dx, dy) = (xj.x - xi.x, xj.y - xi.y);
    // d(R_i^T d)/d theta_i = [[-s, c], [-c, -s]] d
    let (gx, gy) = (-si * dx + ci * dy, -ci * dx - si * dy);
    let rz_t = [[cz, sz], [-sz, cz]];
    let ri_t = [[ci, si], [-si, ci]];
    let mut a = ZERO;
    let mut b = ZERO;
    for r in 0..2 {
        for c in 0..2 {
            let m = rz_t[r][0] * ri_t[0][c] + rz_t[r][1] * ri_t[1][c];
            a[r][c] = -m;
            b[r][c] = m;
        }
        a[r][2] = rz_t[r][0] * gx + rz_t[r][1] * gy;
    }
    a[2][2] = -1.0;
    b[2][2] = 1.0;
    for r in 0..3 {
        let w = 1.0 / e.sigma[r];
        for c in 0..3 {
            a[r][c] *= w;
            b[r][c] *= w;
        }
    }
    (whitened_error(nodes, e), a, b)
}

/// The Huber weight and cost of a whitened squared error `s2`.
fn robust(kind: EdgeKind, s2: f64, delta: f64) -> (f64, f64) {
    if kind == EdgeKind::Odometry || s2 <= delta * delta {
        (1.0, s2)
    } else {
        let s = s2.sqrt();
        (delta / s, 2.0 * delta * s - delta * delta)
    }
}

/// Information of the prior holding the first node.
const PRIOR_WEIGHT: f64 = 1e8;

impl PoseGraph {
    /// Adds a node; returns its index.
    pub fn add_node(&mut self, pose: Pose) -> usize {
        self.nodes.push(pose);
        self.nodes.len() - 1
    }

    /// Adds an edge.
    pub fn add_edge(&mut self, edge: Edge) {
        debug_assert!(edge.from < self.nodes.len() && edge.to < self.nodes.len());
        self.edges.push(edge);
    }

    /// The robust cost of the current estimate.
    pub fn cost(&self, settings: &OptimizeSettings) -> f64 {
        Self::cost_of(&self.nodes, &self.edges, settings)
    }

    fn cost_of(nodes: &[Pose], edges: &[Edge], settings: &OptimizeSettings) -> f64 {
        edges
            .iter()
            .map(|e| {
                let s2 = whitened_error(nodes, e).iter().map(|v| v * v).sum::<f64>();
                robust(e.kind, s2, settings.huber_sigmas).1
            })
            .sum()
    }

    /// Optimises the node estimates (Levenberg-Marquardt, iteratively reweighted Huber).
    pub fn optimize(&mut self, settings: &OptimizeSettings) -> OptimizeReport {
        let n = self.nodes.len();
        let mut report = OptimizeReport {
            cost_before: self.cost(settings),
            ..OptimizeReport::default()
        };
        report.cost_after = report.cost_before;
        if n < 2 || self.edges.is_empty() {
            return report;
        }
        let mut lambda = 1e-6;
        let mut cost = report.cost_before;
        for _ in 0..settings.max_iterations {
            report.iterations += 1;
            let mut system = BlockSystem::new(n);
            let mut rhs = vec![[0.0f64; 3]; n];
            for e in &self.edges {
                let (err, a, b) = linearize(&self.nodes, e);
                let s2 = err.iter().map(|v| v * v).sum::<f64>();
                let (w, _) = robust(e.kind, s2, settings.huber_sigmas);
                let mut haa = ZERO;
                let mut hab = ZERO;
                let mut hbb = ZERO;
                for r in 0..3 {
                    for c in 0..3 {
                        let (mut s_aa, mut s_ab, mut s_bb) = (0.0, 0.0, 0.0);
                        for k in 0..3 {
                            s_aa += a[k][r] * a[k][c];
                            s_ab += a[k][r] * b[k][c];
                            s_bb += b[k][r] * b[k][c];
                        }
                        haa[r][c] = w * s_aa;
                        hab[r][c] = w * s_ab;
                        hbb[r][c] = w * s_bb;
                    }
                    let (mut ga, mut gb) = (0.0, 0.0);
                    for k in 0..3 {
                        ga += a[k][r] * err[k];
                        gb += b[k][r] * err[k];
                    }
                    rhs[e.from][r] -= w * ga;
                    rhs[e.to][r] -= w * gb;
                }
                system.add(e.from, e.from, &haa);
                system.add(e.from, e.to, &hab);
                system.add(e.to, e.to, &hbb);
            }
            let prior: Block = [
                [PRIOR_WEIGHT, 0.0, 0.0],
                [0.0, PRIOR_WEIGHT, 0.0],
                [0.0, 0.0, PRIOR_WEIGHT],
            ];
            system.add(0, 0, &prior);
            let mut accepted = false;
            for _ in 0..8 {
                let mut damped = system.clone();
                damped.damp(lambda);
                let Ok(step) = damped.solve(&rhs) else {
                    lambda *= 10.0;
                    continue;
                };
                let candidate: Vec<Pose> = self
                    .nodes
                    .iter()
                    .zip(&step)
                    .map(|(p, d)| Pose::new(p.x + d[0], p.y + d[1], wrap(p.theta + d[2])))
                    .collect();
                let new_cost = Self::cost_of(&candidate, &self.edges, settings);
                if new_cost <= cost {
                    let largest = step.iter().map(|d| d[0].hypot(d[1])).fold(0.0f64, f64::max);
                    self.nodes = candidate;
                    cost = new_cost;
                    lambda = (lambda * 0.1).max(1e-9);
                    accepted = largest > settings.tolerance_m;
                    break;
                }
                lambda *= 10.0;
            }
            if !accepted {
                break;
            }
        }
        report.cost_after = cost;
        report
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A square loop of 4 x 10 steps with drifting odometry and one loop-closure edge.
    fn square(drift_rad: f64) -> (PoseGraph, Vec<Pose>) {
        let mut truth = vec![Pose::default()];
        let step = Pose::new(0.5, 0.0, 0.0);
        let turn = Pose::new(0.5, 0.0, std::f64::consts::FRAC_PI_2);
        let mut graph = PoseGraph::default();
        graph.add_node(Pose::default());
        for k in 1..=40 {
            let motion = if k % 10 == 0 { turn } else { step };
            let last = *truth.last().expect("a pose");
            truth.push(last.compose(&motion));
            // The odometry turns a little too much every step.
            let measured = Pose::new(motion.x, motion.y, motion.theta + drift_rad);
            let prev = graph.nodes[k - 1];
            graph.add_node(prev.compose(&measured));
            graph.add_edge(Edge {
                from: k - 1,
                to: k,
                measured,
                sigma: [0.02, 0.02, 0.01],
                kind: EdgeKind::Odometry,
            });
        }
        (graph, truth)
    }

    fn worst_error(graph: &PoseGraph, truth: &[Pose]) -> f64 {
        graph
            .nodes
            .iter()
            .zip(truth)
            .map(|(a, b)| (a.x - b.x).hypot(a.y - b.y))
            .fold(0.0, f64::max)
    }

    #[test]
    fn a_loop_closure_pulls_a_drifted_square_back_together() {
        let (mut graph, truth) = square(0.01);
        let before = worst_error(&graph, &truth);
        assert!(before > 0.5, "the drift bends the square: {before}");
        // The last pose is back at the start (the truth says so exactly).
        graph.add_edge(Edge {
            from: 0,
            to: 40,
            measured: truth[0].between(&truth[40]),
            sigma: [0.02, 0.02, 0.01],
            kind: EdgeKind::LoopClosure,
        });
        let report = graph.optimize(&OptimizeSettings::default());
        let after = worst_error(&graph, &truth);
        assert!(report.cost_after < report.cost_before);
        assert!(after < 0.15 * before, "before {before}, after {after}");
        let first = graph.nodes[0];
        assert!(
            first.x.abs() < 1e-6 && first.y.abs() < 1e-6 && first.theta.abs() < 1e-6,
            "the first node stays put: {first:?}"
        );
    }

    #[test]
    fn a_false_loop_closure_is_outweighed_by_the_robust_loss() {
        let (mut graph, truth) = square(0.0);
        // A wrong closure: node 20 (the far corner) claimed to be at the start.
        graph.add_edge(Edge {
            from: 0,
            to: 20,
            measured: Pose::default(),
            sigma: [0.05, 0.05, 0.02],
            kind: EdgeKind::LoopClosure,
        });
        // A right one.
        graph.add_edge(Edge {
            from: 0,
            to: 40,
            measured: truth[0].between(&truth[40]),
            sigma: [0.05, 0.05, 0.02],
            kind: EdgeKind::LoopClosure,
        });
        graph.optimize(&OptimizeSettings::default());
        // Without the robust loss the false edge would drag node 20 about 2 m; Huber keeps the
        // damage to a fraction of that.
        let err = worst_error(&graph, &truth);
        assert!(err < 1.0, "worst error {err}");
    }
}
