//! [`GraphSlam`]: the Hector front end with the optional pose-graph back end
//! ([`super::backend::LoopClosure`]). Without the back end (the default; `--loop-closure` or
//! `slam: (loop_closure: true)` in a scene adds it) it is Hector SLAM alone, scan for scan.

use super::backend::{Correction, LoopClosure, LoopClosureConfig};
use super::{ConfigError, HectorConfig, HectorSlam, MapPyramid, SlamUpdate};
use rove_engine::grid::OccupancyGrid;
use rove_engine::math::{Pose2, Real};
use rove_engine::scan::LaserScan;

/// Hector SLAM with loop closure.
#[derive(Clone, Debug)]
pub struct GraphSlam {
    front: HectorSlam,
    back: Option<LoopClosure>,
    /// The correction of the last map update, if the back end made one.
    last_correction: Option<Correction>,
}

impl GraphSlam {
    /// The front end with `config`, and the back end when `loop_closure` is given.
    pub fn new(
        config: HectorConfig,
        loop_closure: Option<LoopClosureConfig>,
    ) -> Result<Self, ConfigError> {
        let front = HectorSlam::new(config)?;
        let back = loop_closure.map(|c| LoopClosure::new(c, front.config()));
        Ok(Self {
            front,
            back,
            last_correction: None,
        })
    }

    /// The front end.
    pub fn front_end(&self) -> &HectorSlam {
        &self.front
    }

    /// The back end, when loop closure is on.
    pub fn back_end(&self) -> Option<&LoopClosure> {
        self.back.as_ref()
    }

    /// See [`HectorSlam::set_prior_weights`].
    pub fn set_prior_weights(&mut self, translation: f64, rotation: f64) {
        self.front.set_prior_weights(translation, rotation);
    }

    /// The front end's settings.
    pub fn config(&self) -> &HectorConfig {
        self.front.config()
    }

    /// The current pose estimate (sensor in map frame), corrected by the back end.
    pub fn pose(&self) -> Pose2 {
        self.front.pose()
    }

    /// The map the front end matches against (re-rendered after loop closures).
    pub fn map(&self) -> Option<&MapPyramid> {
        self.front.map()
    }

    /// See [`HectorSlam::to_occupancy_grid`].
    pub fn to_occupancy_grid(
        &self,
        occupied_above: Real,
        free_below: Real,
    ) -> Option<OccupancyGrid> {
        self.front.to_occupancy_grid(occupied_above, free_below)
    }

    /// Scans processed.
    pub fn scans_processed(&self) -> usize {
        self.front.scans_processed()
    }

    /// The correction the back end made at the last map update, if any.
    pub fn last_correction(&self) -> Option<Correction> {
        self.last_correction
    }

    /// [`GraphSlam::match_scan`] then [`GraphSlam::update_map`] (the offline runner's step).
    pub fn update(&mut self, scan: &LaserScan, odom_pose: Option<Pose2>) -> SlamUpdate {
        let mut update = self.match_scan(scan, odom_pose);
        if !update.map_updated {
            update.map_updated = self.update_map();
        }
        update.pose = self.front.pose();
        update
    }

    /// The front end's estimation half (see [`HectorSlam::match_scan`]); the first scan
    /// seeds the map and becomes the first keyframe.
    pub fn match_scan(&mut self, scan: &LaserScan, odom_pose: Option<Pose2>) -> SlamUpdate {
        self.last_correction = None;
        let update = self.front.match_scan(scan, odom_pose);
        if update.map_updated && self.back.as_ref().is_some_and(|b| b.keyframes().is_empty()) {
            self.add_keyframe();
        }
        update
    }

    /// Integrates the last matched scan (see [`HectorSlam::update_map`]); when it was
    /// integrated it becomes a keyframe of the back end, which may close a loop, optimise the
    /// graph, re-render the map and correct the pose. Returns whether the map changed (a
    /// re-rendering only follows an integrated scan).
    pub fn update_map(&mut self) -> bool {
        let updated = self.front.update_map();
        if updated {
            self.add_keyframe();
        }
        updated
    }

    fn add_keyframe(&mut self) {
        let Some(back) = self.back.as_mut() else {
            return;
        };
        let (hits, clears) = self.front.last_scan_points();
        let Some(correction) = back.add_keyframe(self.front.pose(), hits, clears) else {
            return;
        };
        let map = if correction.rerender {
            back.render(self.front.config())
        } else {
            None
        };
        if let Some(old) = self.front.reanchor(correction.pose, map) {
            back.recycle(old);
        }
        self.last_correction = Some(correction);
    }

    /// The optimised pose of a scan whose front-end pose was `frontend_pose` when keyframe
    /// `keyframe` was the latest: the keyframe's optimised pose composed with the front end's
    /// motion since it. Without the back end (or before the first keyframe), the pose itself.
    pub fn optimized_pose(&self, frontend_pose: Pose2, keyframe: Option<usize>) -> Pose2 {
        match (self.back.as_ref(), keyframe) {
            (Some(back), Some(k)) if k < back.keyframes().len() => {
                let since = back.keyframes()[k].frontend_pose.between(&frontend_pose);
                back.keyframe_pose(k).compose(&since)
            }
            _ => frontend_pose,
        }
    }

    /// Re-renders the map from the optimised keyframes when loop closures moved them (the end
    /// of an offline run), keeping the pose.
    pub fn finish(&mut self) {
        let Some(back) = self.back.as_mut() else {
            return;
        };
        if back.closures().is_empty() {
            return;
        }
        if let Some(map) = back.render(self.front.config()) {
            let pose = self.front.pose();
            // The run ends here: the old map is not drawn into again.
            drop(self.front.reanchor(pose, Some(map)));
        }
    }

    /// The index of the latest keyframe, if any.
    pub fn latest_keyframe(&self) -> Option<usize> {
        self.back
            .as_ref()
            .and_then(|b| b.keyframes().len().checked_sub(1))
    }
}
