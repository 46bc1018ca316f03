//! Hector SLAM (Kohlbrecher et al. 2011), as plain structs with no ECS in them, following
//! hector_mapping's design:
//!
//! - [`LogOddsGrid`] (hector's `GridMapLogOdds` + `OccGridMapUtil`): one map level, log-odds cells,
//!   ray-traced updates with the per-scan update-index trick, bilinear interpolation (eq. 1-3);
//! - [`MapPyramid`] (`MapRepMultiMap`): the levels (0.05, 0.10, 0.20 m by default), each updated
//!   from the scan, growing with the explored area;
//! - [`HectorMatcher`] (`ScanMatcher`): Gauss-Newton matching coarse to fine (eq. 4-12);
//! - [`HectorSlam`]: the orchestrator, one per robot (`Send + Sync`, no globals), with one main
//!   method [`HectorSlam::update`] (what `rove slam` calls per scan), which is
//!   [`HectorSlam::match_scan`] followed by [`HectorSlam::update_map`]. The ECS adapter
//!   ([`system`]) keeps it in a `SlamState` component and calls the two halves in two phases:
//!   `match_scans` (`Estimate`) calls `match_scan`, `update_maps` (`Map`) calls `update_map` and
//!   refreshes the trinary grid ([`HectorSlam::to_occupancy_grid`]) when the map changed.
//!
//! Beyond hector_mapping, rove adds (each a [`HectorConfig`] field): a range filter and point
//! spacing filter, alternative initial guesses when the odometry disagrees with the recent motion
//! (MIT CSAIL's odometry stalls for a few scans during turns, then catches up in one jump),
//! degeneracy handling (corridors), match rejection, clamped log-odds and map growth.
//!
//! [`relations`] holds the Kümmerle et al. (2009) relations metric and [`offline`] the runner
//! over CARMEN logs.

pub mod accuracy;
pub mod alignment;
pub mod backend;
pub mod config;
pub mod graph_slam;
pub mod log_odds;
pub mod matcher;
pub mod offline;
pub mod pyramid;
pub mod relations;
pub mod synthetic;
pub mod system;

pub use backend::{LoopClosure, LoopClosureConfig};
pub use config::{ConfigError, HectorConfig};
pub use graph_slam::GraphSlam;
pub use log_odds::LogOddsGrid;
pub use matcher::{HectorMatcher, ScanMatch};
pub use pyramid::MapPyramid;

use rove_engine::grid::OccupancyGrid;
use rove_engine::math::{Pose2, Real, Vec2, wrap_angle};
use rove_engine::scan::LaserScan;

/// Coordinates beyond this many metres are treated as invalid input (f32 has no useful precision
/// left at 0.05 m there).
const MAX_ABS_COORD_M: Real = 1.0e6;

/// What happened to one scan.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MatchStatus {
    /// The first scan: it seeded the map at the initial pose.
    FirstScan,
    /// The match was accepted.
    Matched,
    /// The translation was only constrained along one direction (a featureless corridor): the
    /// match was kept along that direction and the prediction along the other.
    Degenerate,
    /// The match was rejected (too high a residual, too large a correction from its guess, too
    /// few points in the map, or a singular Hessian): the pose is the guess the match started
    /// from (the odometry prediction, unless an alternative guess fitted better), never the
    /// rejected match.
    Rejected,
    /// Too few valid beams to match: the pose is the prediction and the map is not updated.
    TooFewPoints,
    /// The scan or odometry was unusable (NaN or huge): the pose is the prediction, nothing else
    /// changed.
    InvalidInput,
}

/// Quality figures of a match, from its Hessian and residual.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MatchQuality {
    /// Smaller and larger eigenvalues of the translational 2x2 block of the Hessian, per point,
    /// 1/m^2. Their ratio near 0 means a direction the scan does not constrain.
    pub translation_eigenvalues: (f64, f64),
    /// The rotational diagonal entry of the Hessian per point.
    pub rotation_information: f64,
    /// Mean `1 - M` over the points inside the map (0 = every end point on an occupied cell).
    pub mean_residual: f64,
    /// Valid beams used for matching.
    pub points: usize,
    /// Of them, inside the map at the final estimate.
    pub points_in_map: usize,
    /// Gauss-Newton iterations over all levels (all guesses).
    pub iterations: usize,
    /// True when the match started from an alternative guess (constant velocity or no motion)
    /// because it fit better than the odometry guess.
    pub alternative_guess: bool,
    /// Distance of the match from the guess it started from, metres.
    pub correction_m: Real,
    /// Rotation of the match from the guess it started from, radians.
    pub correction_rad: Real,
}

/// The result of [`HectorSlam::update`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SlamUpdate {
    /// The estimated pose of the sensor in the map frame.
    pub pose: Pose2,
    /// The prediction the match started from (previous estimate + odometry delta).
    pub prediction: Pose2,
    /// What happened.
    pub status: MatchStatus,
    /// Quality figures (zero for statuses without a match).
    pub quality: MatchQuality,
    /// True when the scan was integrated into the map.
    pub map_updated: bool,
}

/// Beam directions for one scan layout, recomputed only when the layout changes.
#[derive(Clone, Debug, Default)]
struct BeamTable {
    angle_min_rad: Real,
    angle_increment_rad: Real,
    directions: Vec<Vec2>,
}

impl BeamTable {
    fn update(&mut self, scan: &LaserScan) {
        if self.directions.len() == scan.ranges_m.len()
            && self.angle_min_rad == scan.angle_min_rad
            && self.angle_increment_rad == scan.angle_increment_rad
        {
            return;
        }
        self.angle_min_rad = scan.angle_min_rad;
        self.angle_increment_rad = scan.angle_increment_rad;
        self.directions.clear();
        self.directions.extend((0..scan.ranges_m.len()).map(|i| {
            let angle = scan.angle_min_rad as f64 + scan.angle_increment_rad as f64 * i as f64;
            let (s, c) = angle.sin_cos();
            Vec2::new(c as Real, s as Real)
        }));
    }
}

/// Hector SLAM for one robot: a map pyramid, a matcher and the pose estimate.
///
/// Feed it scans in motion order with [`HectorSlam::update`]. Poses are of the **sensor** (the
/// scan's frame) in the map frame; the map frame starts at the first odometry pose given (or the
/// identity), so that SLAM and odometry trajectories are directly comparable.
#[derive(Clone, Debug)]
pub struct HectorSlam {
    config: HectorConfig,
    matcher: HectorMatcher,
    pyramid: Option<MapPyramid>,
    pose: Pose2,
    last_odom: Option<Pose2>,
    /// The last estimated motion (for the constant-velocity guess).
    last_motion: Pose2,
    last_map_update_pose: Option<Pose2>,
    /// The last `match_scan` produced a matched pose whose scan `update_map` may integrate.
    map_update_pending: bool,
    beams: BeamTable,
    /// Scratch: the initial guesses of one match.
    guesses: Vec<Pose2>,
    hits_in_sensor: Vec<Vec2>,
    /// The hits used for matching: those not near the range limit.
    match_points_in_sensor: Vec<Vec2>,
    clears_in_sensor: Vec<Vec2>,
    scans: usize,
}

impl HectorSlam {
    /// A SLAM instance; fails when the configuration is out of range.
    pub fn new(config: HectorConfig) -> Result<Self, ConfigError> {
        config.validate()?;
        Ok(Self {
            matcher: HectorMatcher::new(&config),
            config,
            pyramid: None,
            pose: Pose2::IDENTITY,
            last_odom: None,
            last_motion: Pose2::IDENTITY,
            last_map_update_pose: None,
            map_update_pending: false,
            beams: BeamTable::default(),
            guesses: Vec::new(),
            hits_in_sensor: Vec::new(),
            match_points_in_sensor: Vec::new(),
            clears_in_sensor: Vec::new(),
            scans: 0,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &HectorConfig {
        &self.config
    }

    /// The current pose estimate (sensor in map frame).
    pub fn pose(&self) -> Pose2 {
        self.pose
    }

    /// Sets the weights of the odometry prior in scan matching (see
    /// [`HectorConfig::prior_translation_weight`]) from the next scan on.
    pub fn set_prior_weights(&mut self, translation: f64, rotation: f64) {
        self.config.prior_translation_weight = translation;
        self.config.prior_rotation_weight = rotation;
        self.matcher = HectorMatcher::new(&self.config);
    }

    /// The map pyramid, `None` before the first usable scan.
    pub fn map(&self) -> Option<&MapPyramid> {
        self.pyramid.as_ref()
    }

    /// Number of scans given to [`HectorSlam::update`].
    pub fn scans_processed(&self) -> usize {
        self.scans
    }

    /// The finest map level as a trinary grid: occupied where the occupancy probability is above
    /// `occupied_above`, free where below `free_below` (hector's own export uses 0.5 / 0.5:
    /// positive log-odds occupied, negative free), never-observed cells unknown.
    pub fn to_occupancy_grid(
        &self,
        occupied_above: Real,
        free_below: Real,
    ) -> Option<OccupancyGrid> {
        self.pyramid
            .as_ref()
            .map(|p| p.finest().to_occupancy_grid(occupied_above, free_below))
    }

    /// The end points (sensor frame) of the last scan given to [`HectorSlam::match_scan`]:
    /// returns and no-return clearing points, as integrated into the map.
    pub fn last_scan_points(&self) -> (&[Vec2], &[Vec2]) {
        (&self.hits_in_sensor, &self.clears_in_sensor)
    }

    /// Moves the estimate to `pose` (a back end's correction of the scan just integrated) and,
    /// when given, replaces the map by `map` (re-rendered at the corrected poses). Later scans
    /// are predicted from `pose`; the next map update is due from `pose` on. Returns the map
    /// no longer used (the one replaced, or `map` itself when `pose` is not valid).
    pub fn reanchor(&mut self, pose: Pose2, map: Option<MapPyramid>) -> Option<MapPyramid> {
        if !Self::valid_pose(&pose) {
            return map;
        }
        self.pose = pose;
        self.last_map_update_pose = Some(pose);
        map.and_then(|map| self.pyramid.replace(map))
    }

    fn valid_pose(pose: &Pose2) -> bool {
        pose.is_finite() && pose.x.abs() < MAX_ABS_COORD_M && pose.y.abs() < MAX_ABS_COORD_M
    }

    /// Splits the scan into matchable end points and no-return clearing points (sensor frame).
    fn extract_points(&mut self, scan: &LaserScan) {
        self.beams.update(scan);
        self.hits_in_sensor.clear();
        self.match_points_in_sensor.clear();
        let match_range_max = self.config.range_max_m - self.config.match_range_margin_m;
        self.clears_in_sensor.clear();
        let range_min = self.config.range_min_m.max(scan.range_min_m);
        let range_max = self.config.range_max_m;
        let clear_range = self.config.no_return_clear_range_m;
        let spacing_sq = self.config.min_point_spacing_m * self.config.min_point_spacing_m;
        let mut last_kept = Vec2::splat(Real::INFINITY);
        for (&range, &direction) in scan.ranges_m.iter().zip(&self.beams.directions) {
            if range.is_finite() && range >= range_min && range < scan.range_max_m {
                if range <= range_max {
                    let point = direction * range;
                    if spacing_sq > 0.0 && point.distance_squared(last_kept) < spacing_sq {
                        continue;
                    }
                    last_kept = point;
                    self.hits_in_sensor.push(point);
                    if range <= match_range_max {
                        self.match_points_in_sensor.push(point);
                    }
                } else if clear_range > 0.0 {
                    self.clears_in_sensor
                        .push(direction * clear_range.min(range_max));
                }
            } else if range == Real::INFINITY && clear_range > 0.0 {
                self.clears_in_sensor
                    .push(direction * clear_range.min(range_max));
            }
        }
    }

    /// Processes one scan taken at odometry pose `odom_pose` (of the sensor, in the odometry frame;
    /// `None` without odometry): predicts, matches against the map, checks the match, and updates
    /// the map when the pose moved past the thresholds since the last update. The same as
    /// [`HectorSlam::match_scan`] followed by [`HectorSlam::update_map`] (for ECS systems in two
    /// phases).
    pub fn update(&mut self, scan: &LaserScan, odom_pose: Option<Pose2>) -> SlamUpdate {
        let mut update = self.match_scan(scan, odom_pose);
        if !update.map_updated {
            update.map_updated = self.update_map();
        }
        update
    }

    /// The estimation half of [`HectorSlam::update`]: predicts, matches and judges the scan, and
    /// sets the pose. Does not touch the map, except that the very first usable scan seeds it
    /// (`map_updated` is then true).
    pub fn match_scan(&mut self, scan: &LaserScan, odom_pose: Option<Pose2>) -> SlamUpdate {
        self.scans += 1;
        self.map_update_pending = false;
        let odom_pose = odom_pose.filter(Self::valid_pose);
        // Prediction: previous estimate composed with the odometry delta.
        let delta = match (self.last_odom, odom_pose) {
            (Some(last), Some(now)) => Some(last.between(&now)),
            _ => None,
        };
        if odom_pose.is_some() {
            self.last_odom = odom_pose;
        }
        let prediction = match delta {
            Some(delta) if Self::valid_pose(&delta) => {
                let predicted = self.pose.compose(&delta);
                if Self::valid_pose(&predicted) {
                    predicted
                } else {
                    self.pose
                }
            }
            _ => self.pose,
        };
        let guess = if self.config.use_odometry_guess {
            prediction
        } else {
            self.pose
        };
        let angles_ok = scan.angle_min_rad.is_finite() && scan.angle_increment_rad.is_finite();
        if !angles_ok || scan.ranges_m.len() > 1_000_000 {
            self.pose = prediction;
            return SlamUpdate {
                pose: prediction,
                prediction,
                status: MatchStatus::InvalidInput,
                quality: MatchQuality::default(),
                map_updated: false,
            };
        }
        self.extract_points(scan);
        let points = self.match_points_in_sensor.len();

        let Some(pyramid) = self.pyramid.as_mut() else {
            // First usable scan: start the map frame at the first odometry pose.
            let start = odom_pose.unwrap_or(Pose2::IDENTITY);
            let can_seed_unmatched = self.config.map_unmatched_scans
                && odom_pose.is_some()
                && !(self.hits_in_sensor.is_empty() && self.clears_in_sensor.is_empty());
            if points < self.config.min_points && !can_seed_unmatched {
                self.pose = start;
                return SlamUpdate {
                    pose: start,
                    prediction: start,
                    status: MatchStatus::TooFewPoints,
                    quality: MatchQuality {
                        points,
                        ..MatchQuality::default()
                    },
                    map_updated: false,
                };
            }
            let mut pyramid = MapPyramid::new(&self.config, start.translation());
            pyramid.integrate_scan(&start, &self.hits_in_sensor, &self.clears_in_sensor);
            self.pyramid = Some(pyramid);
            self.pose = start;
            self.last_map_update_pose = Some(start);
            return SlamUpdate {
                pose: start,
                prediction: start,
                status: MatchStatus::FirstScan,
                quality: MatchQuality {
                    points,
                    ..MatchQuality::default()
                },
                map_updated: true,
            };
        };

        if points < self.config.min_points {
            self.pose = prediction;
            // Mapped at the prediction (dead reckoning) when configured and there is odometry.
            self.map_update_pending = self.config.map_unmatched_scans && delta.is_some();
            return SlamUpdate {
                pose: prediction,
                prediction,
                status: MatchStatus::TooFewPoints,
                quality: MatchQuality {
                    points,
                    ..MatchQuality::default()
                },
                map_updated: false,
            };
        }

        // Odometry that disagrees with the recent motion may have stalled or jumped: then also try
        // the constant-velocity guess and no motion; the best fit on the coarsest level wins.
        let mut guesses = std::mem::take(&mut self.guesses);
        guesses.clear();
        guesses.push(guess);
        if delta.is_some() && self.config.use_odometry_guess {
            let constant_velocity = self.pose.compose(&self.last_motion);
            let differs = |a: &Pose2, b: &Pose2| {
                (a.translation() - b.translation()).length() > self.config.alternative_guess_m
                    || wrap_angle(a.theta - b.theta).abs() > self.config.alternative_guess_rad
            };
            if differs(&guess, &constant_velocity) {
                guesses.push(constant_velocity);
                let steps = self.config.alternative_rotation_steps as i32;
                for k in (-steps..=steps).filter(|&k| k != 0) {
                    let turn = k as Real * self.config.alternative_rotation_step_rad;
                    guesses.push(Pose2::new(
                        constant_velocity.x,
                        constant_velocity.y,
                        constant_velocity.theta + turn,
                    ));
                }
                if differs(&self.pose, &constant_velocity) && differs(&self.pose, &guess) {
                    guesses.push(self.pose);
                }
            }
        }
        let (matched, guess_index) = self.matcher.match_scan_from(
            &self.match_points_in_sensor,
            pyramid,
            &guesses,
            delta.is_some().then_some(prediction),
        );
        let chosen_guess = guesses[guess_index];
        self.guesses = guesses;
        let alternative = guess_index > 0;
        let (status, pose, mut quality) = judge_match(
            &self.config,
            &matched,
            chosen_guess,
            prediction,
            delta.is_some(),
            points,
        );
        quality.alternative_guess = alternative;
        self.last_motion = self.pose.between(&pose);
        self.pose = pose;

        self.map_update_pending = true;
        SlamUpdate {
            pose,
            prediction,
            status,
            quality,
            map_updated: false,
        }
    }

    /// Integrates the scan of the last [`HectorSlam::match_scan`] into the map at its estimated
    /// pose, if that scan was matched and the pose moved past the update thresholds since the last
    /// map update. Returns whether the map changed. Idempotent until the next `match_scan`.
    pub fn update_map(&mut self) -> bool {
        if !std::mem::take(&mut self.map_update_pending) {
            return false;
        }
        let Some(pyramid) = self.pyramid.as_mut() else {
            return false;
        };
        let pose = self.pose;
        let moved = match self.last_map_update_pose {
            Some(last) => {
                let d = last.between(&pose);
                d.translation().length() > self.config.map_update_distance_m
                    || d.theta.abs() > self.config.map_update_angle_rad
            }
            None => true,
        };
        let map_updated =
            moved && pyramid.integrate_scan(&pose, &self.hits_in_sensor, &self.clears_in_sensor);
        if map_updated {
            self.last_map_update_pose = Some(pose);
        }
        map_updated
    }
}

/// Checks a match against the guess it started from and its Hessian; returns the status and the
/// pose to use: the match, the guess (rejected), or along an unconstrained direction the
/// odometry `prediction` (degenerate).
fn judge_match(
    config: &HectorConfig,
    matched: &ScanMatch,
    guess: Pose2,
    prediction: Pose2,
    has_odometry: bool,
    points: usize,
) -> (MatchStatus, Pose2, MatchQuality) {
    let h = &matched.hessian;
    let per_point = 1.0 / matched.points_in_map.max(1) as f64;
    let (small, large, strong_dir) = matcher::eigen_sym2(h[0][0], h[0][1], h[1][1]);
    let correction = matched.pose.translation() - guess.translation();
    let correction_rad = wrap_angle(matched.pose.theta - guess.theta);
    let quality = MatchQuality {
        translation_eigenvalues: (small * per_point, large * per_point),
        rotation_information: h[2][2] * per_point,
        mean_residual: matched.mean_residual,
        points,
        points_in_map: matched.points_in_map,
        iterations: matched.iterations,
        alternative_guess: false,
        correction_m: correction.length(),
        correction_rad,
    };
    let finite = matched.pose.is_finite() && small.is_finite() && large.is_finite();
    if !finite
        || large <= 0.0
        || matched.points_in_map < config.min_points
        || matched.mean_residual > config.max_mean_residual
    {
        return (MatchStatus::Rejected, guess, quality);
    }
    let (status, pose) = if has_odometry && small < config.degenerate_eigen_ratio * large {
        // Keep the correction only along the well-constrained direction.
        let dir = Vec2::new(strong_dir[0] as Real, strong_dir[1] as Real);
        let from_prediction = matched.pose.translation() - prediction.translation();
        let t = prediction.translation() + dir * from_prediction.dot(dir);
        (
            MatchStatus::Degenerate,
            Pose2::new(t.x, t.y, matched.pose.theta),
        )
    } else {
        (MatchStatus::Matched, matched.pose)
    };
    // The correction limit applies to what is kept: a corridor match that slid along the
    // corridor still corrects the heading and the distance to the walls.
    let kept_m = (pose.translation() - guess.translation()).length();
    let kept_rad = wrap_angle(pose.theta - guess.theta);
    let too_far = has_odometry
        && (kept_m > config.max_correction_m || kept_rad.abs() > config.max_correction_rad);
    if too_far {
        return (MatchStatus::Rejected, guess, quality);
    }
    (status, pose, quality)
}

#[cfg(test)]
mod tests;
