//! The pose-graph back end over the Hector front end (after Hess et al. 2016, Cartographer):
//!
//! - every scan the front end integrates into its map becomes a **keyframe**, a node of the
//!   [`graph::PoseGraph`], tied to the previous keyframe by the front end's relative motion;
//! - consecutive keyframes are grouped into **submaps**, small Hector maps in the frame of their
//!   first keyframe; a submap is frozen when full;
//! - each new keyframe (every `search_every` of them) is matched against the frozen submaps
//!   near it, older than the recent ones, by the branch-and-bound correlative matcher
//!   ([`correlative`]) over a search window, refined by Gauss-Newton against the submap and
//!   verified by score and by the conditioning of the refined match; an accepted match is a
//!   **loop closure** edge (robust loss) from the submap's first keyframe to the new one;
//! - after a loop closure the graph is optimised ([`graph::PoseGraph::optimize`]) and, when a
//!   pose moved by more than `rerender_m`, the front end's map is re-rendered from every
//!   keyframe's scan at its optimised pose and the front end continues from the corrected pose
//!   (see [`crate::slam::GraphSlam`]).
//!
//! Everything runs synchronously when called, in input order: no background work, so results
//! do not depend on time or threads.

pub mod correlative;
pub mod graph;
pub mod sparse;

use super::{HectorConfig, HectorMatcher, MapPyramid};
use correlative::{MatchGrid, SearchWindow};
use graph::{Edge, EdgeKind, OptimizeSettings, Pose, PoseGraph};
use rove_engine::math::{Pose2, Real, Vec2};

/// Settings of the back end ([`LoopClosure`]).
#[derive(Clone, Debug, PartialEq)]
pub struct LoopClosureConfig {
    /// Keyframes per submap. Default 20.
    pub keyframes_per_submap: usize,
    /// Search for loop closures at every n-th keyframe. Default 2.
    pub search_every: usize,
    /// The newest frozen submaps that are not searched (they share the recent trajectory with
    /// the keyframe, so a match there closes no loop). Default 1.
    pub recent_submaps_skipped: usize,
    /// Largest distance from a keyframe to a submap's centre to search it, metres. Default 10.
    pub candidate_distance_m: Real,
    /// Half width of the translation search window, metres. Default 2.
    pub window_linear_m: Real,
    /// Half width of the rotation search window, radians. Default 0.35 (20 degrees).
    pub window_angular_rad: Real,
    /// Smallest correlative score (mean probability of the points) to accept. Default 0.6.
    pub min_score: Real,
    /// The refined match must keep at least this share of the points in the submap's known
    /// cells. Default 0.6.
    pub min_points_in_map: Real,
    /// The refined match's translational Hessian must have its eigenvalues within this ratio
    /// (a corridor constrains one direction only and closes no loop). Default 0.05.
    pub min_eigen_ratio: f64,
    /// The refined match may move from the correlative one by at most this, metres. Default 0.15.
    pub max_refinement_m: Real,
    /// Points of a keyframe used for the search (evenly subsampled). Default 250.
    pub search_points: usize,
    /// Levels of the branch-and-bound pyramid. Default 7.
    pub depth: usize,
    /// Standard deviations `(x, y, theta)` of the front end's motion between keyframes.
    /// Default 0.02 m, 0.02 m, 0.008 rad.
    pub odometry_sigma: [f64; 3],
    /// Standard deviations of a loop closure. Default 0.03 m, 0.03 m, 0.015 rad.
    pub loop_sigma: [f64; 3],
    /// Re-render the map when an optimisation moves any keyframe by more than this, metres.
    /// Default 0.02.
    pub rerender_m: f64,
    /// The optimiser's settings.
    pub optimize: OptimizeSettings,
}

impl Default for LoopClosureConfig {
    fn default() -> Self {
        Self {
            keyframes_per_submap: 20,
            search_every: 2,
            recent_submaps_skipped: 1,
            candidate_distance_m: 10.0,
            window_linear_m: 2.0,
            window_angular_rad: 0.35,
            min_score: 0.6,
            min_points_in_map: 0.6,
            min_eigen_ratio: 0.05,
            max_refinement_m: 0.15,
            search_points: 250,
            depth: 7,
            odometry_sigma: [0.02, 0.02, 0.008],
            loop_sigma: [0.03, 0.03, 0.015],
            rerender_m: 0.02,
            optimize: OptimizeSettings::default(),
        }
    }
}

/// One keyframe: a node of the graph and the scan it integrated.
#[derive(Clone, Debug)]
pub struct Keyframe {
    /// The front end's pose of the keyframe, in the front end's frame after the last
    /// re-anchoring (what later scans' poses are relative to).
    pub frontend_pose: Pose2,
    /// Scan end points (sensor frame).
    pub hits: Vec<Vec2>,
    /// End points of beams without a return (sensor frame).
    pub clears: Vec<Vec2>,
    /// The submap it was inserted into.
    pub submap: usize,
}

/// A submap: consecutive keyframes' scans in the frame of its first keyframe.
#[derive(Clone, Debug)]
pub struct Submap {
    /// The first keyframe (the graph node whose pose is the submap's).
    pub anchor: usize,
    /// Keyframes inserted.
    pub keyframes: Vec<usize>,
    /// The map, in the anchor's frame.
    map: MapPyramid,
    /// The branch-and-bound grid, once frozen.
    grid: Option<MatchGrid>,
    /// Mean position of its keyframes, anchor frame.
    centre: Vec2,
}

/// An accepted loop closure.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LoopConstraint {
    /// The submap's anchor keyframe.
    pub from_keyframe: usize,
    /// The keyframe matched.
    pub to_keyframe: usize,
    /// The submap.
    pub submap: usize,
    /// The correlative score.
    pub score: Real,
    /// The measured pose of `to` in `from`'s frame.
    pub measured: Pose2,
}

/// Counters of the back end's work.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BackendStats {
    /// Correlative searches run.
    pub searches: usize,
    /// Of them, matches that passed the score but failed verification.
    pub rejected: usize,
    /// Loop closures accepted.
    pub closures: usize,
    /// Graph optimisations.
    pub optimizations: usize,
    /// Map re-renderings.
    pub rerenders: usize,
}

/// What [`LoopClosure::add_keyframe`] asks of the front end.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Correction {
    /// The optimised pose of the keyframe just added (the front end's current pose).
    pub pose: Pose2,
    /// True when the map must be re-rendered ([`LoopClosure::render`]).
    pub rerender: bool,
}

/// The back end: keyframes, submaps, the pose graph and its loop closures.
#[derive(Clone, Debug)]
pub struct LoopClosure {
    config: LoopClosureConfig,
    hector: HectorConfig,
    matcher: HectorMatcher,
    keyframes: Vec<Keyframe>,
    submaps: Vec<Submap>,
    graph: PoseGraph,
    closures: Vec<LoopConstraint>,
    stats: BackendStats,
    /// Poses of the keyframes when the map was last rendered.
    rendered: Vec<Pose>,
}

fn to_pose(p: &Pose2) -> Pose {
    Pose::new(p.x as f64, p.y as f64, p.theta as f64)
}

fn to_pose2(p: &Pose) -> Pose2 {
    Pose2::new(p.x as Real, p.y as Real, p.theta as Real)
}

impl LoopClosure {
    /// A back end for a front end with `hector` settings (the submaps use its resolution and
    /// levels).
    pub fn new(config: LoopClosureConfig, hector: &HectorConfig) -> Self {
        let mut hector = hector.clone();
        // Submaps are small: start them at the LiDAR's reach, they grow as needed.
        hector.initial_map_size_m = (2.0 * hector.range_max_m).clamp(4.0, 40.0);
        Self {
            matcher: HectorMatcher::new(&hector),
            hector,
            config,
            keyframes: Vec::new(),
            submaps: Vec::new(),
            graph: PoseGraph::default(),
            closures: Vec::new(),
            stats: BackendStats::default(),
            rendered: Vec::new(),
        }
    }

    /// The settings.
    pub fn config(&self) -> &LoopClosureConfig {
        &self.config
    }

    /// The keyframes, in order.
    pub fn keyframes(&self) -> &[Keyframe] {
        &self.keyframes
    }

    /// The optimised pose of keyframe `k`.
    pub fn keyframe_pose(&self, k: usize) -> Pose2 {
        to_pose2(&self.graph.nodes[k])
    }

    /// The accepted loop closures, in order.
    pub fn closures(&self) -> &[LoopConstraint] {
        &self.closures
    }

    /// Counters.
    pub fn stats(&self) -> BackendStats {
        self.stats
    }

    /// Adds the scan the front end just integrated at `frontend_pose`; returns the correction
    /// when a loop closure moved the graph.
    pub fn add_keyframe(
        &mut self,
        frontend_pose: Pose2,
        hits: &[Vec2],
        clears: &[Vec2],
    ) -> Option<Correction> {
        let k = self.keyframes.len();
        let estimate = match self.keyframes.last() {
            None => to_pose(&frontend_pose),
            Some(last) => {
                let measured = to_pose(&last.frontend_pose.between(&frontend_pose));
                let estimate = self.graph.nodes[k - 1].compose(&measured);
                self.graph.add_node(estimate);
                self.graph.add_edge(Edge {
                    from: k - 1,
                    to: k,
                    measured,
                    sigma: self.config.odometry_sigma,
                    kind: EdgeKind::Odometry,
                });
                estimate
            }
        };
        if k == 0 {
            self.graph.add_node(estimate);
        }
        // Into the active submap (a new one when there is none or it is full).
        let start_new = self
            .submaps
            .last()
            .is_none_or(|s| s.keyframes.len() >= self.config.keyframes_per_submap);
        if start_new {
            if let Some(full) = self.submaps.last_mut() {
                full.grid = Some(match_grid(&full.map, self.config.depth));
            }
            self.submaps.push(Submap {
                anchor: k,
                keyframes: Vec::new(),
                map: MapPyramid::new(&self.hector, Vec2::ZERO),
                grid: None,
                centre: Vec2::ZERO,
            });
        }
        let s = self.submaps.len() - 1;
        {
            let submap = &mut self.submaps[s];
            let in_submap = to_pose2(&self.graph.nodes[submap.anchor].between(&estimate));
            submap.map.integrate_scan(&in_submap, hits, clears);
            let n = submap.keyframes.len() as Real;
            submap.centre = (submap.centre * n + in_submap.translation()) / (n + 1.0);
            submap.keyframes.push(k);
        }
        self.keyframes.push(Keyframe {
            frontend_pose,
            hits: hits.to_vec(),
            clears: clears.to_vec(),
            submap: s,
        });
        if k % self.config.search_every.max(1) != 0 {
            return None;
        }
        let found = self.search_loop_closures(k, hits);
        if found == 0 {
            return None;
        }
        let before = self.graph.nodes.clone();
        self.graph.optimize(&self.config.optimize);
        self.stats.optimizations += 1;
        // How far the map drawn so far is off: keyframes rendered since are compared with where
        // they were drawn, the others with their estimate before this optimisation.
        let moved = self
            .graph
            .nodes
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let q = self.rendered.get(i).unwrap_or(&before[i]);
                (p.x - q.x).hypot(p.y - q.y)
            })
            .fold(0.0f64, f64::max);
        let corrected = to_pose2(&self.graph.nodes[k]);
        // Later scans are relative to this keyframe in the front end's corrected frame.
        self.keyframes[k].frontend_pose = corrected;
        let rerender = moved > self.config.rerender_m;
        Some(Correction {
            pose: corrected,
            rerender,
        })
    }

    /// Matches keyframe `k` against the frozen submaps near it; adds the accepted closures to
    /// the graph and returns how many.
    fn search_loop_closures(&mut self, k: usize, hits: &[Vec2]) -> usize {
        let here = self.graph.nodes[k];
        let stride = hits.len().div_ceil(self.config.search_points.max(1)).max(1);
        let points: Vec<Vec2> = hits.iter().step_by(stride).copied().collect();
        if points.len() < 20 {
            return 0;
        }
        let current = self.keyframes[k].submap;
        let last_searchable = current.saturating_sub(self.config.recent_submaps_skipped);
        let mut accepted = 0;
        for s in 0..last_searchable {
            let submap = &self.submaps[s];
            let Some(grid) = &submap.grid else {
                continue;
            };
            let anchor = self.graph.nodes[submap.anchor];
            let guess = anchor.between(&here);
            let d = (Vec2::new(guess.x as Real, guess.y as Real) - submap.centre).length();
            if d > self.config.candidate_distance_m {
                continue;
            }
            self.stats.searches += 1;
            let window = SearchWindow {
                linear_m: self.config.window_linear_m,
                angular_rad: self.config.window_angular_rad,
            };
            let Some(found) = grid.search(
                &points,
                (guess.x as Real, guess.y as Real, guess.theta as Real),
                window,
                self.config.min_score,
            ) else {
                continue;
            };
            let coarse = Pose2::new(found.x, found.y, found.theta);
            let (refined, _) = self
                .matcher
                .match_scan_from(hits, &submap.map, &[coarse], None);
            let h = &refined.hessian;
            let (small, large, _) = super::matcher::eigen_sym2(h[0][0], h[0][1], h[1][1]);
            let moved = (refined.pose.translation() - coarse.translation()).length();
            let in_map = refined.points_in_map as Real / hits.len().max(1) as Real;
            let ok = refined.pose.is_finite()
                && large > 0.0
                && small >= self.config.min_eigen_ratio * large
                && moved <= self.config.max_refinement_m
                && in_map >= self.config.min_points_in_map;
            if !ok {
                self.stats.rejected += 1;
                continue;
            }
            let measured = refined.pose;
            self.graph.add_edge(Edge {
                from: submap.anchor,
                to: k,
                measured: to_pose(&measured),
                sigma: self.config.loop_sigma,
                kind: EdgeKind::LoopClosure,
            });
            self.closures.push(LoopConstraint {
                from_keyframe: submap.anchor,
                to_keyframe: k,
                submap: s,
                score: found.score,
                measured,
            });
            self.stats.closures += 1;
            accepted += 1;
        }
        accepted
    }

    /// A map of every keyframe's scan at its optimised pose (what the front end continues
    /// in after a correction), with the front end's settings.
    pub fn render(&mut self, config: &HectorConfig) -> Option<MapPyramid> {
        if self.keyframes.is_empty() {
            return None;
        }
        let mut map = MapPyramid::new(config, self.keyframe_pose(0).translation());
        for (k, keyframe) in self.keyframes.iter().enumerate() {
            map.integrate_scan(&self.keyframe_pose(k), &keyframe.hits, &keyframe.clears);
        }
        self.rendered = self.graph.nodes.clone();
        self.stats.rerenders += 1;
        Some(map)
    }
}

/// The branch-and-bound grid of a submap: its finest level's probabilities (unknown cells low,
/// so that matching into unexplored space earns nothing), padded so that coarse levels bound
/// the poses near its edges too.
fn match_grid(map: &MapPyramid, depth: usize) -> MatchGrid {
    let finest = map.finest();
    let g = *finest.geometry();
    let pad = 1usize << depth.saturating_sub(1);
    let (w, h) = (g.width as usize + 2 * pad, g.height as usize + 2 * pad);
    let mut p = vec![0.0 as Real; w * h];
    for y in 0..g.height {
        for x in 0..g.width {
            let i = g.index(x, y);
            let value = if finest.log_odds()[i] == 0.0 {
                0.1
            } else {
                finest.centred_probabilities()[i] + 0.5
            };
            p[(y as usize + pad) * w + x as usize + pad] = value;
        }
    }
    MatchGrid::new(
        g.origin_m - Vec2::splat(pad as Real * g.cell_m),
        g.cell_m,
        w,
        h,
        &p,
        depth,
    )
}
