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

use super::pyramid::ScanToIntegrate;
use super::{HectorConfig, HectorMatcher, MapPyramid};
use correlative::{Exclusion, MatchGrid, SearchWindow};
use graph::{Edge, EdgeKind, OptimizeSettings, Pose, PoseGraph};
use rayon::prelude::*;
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
    /// The best match farther than `unique_radius_m` / `unique_radius_rad` from the best must
    /// score below this share of its score. Default 0.9.
    pub max_rival_score: Real,
    /// See `max_rival_score`, metres. Default 0.5.
    pub unique_radius_m: Real,
    /// See `max_rival_score`, radians. Default 0.1.
    pub unique_radius_rad: Real,
    /// The refined match may move from the correlative one by at most this, metres. Default 0.15.
    pub max_refinement_m: Real,
    /// Points of a keyframe used for the search (evenly subsampled). Default 200.
    pub search_points: usize,
    /// Only points this near the sensor take part in the search, metres. Default 12.
    pub search_range_m: Real,
    /// Submaps searched per keyframe at most (the nearest). Default 3.
    pub max_candidates: usize,
    /// Levels of the branch-and-bound pyramid. Default 7.
    pub depth: usize,
    /// Standard deviations `(x, y, theta)` of the front end's motion between keyframes.
    /// Default 0.02 m, 0.02 m, 0.008 rad.
    pub odometry_sigma: [f64; 3],
    /// Standard deviations of a loop closure. Default 0.06 m, 0.06 m, 0.03 rad.
    pub loop_sigma: [f64; 3],
    /// Re-render the map when an optimisation moves any keyframe by more than this, metres.
    /// Default 0.03.
    pub rerender_m: f64,
    /// Optimise at most every this many keyframes (loop closures found in between wait).
    /// Default 10.
    pub optimize_every: usize,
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
            max_rival_score: 0.9,
            unique_radius_m: 0.5,
            unique_radius_rad: 0.1,
            max_refinement_m: 0.15,
            search_points: 200,
            search_range_m: 12.0,
            max_candidates: 3,
            depth: 7,
            odometry_sigma: [0.02, 0.02, 0.008],
            loop_sigma: [0.06, 0.06, 0.03],
            rerender_m: 0.03,
            optimize_every: 10,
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
    /// The bounding box of its points and the sensor (sensor frame).
    pub extent: (Vec2, Vec2),
}

/// A submap: consecutive keyframes' scans in the frame of its first keyframe.
#[derive(Clone, Debug)]
pub struct Submap {
    /// The first keyframe (the graph node whose pose is the submap's).
    pub anchor: usize,
    /// Keyframes inserted: `anchor..anchor + keyframes`.
    pub keyframes: usize,
    /// The map, in the anchor's frame.
    map: MapPyramid,
    /// The branch-and-bound grid, once frozen.
    grid: Option<MatchGrid>,
    /// Mean position of its keyframes, anchor frame.
    centre: Vec2,
}

/// What matching a keyframe against one submap came to ([`LoopClosure::match_submap`]).
enum Outcome {
    /// The submap has no search grid.
    Skipped,
    /// Nothing scored well enough.
    NoMatch,
    /// The best pose lay on the window's edge, or another pose scored nearly as well.
    Ambiguous,
    /// The refined match failed verification.
    Rejected,
    /// A loop closure: the keyframe's pose in the submap's anchor frame, and the score.
    Accepted { measured: Pose2, score: Real },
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

/// Counters of the back end's work (the closures accepted are [`LoopClosure::closures`]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BackendStats {
    /// Correlative searches run.
    pub searches: usize,
    /// Of them, matches that passed the score but failed verification.
    pub rejected: usize,
    /// Of them, matches rejected because another pose scored nearly as well, or because the
    /// best lay on the edge of the search window.
    pub ambiguous: usize,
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
    /// Loop closures added since the last optimisation.
    pending_closures: usize,
    /// The keyframe of the last optimisation.
    last_optimized: usize,
    /// A map no longer used (the front end's before the last re-rendering), whose memory the
    /// next re-rendering reuses.
    spare: Option<MapPyramid>,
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
        // Submaps are small and matched only at the finest level (the correlative search has
        // already found the pose to a cell): one level, starting small, growing as needed.
        hector.initial_map_size_m = hector.range_max_m.clamp(4.0, 20.0);
        hector.levels = 1;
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
            pending_closures: 0,
            last_optimized: 0,
            spare: None,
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
            .is_none_or(|s| s.keyframes >= self.config.keyframes_per_submap);
        if start_new {
            self.submaps.push(Submap {
                anchor: k,
                keyframes: 0,
                map: MapPyramid::new(&self.hector, Vec2::ZERO),
                grid: None,
                centre: Vec2::ZERO,
            });
        }
        let current = self.submaps.len() - 1;
        let searching = k.is_multiple_of(self.config.search_every.max(1));
        let last_searchable = current.saturating_sub(self.config.recent_submaps_skipped);
        // The submap just filled is frozen (its search grid built). When the search cannot
        // reach it (the newest are skipped), that and the scan's insertion into the active
        // submap run on one rayon task while the search runs on another: they touch disjoint
        // submaps, so the result is the same as one after the other.
        let mut freeze = start_new.then(|| current.checked_sub(1)).flatten();
        if let Some(f) = freeze.filter(|&f| f < last_searchable || !searching) {
            self.submaps[f].grid = Some(match_grid(&self.submaps[f].map, self.config.depth));
            freeze = None;
        }
        let depth = self.config.depth;
        let graph = &self.graph;
        let (older, newer) = self.submaps.split_at_mut(last_searchable);
        let insert = || {
            if let Some(f) = freeze {
                let full = &mut newer[f - last_searchable];
                full.grid = Some(match_grid(&full.map, depth));
            }
            let submap = &mut newer[current - last_searchable];
            let in_submap = to_pose2(&graph.nodes[submap.anchor].between(&estimate));
            submap.map.integrate_scan(&in_submap, hits, clears);
            let n = submap.keyframes as Real;
            submap.centre = (submap.centre * n + in_submap.translation()) / (n + 1.0);
            submap.keyframes += 1;
        };
        let search = || {
            if searching {
                closure_outcomes(&self.config, &self.matcher, graph, older, k, hits)
            } else {
                Vec::new()
            }
        };
        let ((), outcomes) = rayon::join(insert, search);
        let extent = hits
            .iter()
            .chain(clears)
            .filter(|p| p.is_finite())
            .fold((Vec2::ZERO, Vec2::ZERO), |(lo, hi), p| {
                (lo.min(*p), hi.max(*p))
            });
        self.keyframes.push(Keyframe {
            frontend_pose,
            hits: hits.to_vec(),
            clears: clears.to_vec(),
            submap: current,
            extent,
        });
        self.pending_closures += self.apply_outcomes(k, outcomes);
        let due = k >= self.last_optimized + self.config.optimize_every.max(1);
        if self.pending_closures == 0 || !due {
            return None;
        }
        self.pending_closures = 0;
        self.last_optimized = k;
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

    /// Applies the outcomes of keyframe `k`'s search (in candidate order): the counters, and
    /// each accepted closure as a graph edge. Returns how many were accepted.
    fn apply_outcomes(&mut self, k: usize, outcomes: Vec<(usize, Outcome)>) -> usize {
        let mut accepted = 0;
        for (s, outcome) in outcomes {
            match outcome {
                Outcome::Skipped => {}
                Outcome::NoMatch => self.stats.searches += 1,
                Outcome::Ambiguous => {
                    self.stats.searches += 1;
                    self.stats.ambiguous += 1;
                }
                Outcome::Rejected => {
                    self.stats.searches += 1;
                    self.stats.rejected += 1;
                }
                Outcome::Accepted { measured, score } => {
                    self.stats.searches += 1;
                    let anchor = self.submaps[s].anchor;
                    self.graph.add_edge(Edge {
                        from: anchor,
                        to: k,
                        measured: to_pose(&measured),
                        sigma: self.config.loop_sigma,
                        kind: EdgeKind::LoopClosure,
                    });
                    self.closures.push(LoopConstraint {
                        from_keyframe: anchor,
                        to_keyframe: k,
                        submap: s,
                        score,
                        measured,
                    });
                    accepted += 1;
                }
            }
        }
        accepted
    }

    /// Hands back a map no longer used, for the next [`LoopClosure::render`] to draw into.
    pub fn recycle(&mut self, map: MapPyramid) {
        self.spare = Some(map);
    }

    /// A map of every keyframe's scan at its optimised pose (what the front end continues
    /// in after a correction), with the front end's settings.
    pub fn render(&mut self, config: &HectorConfig) -> Option<MapPyramid> {
        if self.keyframes.is_empty() {
            return None;
        }
        // Sized once for every keyframe's points (growing scan by scan copies the map each
        // time): the corners of each scan's bounding box, at its pose.
        let (mut lo, mut hi) = (Vec2::splat(Real::INFINITY), Vec2::splat(Real::NEG_INFINITY));
        for (k, keyframe) in self.keyframes.iter().enumerate() {
            let pose = self.keyframe_pose(k);
            let (a, b) = keyframe.extent;
            for corner in [a, b, Vec2::new(a.x, b.y), Vec2::new(b.x, a.y)] {
                let q = pose.transform_point(corner);
                lo = lo.min(q);
                hi = hi.max(q);
            }
        }
        let centre = self.keyframe_pose(0).translation();
        let mut map = MapPyramid::covering(config, centre, lo, hi, self.spare.take());
        map.integrate_scans(self.keyframes.iter().enumerate().map(|(k, keyframe)| {
            ScanToIntegrate {
                world_from_sensor: self.keyframe_pose(k),
                hits_in_sensor: &keyframe.hits,
                clears_in_sensor: &keyframe.clears,
            }
        }));
        self.rendered = self.graph.nodes.clone();
        self.stats.rerenders += 1;
        Some(map)
    }
}

/// Matches keyframe `k` (its scan's `hits`) against the frozen submaps near it among
/// `submaps` (those the search may reach): each candidate's [`Outcome`], nearest first.
fn closure_outcomes(
    config: &LoopClosureConfig,
    matcher: &HectorMatcher,
    graph: &PoseGraph,
    submaps: &[Submap],
    k: usize,
    hits: &[Vec2],
) -> Vec<(usize, Outcome)> {
    let here = graph.nodes[k];
    // Far points set the angular step (one cell at the farthest point): leave out those
    // beyond the search range.
    let near: Vec<Vec2> = hits
        .iter()
        .filter(|p| p.length() <= config.search_range_m)
        .copied()
        .collect();
    let stride = near.len().div_ceil(config.search_points.max(1)).max(1);
    let points: Vec<Vec2> = near.iter().step_by(stride).copied().collect();
    if points.len() < 20 {
        return Vec::new();
    }
    // The nearest frozen submaps within reach, nearest first (ties to the older).
    let mut candidates: Vec<(Real, usize)> = (0..submaps.len())
        .filter(|&s| submaps[s].grid.is_some())
        .filter_map(|s| {
            let submap = &submaps[s];
            let guess = graph.nodes[submap.anchor].between(&here);
            let d = (Vec2::new(guess.x as Real, guess.y as Real) - submap.centre).length();
            (d <= config.candidate_distance_m).then_some((d, s))
        })
        .collect();
    candidates.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    candidates.truncate(config.max_candidates);
    let window = SearchWindow {
        linear_m: config.window_linear_m,
        angular_rad: config.window_angular_rad,
    };
    // Each candidate is matched on its own rayon task (the searches are independent and
    // read-only); the outcomes are applied in candidate order, so the graph never depends on
    // the thread count.
    candidates
        .par_iter()
        .map(|&(_, s)| {
            let outcome = match_submap(
                config,
                matcher,
                graph,
                &submaps[s],
                &here,
                &points,
                hits,
                window,
            );
            (s, outcome)
        })
        .collect()
}

/// Matches `points` (the search's subsample of `hits`) of the keyframe at `here` against
/// the frozen `submap`: the correlative search, its uniqueness check, the Gauss-Newton
/// refinement and its verification.
#[expect(
    clippy::too_many_arguments,
    reason = "the back end's parts a search reads, borrowed apart from the submap being filled"
)]
fn match_submap(
    config: &LoopClosureConfig,
    matcher: &HectorMatcher,
    graph: &PoseGraph,
    submap: &Submap,
    here: &Pose,
    points: &[Vec2],
    hits: &[Vec2],
    window: SearchWindow,
) -> Outcome {
    let Some(grid) = &submap.grid else {
        return Outcome::Skipped;
    };
    let g = graph.nodes[submap.anchor].between(here);
    let guess = (g.x as Real, g.y as Real, g.theta as Real);
    let Some(found) = grid.search(points, guess, window, config.min_score) else {
        return Outcome::NoMatch;
    };
    if found.on_edge {
        return Outcome::Ambiguous;
    }
    // A match that slides (along a corridor, between alike places) closes no loop: the
    // best pose farther than `unique_radius_m` must score clearly less.
    let rival = grid.has_rival(
        points,
        guess,
        window,
        found.score * config.max_rival_score,
        &Exclusion {
            around: found,
            radius_m: config.unique_radius_m,
            radius_rad: config.unique_radius_rad,
        },
    );
    if rival {
        return Outcome::Ambiguous;
    }
    let coarse = Pose2::new(found.x, found.y, found.theta);
    let (refined, _) = matcher.match_scan_from(hits, &submap.map, &[coarse], None);
    let h = &refined.hessian;
    let (small, large, _) = super::matcher::eigen_sym2(h[0][0], h[0][1], h[1][1]);
    let moved = (refined.pose.translation() - coarse.translation()).length();
    let in_map = refined.points_in_map as Real / hits.len().max(1) as Real;
    let ok = refined.pose.is_finite()
        && large > 0.0
        && small >= config.min_eigen_ratio * large
        && moved <= config.max_refinement_m
        && in_map >= config.min_points_in_map;
    if !ok {
        return Outcome::Rejected;
    }
    Outcome::Accepted {
        measured: refined.pose,
        score: found.score,
    }
}

/// What a never-observed cell of a submap scores in the correlative search: neutral. Scored
/// low (Cartographer's 0.1), a scan that reaches beyond the submap scores better slid towards
/// its middle, where more of its points land on known walls: in a corridor that slide passed
/// for a loop closure 2 m off (the ring corridor scene).
const UNKNOWN_PROBABILITY: Real = 0.5;

/// The branch-and-bound grid of a submap: its finest level's probabilities (unknown cells
/// neutral, see [`UNKNOWN_PROBABILITY`]), padded so that coarse levels bound the poses near its
/// edges too.
fn match_grid(map: &MapPyramid, depth: usize) -> MatchGrid {
    match_grid_of(map.finest(), depth)
}

/// The branch-and-bound grid of one map level (see [`match_grid`]): its probabilities, unknown
/// cells neutral, cropped to the known cells and padded.
pub(crate) fn match_grid_of(finest: &super::LogOddsGrid, depth: usize) -> MatchGrid {
    let g = *finest.geometry();
    let log_odds = finest.log_odds();
    // The known cells' bounding box.
    let (mut x0, mut y0, mut x1, mut y1) = (u32::MAX, u32::MAX, 0u32, 0u32);
    for y in 0..g.height {
        for x in 0..g.width {
            if log_odds[g.index(x, y)] != 0.0 {
                (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y));
            }
        }
    }
    if x0 > x1 {
        (x0, y0, x1, y1) = (0, 0, 0, 0);
    }
    let pad = 1usize << depth.saturating_sub(1);
    let (kw, kh) = ((x1 - x0 + 1) as usize, (y1 - y0 + 1) as usize);
    let (w, h) = (kw + 2 * pad, kh + 2 * pad);
    let mut p: Vec<Real> = vec![0.0; w * h];
    for y in y0..=y1 {
        for x in x0..=x1 {
            let i = g.index(x, y);
            let value = if log_odds[i] == 0.0 {
                UNKNOWN_PROBABILITY
            } else {
                finest.centred_probabilities()[i] + 0.5
            };
            p[((y - y0) as usize + pad) * w + (x - x0) as usize + pad] = value;
        }
    }
    MatchGrid::new(
        g.origin_m + Vec2::new(x0 as Real, y0 as Real) * g.cell_m
            - Vec2::splat(pad as Real * g.cell_m),
        g.cell_m,
        w,
        h,
        &p,
        depth,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::slam::synthetic::SegmentWorld;

    /// A lap of 22 m through the synthetic indoor world, a pose every 0.2 m.
    fn lap() -> Vec<Pose2> {
        let corners = [
            Vec2::new(-8.0, -4.5),
            Vec2::new(0.0, -4.5),
            Vec2::new(0.0, -1.5),
            Vec2::new(-8.0, -1.5),
            Vec2::new(-8.0, -4.5),
        ];
        let mut poses = Vec::new();
        for w in corners.windows(2) {
            let d = w[1] - w[0];
            let heading = d.y.atan2(d.x);
            let steps = (d.length() / 0.2).round() as usize;
            for i in 0..steps {
                let p = w[0] + d * (i as Real / steps as Real);
                poses.push(Pose2::new(p.x, p.y, heading));
            }
        }
        poses.push(Pose2::new(-8.0, -4.5, 0.0));
        poses
    }

    #[test]
    fn a_drifting_lap_closes_its_loop_and_the_graph_pulls_the_end_back() {
        let world = SegmentWorld::indoor();
        let truth = lap();
        let hector = HectorConfig {
            range_max_m: 12.0,
            ..HectorConfig::default()
        };
        let mut back = LoopClosure::new(
            LoopClosureConfig {
                keyframes_per_submap: 15,
                ..LoopClosureConfig::default()
            },
            &hector,
        );
        // The front end's poses drift: 0.09 degrees of heading per step, compounding.
        let mut frontend = truth[0];
        let mut corrected = Vec::new();
        for (i, t) in truth.iter().enumerate() {
            if i > 0 {
                let step = truth[i - 1].between(t);
                frontend = frontend.compose(&Pose2::new(step.x, step.y, step.theta + 0.0015));
            }
            let scan = world.scan(t, 541, -2.356, 4.712, 12.0);
            let hits: Vec<Vec2> = (0..scan.ranges_m.len())
                .filter(|&b| scan.ranges_m[b].is_finite())
                .map(|b| {
                    let (s, c) = scan.beam_angle_rad(b).sin_cos();
                    Vec2::new(c, s) * scan.ranges_m[b]
                })
                .collect();
            if let Some(c) = back.add_keyframe(frontend, &hits, &[]) {
                // The front end continues from the corrected pose.
                frontend = c.pose;
                corrected.push(i);
            }
        }
        let last = truth.len() - 1;
        let drift = (frontend.translation() - truth[last].translation()).length();
        let open_loop = {
            let mut p = truth[0];
            for i in 1..truth.len() {
                let step = truth[i - 1].between(&truth[i]);
                p = p.compose(&Pose2::new(step.x, step.y, step.theta + 0.0015));
            }
            (p.translation() - truth[last].translation()).length()
        };
        assert!(open_loop > 0.5, "the drift alone ends {open_loop} m off");
        assert!(!back.closures().is_empty(), "the revisit closes the loop");
        assert!(!corrected.is_empty());
        let end = (back.keyframe_pose(last).translation() - truth[last].translation()).length();
        assert!(
            end < 0.2 * open_loop && drift < 0.2 * open_loop,
            "end error {end} m (front end {drift} m) against {open_loop} m open loop"
        );
        // Every closure measures the true relative pose, up to the distortion of the submap it
        // matched (drawn from drifting poses itself).
        for c in back.closures() {
            let want = truth[c.from_keyframe].between(&truth[c.to_keyframe]);
            let err = (c.measured.translation() - want.translation()).length();
            let err_rad = rove_engine::math::wrap_angle(c.measured.theta - want.theta).abs();
            assert!(
                err < 0.15 && err_rad < 0.03,
                "closure {c:?} is {err} m, {err_rad} rad off the truth {want:?}"
            );
        }
    }
}
