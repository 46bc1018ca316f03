//! The typed settings of the Hector SLAM core.

use rove_engine::math::Real;
use serde::{Deserialize, Serialize};

/// Settings of [`crate::slam::HectorSlam`]. Defaults follow hector_mapping's (resolution 0.05 m,
/// 3 levels, p_free 0.4, p_occupied 0.9, map update at 0.4 m / 0.9 rad), plus the range filter,
/// convergence test, degeneracy handling and match-rejection rules rove adds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct HectorConfig {
    /// Cell side of the finest map level, metres. Default 0.05.
    pub cell_m: Real,
    /// Number of pyramid levels; level `l` has cells of `cell_m * 2^l`. Default 3 (1..=6).
    pub levels: usize,
    /// Probability a beam passing through a cell assigns to it (below 0.5). Default 0.4.
    pub p_free: Real,
    /// Probability a beam ending in a cell assigns to it (above 0.5). Default 0.9.
    pub p_occupied: Real,
    /// Log-odds clamp, lower bound. Default -2.0 (about p = 0.12), so that a cell once free can be
    /// re-marked occupied by a few hits.
    pub log_odds_min: Real,
    /// Log-odds clamp, upper bound. Default 3.5 (about p = 0.97), so that a moved obstacle can be
    /// cleared by a few beams.
    pub log_odds_max: Real,
    /// The map is updated when the pose moved this far since the last map update, metres.
    /// Default 0.4.
    pub map_update_distance_m: Real,
    /// ... or turned this much since the last map update, radians. Default 0.9.
    pub map_update_angle_rad: Real,
    /// Start the match from the previous estimate composed with the odometry delta (when
    /// odometry is given). `false` is pure hector (start from the previous estimate). Default true.
    pub use_odometry_guess: bool,
    /// Gauss-Newton iterations on each coarse level. Default 4 (hector: 1 + 3).
    pub iterations_coarse: usize,
    /// Gauss-Newton iterations on the finest level. Default 6 (hector: 1 + 5).
    pub iterations_finest: usize,
    /// A level stops iterating when the step moves the pose less than this many cells of that
    /// level, and the rotation step moves a point 2 m away less than this many cells. Default 0.05.
    pub convergence_epsilon: Real,
    /// Largest rotation of one Gauss-Newton step, radians. Default 0.2 (as hector).
    pub max_rotation_step_rad: Real,
    /// Beams shorter than this are ignored, metres. Default 0.1.
    pub range_min_m: Real,
    /// Beams longer than this are ignored for matching and marking, metres (hector's
    /// `laser_max_dist`). Default 30.
    pub range_max_m: Real,
    /// An end point closer than this to the previous kept end point (in beam order) is dropped
    /// for matching and mapping, metres; 0 keeps all. Dense beams on near walls add cost but no
    /// information at the finest cell size. Default 0.05 (one finest cell); hector keeps all.
    pub min_point_spacing_m: Real,
    /// A beam that hits leaves the cells within this distance before its end cell unmarked
    /// instead of free, metres. A beam grazing a wall runs through several cells of the wall's
    /// row before its end; marking them free erodes the wall into dots, which fakes information
    /// along corridors. Default 0 (hector marks them free).
    pub hit_free_gap_m: Real,
    /// Hits within this distance of [`Self::range_max_m`] are mapped but not matched, metres.
    /// They fall where the map built from earlier poses ends, and the edge between mapped wall and
    /// unknown cells pulls the match back: the classic stickiness of hector in long corridors.
    /// Default 1.0.
    pub match_range_margin_m: Real,
    /// A beam with no return (or longer than [`Self::range_max_m`]) clears the cells along it up
    /// to this range (marking nothing occupied), metres; 0 disables (as hector, which ignores
    /// such beams). Open space then becomes known free, which exploration needs; kept short
    /// because a dark or glass surface can fail to return. Default 5.
    pub no_return_clear_range_m: Real,
    /// Scans with fewer valid beams than this are not matched (the prediction is kept). Default 20.
    pub min_points: usize,
    /// Scans with too few points to match are still mapped at the odometry prediction (when there
    /// is odometry), and may seed the map. A robot in open space beyond its LiDAR's reach then
    /// still clears the space around it with its no-return beams: with a short-range LiDAR
    /// (Explore-Bench's 3.5 m) the frontier it drives to would otherwise never clear. Hector
    /// ignores such scans (false). Default true.
    pub map_unmatched_scans: bool,
    /// Side of the initial square map, metres; it grows when the robot or the scan approaches the
    /// border. Default 40.
    pub initial_map_size_m: Real,
    /// The map never grows beyond this many finest cells per side (then out-of-map endpoints are
    /// clipped). Default 8192 (410 m at 0.05 m).
    pub max_map_side_cells: u32,
    /// Translational degeneracy: when the smaller eigenvalue of the translational Hessian block is
    /// below this share of the larger one (a featureless corridor), the match is kept only along
    /// the well-constrained direction and the odometry prediction along the other (only with
    /// odometry). Grazing beams leave a corridor's walls dotted in the grid, which fakes some
    /// information along it, so the ratio of a real corridor is about 0.1, not 0; on MIT CSAIL
    /// 0.15 flags at most a handful of the 1988 scans. Default 0.15.
    pub degenerate_eigen_ratio: f64,
    /// When the odometry guess and the constant-velocity guess (previous estimate + last estimated
    /// motion) differ by more than this rotation, radians, or [`Self::alternative_guess_m`],
    /// metres, the scan is matched from both (and from the previous estimate) and the best fit
    /// kept. Guards against odometry that stalls and then catches up in one jump, as MIT CSAIL's
    /// does. Default 0.05 rad.
    pub alternative_guess_rad: Real,
    /// See [`Self::alternative_guess_rad`]; metres. Default 0.1.
    pub alternative_guess_m: Real,
    /// With alternative guesses, the constant-velocity guess is also tried turned by
    /// `k * alternative_rotation_step_rad` for `k = ±1 ..= ±alternative_rotation_steps` (the robot
    /// may turn faster than before while the odometry stalls), radians. Default 0.15.
    pub alternative_rotation_step_rad: Real,
    /// See [`Self::alternative_rotation_step_rad`]. Default 1.
    pub alternative_rotation_steps: usize,
    /// A match is rejected (the guess is kept) when its mean residual `1 - M` is above this.
    /// Default 0.8.
    pub max_mean_residual: f64,
    /// A match is rejected when it moves the pose farther than this from the odometry prediction,
    /// metres (only with odometry). Default 0.5.
    pub max_correction_m: Real,
    /// ... or turns it more than this, radians. Default 0.35.
    pub max_correction_rad: Real,
    /// Weight of the odometry prediction in the match, per point, 1/m² (Cartographer's
    /// `translation_weight` squared): the cost gains `w |t - t_predicted|^2` per point. Resists
    /// the slide of a match along a corridor towards where the map ends. 0 disables (hector).
    /// Default 0.
    pub prior_translation_weight: f64,
    /// The same for the heading, 1/rad². Default 0.
    pub prior_rotation_weight: f64,
}

impl Default for HectorConfig {
    fn default() -> Self {
        Self {
            cell_m: 0.05,
            levels: 3,
            p_free: 0.4,
            p_occupied: 0.9,
            log_odds_min: -2.0,
            log_odds_max: 3.5,
            map_update_distance_m: 0.4,
            map_update_angle_rad: 0.9,
            use_odometry_guess: true,
            iterations_coarse: 4,
            iterations_finest: 6,
            convergence_epsilon: 0.05,
            max_rotation_step_rad: 0.2,
            range_min_m: 0.1,
            range_max_m: 30.0,
            min_point_spacing_m: 0.05,
            hit_free_gap_m: 0.0,
            match_range_margin_m: 1.0,
            no_return_clear_range_m: 5.0,
            min_points: 20,
            map_unmatched_scans: true,
            initial_map_size_m: 40.0,
            max_map_side_cells: 8192,
            degenerate_eigen_ratio: 0.15,
            alternative_guess_rad: 0.05,
            alternative_guess_m: 0.1,
            alternative_rotation_step_rad: 0.15,
            alternative_rotation_steps: 1,
            max_mean_residual: 0.8,
            max_correction_m: 0.5,
            max_correction_rad: 0.35,
            prior_translation_weight: 0.0,
            prior_rotation_weight: 0.0,
        }
    }
}

/// Why a configuration cannot be used.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("invalid HectorConfig: {0}")]
pub struct ConfigError(pub String);

impl HectorConfig {
    /// Checks the ranges of the settings.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let fail = |what: &str| Err(ConfigError(what.to_string()));
        if !(self.cell_m.is_finite() && self.cell_m > 1e-4) {
            return fail("cell_m must be finite and > 1e-4 m");
        }
        if !(1..=6).contains(&self.levels) {
            return fail("levels must be in 1..=6");
        }
        if !(self.p_free > 0.0 && self.p_free < 0.5) {
            return fail("p_free must be in (0, 0.5)");
        }
        if !(self.p_occupied > 0.5 && self.p_occupied < 1.0) {
            return fail("p_occupied must be in (0.5, 1)");
        }
        if !(self.log_odds_min < 0.0 && self.log_odds_max > 0.0) {
            return fail("log_odds_min must be < 0 < log_odds_max");
        }
        if !(self.range_max_m > self.range_min_m
            && self.range_min_m >= 0.0
            && self.range_max_m.is_finite())
        {
            return fail("need 0 <= range_min_m < range_max_m < inf");
        }
        if !(self.initial_map_size_m.is_finite() && self.initial_map_size_m > 0.0) {
            return fail("initial_map_size_m must be positive");
        }
        let coarse_factor = 1u32 << (self.levels - 1);
        if self.max_map_side_cells < 16 * coarse_factor || self.max_map_side_cells > 16384 {
            return fail("max_map_side_cells must be in 16 * 2^(levels - 1) ..= 16384");
        }
        if !(self.match_range_margin_m.is_finite() && self.match_range_margin_m >= 0.0) {
            return fail("match_range_margin_m must be finite and >= 0");
        }
        if !(self.hit_free_gap_m.is_finite() && self.hit_free_gap_m >= 0.0) {
            return fail("hit_free_gap_m must be finite and >= 0");
        }
        if !(self.min_point_spacing_m.is_finite() && self.min_point_spacing_m >= 0.0) {
            return fail("min_point_spacing_m must be finite and >= 0");
        }
        if !self.no_return_clear_range_m.is_finite() || self.no_return_clear_range_m < 0.0 {
            return fail("no_return_clear_range_m must be finite and >= 0");
        }
        Ok(())
    }

    /// Log-odds added to a cell a beam passes through (negative).
    pub fn log_odds_free(&self) -> Real {
        (self.p_free / (1.0 - self.p_free)).ln()
    }

    /// Log-odds added to a cell a beam ends in (positive).
    pub fn log_odds_occupied(&self) -> Real {
        (self.p_occupied / (1.0 - self.p_occupied)).ln()
    }
}
