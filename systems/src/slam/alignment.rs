//! Team maps without known starts: each robot maps in its own frame, and the relative transforms
//! between the frames are found by inter-robot loop closures, plain and unit-tested (no ECS):
//!
//! - [`match_to_teammate`] matches one robot's scan against a teammate's whole map: the
//!   branch-and-bound correlative search ([`super::backend::correlative`]) over a *global*
//!   window (the teammate's whole map, every heading) on a coarse level of its pyramid, then the
//!   same checks as an intra-robot loop closure: no rival pose nearly as good elsewhere,
//!   Gauss-Newton refinement against the teammate's map that stays near the correlative pose,
//!   keeps most points on known cells and is constrained in both directions;
//! - [`FrameAlignment`] collects such matches as hypotheses of a pair's relative transform and
//!   accepts a pair only when [`AlignmentConfig::matches_needed`] of them, from different scans
//!   and both robots' (each one's scan in the other's map),
//!   agree within [`AlignmentConfig::agree_m`] and [`AlignmentConfig::agree_rad`] (a false
//!   alignment wrecks the merged map, so one match is never enough). Accepted pairs join the
//!   robots' clusters: every cluster has one frame, its lowest-index robot's, and
//!   [`FrameAlignment::team_from_robot`] maps a member's frame into it.
//!
//! The ground truth is never read here; the ECS adapter ([`super::system::align_frames`]) feeds
//! the robots' own scans, poses and maps.

use super::backend::correlative::{Exclusion, MatchGrid, SearchWindow};
use super::matcher::eigen_sym2;
use super::{HectorMatcher, MapPyramid};
use rove_engine::math::{Pose2, Real, Vec2, wrap_angle};
use std::collections::BTreeMap;

/// Settings of the frame alignment.
#[derive(Clone, Debug, PartialEq)]
pub struct AlignmentConfig {
    /// Every robot's latest scan is matched against the teammates it is not aligned with this
    /// often, simulated seconds. Default 1.
    pub search_period_secs: f64,
    /// During the first `early_secs` of a run the searches come this often instead, simulated
    /// seconds: robots that start together should align before they drive off, since until
    /// then they cannot mask each other out of their scans (a teammate leaving a robot's first
    /// scan drags its estimate). Default 0.25.
    pub early_search_period_secs: f64,
    /// See `early_search_period_secs`, simulated seconds. Default 5.
    pub early_secs: f64,
    /// The teammate's pyramid level searched by branch and bound (0 = finest). Default 1
    /// (0.10 m cells by default: a global search on the finest level costs four times more).
    pub level: usize,
    /// Levels of the branch-and-bound pyramid. Default 7.
    pub depth: usize,
    /// Points of the scan used for the search (evenly subsampled). Default 200.
    pub search_points: usize,
    /// Only points this near the sensor take part in the search, metres. Default 12.
    pub search_range_m: Real,
    /// Smallest correlative score (mean probability of the points) to accept. Default 0.65.
    pub min_score: Real,
    /// The best pose farther than `unique_radius_m` / `unique_radius_rad` from the best must
    /// score below this share of its score. Default 0.9.
    pub max_rival_score: Real,
    /// A rival that passes `max_rival_score` is refined on the teammate's finest level, like
    /// the best: unless it joins the best, its refined score must stay below this share of the
    /// best's. Default 0.9.
    pub max_rival_refined_score: Real,
    /// See `max_rival_score`, metres. Default 0.5.
    pub unique_radius_m: Real,
    /// See `max_rival_score`, radians. Default 0.1.
    pub unique_radius_rad: Real,
    /// The refined match may move from the correlative one by at most this, metres. Default
    /// 0.2 (two cells of the searched level).
    pub max_refinement_m: Real,
    /// The refined match's translational Hessian must have its eigenvalues within this ratio.
    /// Default 0.05.
    pub min_eigen_ratio: f64,
    /// The refined match must keep at least this share of the scan's points on the teammate's
    /// map. Default 0.6.
    pub min_points_in_map: Real,
    /// At most this share of the scan's points, at the refined match, may fall where the
    /// teammate saw free space clearly (every cell within one cell of the point's on the
    /// searched level below `free_probability`): a wall where the teammate looked through is a
    /// contradiction no score outweighs (a place that only looks like another, a corner of
    /// two long walls, scores well on the walls it shares). Default 0.1.
    pub max_points_on_free: Real,
    /// See `max_points_on_free`. Default 0.35.
    pub free_probability: Real,
    /// Hypotheses of a pair agree within this translation, metres. Default 0.1.
    pub agree_m: Real,
    /// Hypotheses of a pair agree within this rotation, radians. Default 1 degree.
    pub agree_rad: Real,
    /// Agreeing hypotheses from different scans needed to accept a pair; among them must be at
    /// least one of each robot's scans in the other's map (two scans, two maps: a place that
    /// merely looks like another seldom does so both ways; in the disjoint-areas test three
    /// agreeing one-way matches still paired two corners of long walls). Default 2: robots
    /// that start together are then aligned before they drive off (until aligned, a
    /// teammate's body in a robot's first scan drags its estimate as the teammate leaves:
    /// 0.13 m in the office team when aligned a second later).
    pub matches_needed: usize,
    /// Two hypotheses come from different scans when their source robots differ, or their
    /// scan poses lie this far apart, metres. Default 0.25.
    pub distinct_m: Real,
    /// See `distinct_m`, radians. Default 0.1.
    pub distinct_rad: Real,
    /// Hypotheses kept per pair (the oldest are dropped). Default 32.
    pub max_hypotheses: usize,
}

impl Default for AlignmentConfig {
    fn default() -> Self {
        Self {
            search_period_secs: 1.0,
            early_search_period_secs: 0.25,
            early_secs: 5.0,
            level: 1,
            depth: 7,
            search_points: 200,
            search_range_m: 12.0,
            min_score: 0.55,
            max_rival_score: 0.9,
            max_rival_refined_score: 0.9,
            unique_radius_m: 0.5,
            unique_radius_rad: 0.1,
            max_refinement_m: 0.2,
            min_eigen_ratio: 0.05,
            min_points_in_map: 0.6,
            max_points_on_free: 0.1,
            free_probability: 0.35,
            agree_m: 0.1,
            agree_rad: 1.0_f32.to_radians(),
            matches_needed: 2,
            distinct_m: 0.25,
            distinct_rad: 0.1,
            max_hypotheses: 32,
        }
    }
}

/// Why [`match_to_teammate`] found no match.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MatchRejection {
    /// Too few scan points within the search range.
    TooFewPoints,
    /// No pose scored `min_score`.
    NoMatch,
    /// Another pose, away from the best, scored nearly as well.
    Ambiguous,
    /// The refinement moved too far, lost the map or was constrained in one direction only.
    Unverified,
}

/// A teammate's map prepared for global matching: its pyramid (for the refinement) and the
/// branch-and-bound grid of one of its levels.
#[derive(Clone, Debug)]
pub struct TeammateMap {
    /// The branch-and-bound grid.
    pub grid: MatchGrid,
}

impl TeammateMap {
    /// From a teammate's pyramid, searched on `config.level` (its coarsest when it has fewer).
    pub fn new(pyramid: &MapPyramid, config: &AlignmentConfig) -> Self {
        let level = config.level.min(pyramid.num_levels() - 1);
        Self {
            grid: super::backend::match_grid_of(pyramid.level(level), config.depth),
        }
    }
}

/// The pose of the sensor in the teammate's map frame that best explains `hits_in_sensor` (the
/// scan's end points), searched over the teammate's whole map and every heading, verified as
/// the module describes.
pub fn match_to_teammate(
    config: &AlignmentConfig,
    matcher: &HectorMatcher,
    hits_in_sensor: &[Vec2],
    mate: &TeammateMap,
    mate_pyramid: &MapPyramid,
) -> Result<Pose2, MatchRejection> {
    let near: Vec<Vec2> = hits_in_sensor
        .iter()
        .filter(|p| p.is_finite() && p.length() <= config.search_range_m)
        .copied()
        .collect();
    let stride = near.len().div_ceil(config.search_points.max(1)).max(1);
    let points: Vec<Vec2> = near.iter().step_by(stride).copied().collect();
    if points.len() < 20 {
        return Err(MatchRejection::TooFewPoints);
    }
    let (lo, hi) = mate.grid.bounds_m();
    let centre = 0.5 * (lo + hi);
    let half = 0.5 * (hi - lo);
    let window = SearchWindow {
        linear_m: half.x.max(half.y),
        angular_rad: std::f32::consts::PI,
    };
    let guess = (centre.x, centre.y, 0.0);
    // The window spans every heading and the whole map, so a pose on its edge is no sign of a
    // better one outside it: `on_edge` is not checked.
    let found = mate
        .grid
        .search(&points, guess, window, config.min_score)
        .ok_or(MatchRejection::NoMatch)?;
    let rival = mate.grid.second_best(
        &points,
        guess,
        window,
        found.score * config.max_rival_score,
        &Exclusion {
            around: found,
            radius_m: config.unique_radius_m,
            radius_rad: config.unique_radius_rad,
        },
    );
    let coarse = Pose2::new(found.x, found.y, found.theta);
    let (refined, _) = matcher.match_scan_from(hits_in_sensor, mate_pyramid, &[coarse], None);
    let level = mate_pyramid.level(config.level.min(mate_pyramid.num_levels() - 1));
    if let Some(rival) = rival {
        // A rival nearly as good on the searched level may still be told apart on the finest:
        // refined there, it must score clearly less than the best refined, join it, or put
        // walls where the teammate saw free space (then it is no place the scan could be).
        let rival_pose = Pose2::new(rival.x, rival.y, rival.theta);
        let (rival_refined, _) =
            matcher.match_scan_from(hits_in_sensor, mate_pyramid, &[rival_pose], None);
        let d = refined.pose.between(&rival_refined.pose);
        let joined = d.translation().length() <= config.unique_radius_m
            && d.theta.abs() <= config.unique_radius_rad;
        let ratio = rival_refined.score / refined.score.max(1e-9);
        let contradicts = share_on_free(
            level,
            &rival_refined.pose,
            hits_in_sensor,
            config.free_probability,
        ) > config.max_points_on_free;
        if !joined && !contradicts && ratio >= config.max_rival_refined_score as f64 {
            return Err(MatchRejection::Ambiguous);
        }
    }
    let h = &refined.hessian;
    let (small, large, _) = eigen_sym2(h[0][0], h[0][1], h[1][1]);
    let moved = (refined.pose.translation() - coarse.translation()).length();
    let in_map = refined.points_in_map as Real / hits_in_sensor.len().max(1) as Real;
    let ok = refined.pose.is_finite()
        && large > 0.0
        && small >= config.min_eigen_ratio * large
        && moved <= config.max_refinement_m
        && wrap_angle(refined.pose.theta - coarse.theta).abs() <= 2.0 * config.unique_radius_rad
        && in_map >= config.min_points_in_map;
    let on_free = share_on_free(
        level,
        &refined.pose,
        hits_in_sensor,
        config.free_probability,
    );
    if ok && on_free <= config.max_points_on_free {
        Ok(refined.pose)
    } else {
        Err(MatchRejection::Unverified)
    }
}

/// The share of `hits_in_sensor`, placed at `pose`, whose cell and its eight neighbours on
/// `level` are all below `free_probability` (seen free, clearly).
fn share_on_free(
    level: &super::LogOddsGrid,
    pose: &Pose2,
    hits_in_sensor: &[Vec2],
    free_probability: Real,
) -> Real {
    let g = *level.geometry();
    let mut on_free = 0usize;
    for p in hits_in_sensor {
        let c = ((pose.transform_point(*p) - g.origin_m) / g.cell_m).floor();
        let (x, y) = (c.x as i64, c.y as i64);
        let free = (-1..=1)
            .all(|dy| (-1..=1).all(|dx| level.probability_at(x + dx, y + dy) < free_probability));
        on_free += free as usize;
    }
    on_free as Real / hits_in_sensor.len().max(1) as Real
}

/// One verified match between two robots' frames.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Hypothesis {
    /// The pair's relative transform it measures: the lower-index robot's frame from the
    /// higher's.
    low_from_high: Pose2,
    /// The robot whose scan was matched.
    source: u32,
    /// That scan's pose in the source robot's frame.
    source_pose: Pose2,
}

/// An accepted alignment of two robots' frames.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PairAlignment {
    /// The lower-index robot.
    pub low: u32,
    /// The higher-index robot.
    pub high: u32,
    /// The lower-index robot's frame from the higher's (mean of the agreeing hypotheses).
    pub low_from_high: Pose2,
    /// When it was accepted, simulated seconds.
    pub at_secs: f64,
    /// Agreeing hypotheses it was accepted on.
    pub matches: usize,
}

/// Counters of the alignment's work.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct AlignmentStats {
    /// Searches run.
    pub searches: usize,
    /// Verified matches (hypotheses).
    pub matches: usize,
    /// Searches with no pose scoring enough (or too few points).
    pub no_match: usize,
    /// Matches rejected as ambiguous.
    pub ambiguous: usize,
    /// Matches that failed the refinement's checks.
    pub unverified: usize,
}

/// A robot's place in the team: the cluster it is aligned with and how.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Member {
    /// The lowest robot index of its cluster, whose frame is the cluster's.
    leader: u32,
    /// The cluster's frame from the robot's.
    team_from_robot: Pose2,
}

/// The team's knowledge of how its robots' frames relate: clusters of aligned robots, each
/// in its leader's frame.
#[derive(Clone, Debug, Default)]
pub struct FrameAlignment {
    config: AlignmentConfig,
    members: BTreeMap<u32, Member>,
    hypotheses: BTreeMap<(u32, u32), Vec<Hypothesis>>,
    accepted: Vec<PairAlignment>,
    /// When each pair (lower index first) first shared a cluster, simulated seconds.
    joined: BTreeMap<(u32, u32), f64>,
    version: u64,
    stats: AlignmentStats,
}

impl FrameAlignment {
    /// No robot aligned yet.
    pub fn new(config: AlignmentConfig) -> Self {
        Self {
            config,
            ..Self::default()
        }
    }

    /// The settings.
    pub fn config(&self) -> &AlignmentConfig {
        &self.config
    }

    /// The time between searches at `now_secs`, simulated seconds.
    pub fn search_period_at(&self, now_secs: f64) -> f64 {
        if now_secs < self.config.early_secs {
            self.config.early_search_period_secs
        } else {
            self.config.search_period_secs
        }
    }

    /// Adds `robot` in a cluster of its own (nothing when it is known).
    pub fn add_robot(&mut self, robot: u32) {
        self.members.entry(robot).or_insert(Member {
            leader: robot,
            team_from_robot: Pose2::IDENTITY,
        });
    }

    /// The robots known, in index order.
    pub fn robots(&self) -> impl Iterator<Item = u32> + '_ {
        self.members.keys().copied()
    }

    /// The leader of `robot`'s cluster (itself when unknown or alone).
    pub fn leader(&self, robot: u32) -> u32 {
        self.members.get(&robot).map_or(robot, |m| m.leader)
    }

    /// The frame of `robot`'s cluster from the robot's own (identity for a leader).
    pub fn team_from_robot(&self, robot: u32) -> Pose2 {
        self.members
            .get(&robot)
            .map_or(Pose2::IDENTITY, |m| m.team_from_robot)
    }

    /// `a`'s frame from `b`'s when they share a cluster.
    pub fn a_from_b(&self, a: u32, b: u32) -> Option<Pose2> {
        let (ma, mb) = (self.members.get(&a)?, self.members.get(&b)?);
        (ma.leader == mb.leader).then(|| ma.team_from_robot.inverse().compose(&mb.team_from_robot))
    }

    /// Increments whenever a cluster changes.
    pub fn version(&self) -> u64 {
        self.version
    }

    /// The accepted pair alignments, in order.
    pub fn accepted(&self) -> &[PairAlignment] {
        &self.accepted
    }

    /// When each pair (lower index first) came to share a cluster, simulated seconds.
    pub fn joined(&self) -> &BTreeMap<(u32, u32), f64> {
        &self.joined
    }

    /// Counters.
    pub fn stats(&self) -> AlignmentStats {
        self.stats
    }

    /// Counts a search that found no verified match.
    pub fn record_rejection(&mut self, why: MatchRejection) {
        self.stats.searches += 1;
        match why {
            MatchRejection::TooFewPoints | MatchRejection::NoMatch => self.stats.no_match += 1,
            MatchRejection::Ambiguous => self.stats.ambiguous += 1,
            MatchRejection::Unverified => self.stats.unverified += 1,
        }
    }

    /// The searches worth running: every ordered pair `(source, target)` of robots in
    /// different clusters, in index order.
    pub fn pairs_to_search(&self) -> Vec<(u32, u32)> {
        let mut pairs = Vec::new();
        for (&a, ma) in &self.members {
            for (&b, mb) in &self.members {
                if a != b && ma.leader != mb.leader {
                    pairs.push((a, b));
                }
            }
        }
        pairs
    }

    /// Adds a verified match: `source`'s scan taken at `pose_in_source` (its own frame) lies at
    /// `pose_in_target` in `target`'s frame. Returns the pair's alignment when this match made
    /// enough agree; nothing when the two already share a cluster.
    pub fn add_match(
        &mut self,
        source: u32,
        target: u32,
        pose_in_source: Pose2,
        pose_in_target: Pose2,
        now_secs: f64,
    ) -> Option<PairAlignment> {
        self.stats.searches += 1;
        self.stats.matches += 1;
        self.add_robot(source);
        self.add_robot(target);
        if source == target || self.leader(source) == self.leader(target) {
            return None;
        }
        let target_from_source = pose_in_target.compose(&pose_in_source.inverse());
        let (low, high) = (source.min(target), source.max(target));
        let low_from_high = if source == high {
            target_from_source
        } else {
            target_from_source.inverse()
        };
        let config = self.config.clone();
        let list = self.hypotheses.entry((low, high)).or_default();
        let new = Hypothesis {
            low_from_high,
            source,
            source_pose: pose_in_source,
        };
        list.push(new);
        if list.len() > config.max_hypotheses.max(1) {
            list.remove(0);
        }
        let agreeing: Vec<Hypothesis> = list
            .iter()
            .filter(|h| {
                let d = new.low_from_high.between(&h.low_from_high);
                d.translation().length() <= config.agree_m && d.theta.abs() <= config.agree_rad
            })
            .copied()
            .collect();
        // The same scan matched again (a robot standing still) is no new evidence.
        let mut distinct: Vec<Hypothesis> = Vec::new();
        for h in &agreeing {
            let seen = distinct.iter().any(|d| {
                d.source == h.source && {
                    let m = d.source_pose.between(&h.source_pose);
                    m.translation().length() < config.distinct_m
                        && m.theta.abs() < config.distinct_rad
                }
            });
            if !seen {
                distinct.push(*h);
            }
        }
        let both_ways =
            distinct.iter().any(|h| h.source == low) && distinct.iter().any(|h| h.source == high);
        if !both_ways || distinct.len() < config.matches_needed.max(1) {
            return None;
        }
        let low_from_high = mean_pose(&new.low_from_high, agreeing.iter().map(|h| h.low_from_high));
        let alignment = PairAlignment {
            low,
            high,
            low_from_high,
            at_secs: now_secs,
            matches: distinct.len(),
        };
        self.join(&alignment, now_secs);
        Some(alignment)
    }

    /// Joins the clusters of an accepted pair into the one with the lower leader.
    fn join(&mut self, pair: &PairAlignment, now_secs: f64) {
        let (ml, mh) = (self.members[&pair.low], self.members[&pair.high]);
        // Maps the absorbed cluster's frame into the kept one.
        let (kept, absorbed, kept_from_absorbed) = if ml.leader < mh.leader {
            let t = ml
                .team_from_robot
                .compose(&pair.low_from_high)
                .compose(&mh.team_from_robot.inverse());
            (ml.leader, mh.leader, t)
        } else {
            let t = mh
                .team_from_robot
                .compose(&pair.low_from_high.inverse())
                .compose(&ml.team_from_robot.inverse());
            (mh.leader, ml.leader, t)
        };
        let kept_members: Vec<u32> = self
            .members
            .iter()
            .filter(|(_, m)| m.leader == kept)
            .map(|(r, _)| *r)
            .collect();
        let absorbed_members: Vec<u32> = self
            .members
            .iter()
            .filter(|(_, m)| m.leader == absorbed)
            .map(|(r, _)| *r)
            .collect();
        for r in &absorbed_members {
            let m = self.members.get_mut(r).expect("a member listed above");
            m.leader = kept;
            m.team_from_robot = kept_from_absorbed.compose(&m.team_from_robot);
        }
        for &a in &kept_members {
            for &b in &absorbed_members {
                self.joined.entry((a.min(b), a.max(b))).or_insert(now_secs);
            }
        }
        // Pairs now inside one cluster need no more evidence.
        let members = &self.members;
        self.hypotheses.retain(|(a, b), _| {
            members.get(a).map(|m| m.leader) != members.get(b).map(|m| m.leader)
        });
        self.accepted.push(*pair);
        self.version += 1;
    }
}

/// The mean of `poses` (translations averaged, headings averaged as offsets from `reference`'s).
fn mean_pose(reference: &Pose2, poses: impl Iterator<Item = Pose2>) -> Pose2 {
    let (mut sum, mut theta, mut n) = (Vec2::ZERO, 0.0, 0usize);
    for p in poses {
        sum += p.translation();
        theta += wrap_angle(p.theta - reference.theta);
        n += 1;
    }
    if n == 0 {
        return *reference;
    }
    let n = n as Real;
    let t = sum / n;
    Pose2::new(t.x, t.y, wrap_angle(reference.theta + theta / n))
}

/// The error of an estimated relative transform `a_from_b` against the true one: translation,
/// metres, and rotation, radians (absolute).
pub fn transform_error(estimate: &Pose2, truth: &Pose2) -> (Real, Real) {
    let d = estimate.between(truth);
    (d.translation().length(), wrap_angle(d.theta).abs())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::slam::HectorConfig;
    use crate::slam::synthetic::SegmentWorld;

    fn hits_of(world: &SegmentWorld, world_from_sensor: &Pose2, range_m: Real) -> Vec<Vec2> {
        let scan = world.scan(world_from_sensor, 1081, -2.356, 4.712, range_m);
        (0..scan.ranges_m.len())
            .filter(|&b| scan.ranges_m[b].is_finite())
            .map(|b| {
                let (s, c) = scan.beam_angle_rad(b).sin_cos();
                Vec2::new(c, s) * scan.ranges_m[b]
            })
            .collect()
    }

    /// A robot's map in its own frame (`world_from_map`), from scans at the true `poses`.
    fn map_of(
        world: &SegmentWorld,
        world_from_map: &Pose2,
        poses: &[Pose2],
        config: &HectorConfig,
    ) -> MapPyramid {
        let mut map = MapPyramid::new(config, Vec2::ZERO);
        for p in poses {
            let in_map = world_from_map.inverse().compose(p);
            map.integrate_scan(&in_map, &hits_of(world, p, config.range_max_m), &[]);
        }
        map
    }

    fn hector() -> HectorConfig {
        HectorConfig {
            range_max_m: 12.0,
            ..HectorConfig::default()
        }
    }

    /// Robot 0 maps from `start0` along `poses0`, robot 1 along `path1` (true poses, in its own
    /// frame from `path1[0]`), in turns: at step `i` robot 1's scan `i` is matched against
    /// robot 0's map, and robot 0's scan `i` (cycling) against robot 1's map so far. Returns the
    /// alignment and the true transform of robot 0's frame from robot 1's.
    fn run_pair(
        world0: &SegmentWorld,
        start0: Pose2,
        poses0: &[Pose2],
        world1: &SegmentWorld,
        path1: &[Pose2],
    ) -> (FrameAlignment, Pose2) {
        let config = hector();
        let map0 = map_of(world0, &start0, poses0, &config);
        let align_config = AlignmentConfig::default();
        let mate0 = TeammateMap::new(&map0, &align_config);
        let matcher = HectorMatcher::new(&config);
        let mut alignment = FrameAlignment::new(align_config.clone());
        alignment.add_robot(0);
        alignment.add_robot(1);
        let start1 = path1[0];
        for (i, p) in path1.iter().enumerate() {
            let hits = hits_of(world1, p, config.range_max_m);
            let in_own = start1.inverse().compose(p);
            match match_to_teammate(&align_config, &matcher, &hits, &mate0, &map0) {
                Ok(in_mate) => {
                    alignment.add_match(1, 0, in_own, in_mate, i as f64);
                }
                Err(why) => alignment.record_rejection(why),
            }
            let map1 = map_of(world1, &start1, &path1[..=i], &config);
            let mate1 = TeammateMap::new(&map1, &align_config);
            let q = poses0[i % poses0.len()];
            let hits = hits_of(world0, &q, config.range_max_m);
            match match_to_teammate(&align_config, &matcher, &hits, &mate1, &map1) {
                Ok(in_mate) => {
                    alignment.add_match(0, 1, start0.inverse().compose(&q), in_mate, i as f64);
                }
                Err(why) => alignment.record_rejection(why),
            }
        }
        (alignment, start0.inverse().compose(&start1))
    }

    #[test]
    fn a_pair_with_overlapping_maps_is_aligned_within_tolerance() {
        let world = SegmentWorld::indoor();
        // Robot 0 starts facing east at the west end; robot 1, 3 m away, faces north-west.
        let start0 = Pose2::new(-6.0, -4.0, 0.0);
        let poses0: Vec<Pose2> = (0..8)
            .map(|i| Pose2::new(-6.0 + 0.5 * i as Real, -4.0, 0.0))
            .collect();
        let path1: Vec<Pose2> = (0..6)
            .map(|i| Pose2::new(-3.0 + 0.4 * i as Real, -3.5 + 0.1 * i as Real, 2.3))
            .collect();
        let (alignment, truth) = run_pair(&world, start0, &poses0, &world, &path1);
        let stats = alignment.stats();
        assert_eq!(
            alignment.accepted().len(),
            1,
            "the pair is aligned ({stats:?})"
        );
        let pair = alignment.accepted()[0];
        assert!(
            pair.at_secs <= 3.0,
            "two agreeing matches suffice: {pair:?}"
        );
        let (err_m, err_rad) = transform_error(&pair.low_from_high, &truth);
        assert!(
            err_m <= 0.05 && err_rad <= 0.5_f32.to_radians(),
            "{err_m} m, {} deg off the truth",
            err_rad.to_degrees()
        );
        assert_eq!(alignment.leader(1), 0);
        let (e, r) = transform_error(&alignment.a_from_b(0, 1).expect("aligned"), &truth);
        assert!(e <= 0.05 && r <= 0.01);
        assert!(alignment.pairs_to_search().is_empty());
    }

    #[test]
    fn two_robots_in_disjoint_areas_are_never_aligned() {
        // Robot 0 maps the indoor world; robot 1 drives through a different building: a long
        // L-shaped hall with a row of pillars.
        let world0 = SegmentWorld::indoor();
        let mut world1 = SegmentWorld::default();
        let v = Vec2::new;
        world1.add_polygon(&[
            v(0.0, 0.0),
            v(16.0, 0.0),
            v(16.0, 3.0),
            v(4.0, 3.0),
            v(4.0, 12.0),
            v(0.0, 12.0),
        ]);
        for x in [3.0, 7.0, 11.0] {
            let h = 0.2;
            let c = v(x, 1.5);
            world1.add_polygon(&[c + v(-h, -h), c + v(h, -h), c + v(h, h), c + v(-h, h)]);
        }
        let start0 = Pose2::new(-6.0, -4.0, 0.0);
        let poses0: Vec<Pose2> = (0..30)
            .map(|i| Pose2::new(-8.0 + 0.5 * i as Real, -4.0 + 0.25 * (i % 20) as Real, 0.3))
            .collect();
        let path1: Vec<Pose2> = (0..40)
            .map(|i| {
                if i < 20 {
                    Pose2::new(1.0 + 0.7 * i as Real, 1.0, 0.0)
                } else {
                    Pose2::new(2.0, 1.0 + 0.5 * (i - 20) as Real, 1.57)
                }
            })
            .collect();
        let (alignment, _) = run_pair(&world0, start0, &poses0, &world1, &path1);
        assert_eq!(alignment.stats().searches, 2 * path1.len());
        assert!(
            alignment.accepted().is_empty(),
            "falsely aligned: {:?} ({:?})",
            alignment.accepted(),
            alignment.stats()
        );
        assert_eq!(alignment.leader(1), 1);
        assert!(alignment.a_from_b(0, 1).is_none());
    }

    #[test]
    fn clusters_join_into_the_lowest_leaders_frame() {
        let mut a = FrameAlignment::new(AlignmentConfig {
            matches_needed: 1,
            ..AlignmentConfig::default()
        });
        // One match each way accepts a pair here.
        let both = |a: &mut FrameAlignment, s: u32, t: u32, in_s: Pose2, in_t: Pose2, now| {
            a.add_match(t, s, in_t, in_s, now);
            a.add_match(s, t, in_s, in_t, now)
        };
        for r in 0..4 {
            a.add_robot(r);
        }
        // 2 and 3 align first (3's frame is 2's moved 1 m along x), then 1 with 3, then 0 with 1.
        let t23 = Pose2::new(1.0, 0.0, 0.0);
        let scan_in_3 = Pose2::new(0.5, 0.5, 0.2);
        both(&mut a, 3, 2, scan_in_3, t23.compose(&scan_in_3), 1.0).expect("accepted");
        assert_eq!(a.leader(3), 2);
        let t13 = Pose2::new(0.0, 2.0, 0.5);
        both(&mut a, 1, 3, Pose2::IDENTITY, t13.inverse(), 2.0).expect("accepted");
        assert_eq!((a.leader(1), a.leader(2), a.leader(3)), (1, 1, 1));
        let t01 = Pose2::new(-1.0, 0.0, -0.3);
        both(&mut a, 0, 1, Pose2::IDENTITY, t01.inverse(), 3.0).expect("accepted");
        for r in 0..4 {
            assert_eq!(a.leader(r), 0);
        }
        // 0 from 2 = (0 from 1)(1 from 3)(3 from 2).
        let want = t01.compose(&t13).compose(&t23.inverse());
        let (e, r) = transform_error(&a.a_from_b(0, 2).expect("one cluster"), &want);
        assert!(e < 1e-5 && r < 1e-5, "{e} {r}");
        assert_eq!(a.joined().len(), 6);
        assert_eq!(a.joined()[&(2, 3)], 1.0);
        assert_eq!(a.joined()[&(0, 2)], 3.0);
        assert!(a.pairs_to_search().is_empty());
    }
}
