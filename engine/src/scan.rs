//! The laser scan type shared by the simulator, SLAM and the recorders.

use crate::math::{Real, Vec2};
use bevy_ecs::component::Component;

/// One planar laser scan, in the frame of the robot that took it (the sensor sits at the robot's
/// origin, looking along +x). Beam `i` points at `angle_min_rad + i * angle_increment_rad`.
///
/// A beam with no return (nothing within `range_max_m`) holds `Real::INFINITY`, as ROS does.
#[derive(Component, Clone, Debug, Default, PartialEq)]
pub struct LaserScan {
    /// Angle of the first beam, radians (counter-clockwise from +x).
    pub angle_min_rad: Real,
    /// Angle between consecutive beams, radians.
    pub angle_increment_rad: Real,
    /// Shortest measurable range, metres.
    pub range_min_m: Real,
    /// Longest measurable range, metres.
    pub range_max_m: Real,
    /// Measured ranges, metres; `INFINITY` for no return.
    pub ranges_m: Vec<Real>,
    /// Time the scan was taken, simulation seconds.
    pub stamp_secs: f64,
}

impl LaserScan {
    /// Angle of the last beam, radians.
    pub fn angle_max_rad(&self) -> Real {
        self.angle_min_rad
            + self.angle_increment_rad * (self.ranges_m.len().saturating_sub(1)) as Real
    }

    /// Angle of beam `beam_index`, radians.
    #[inline]
    pub fn beam_angle_rad(&self, beam_index: usize) -> Real {
        self.angle_min_rad + self.angle_increment_rad * beam_index as Real
    }

    /// True when beam `beam_index` returned a valid range.
    #[inline]
    pub fn is_hit(&self, beam_index: usize) -> bool {
        let r = self.ranges_m[beam_index];
        r.is_finite() && r >= self.range_min_m && r < self.range_max_m
    }

    /// End points of the valid returns, in the robot frame, in beam order.
    pub fn hits_in_robot(&self) -> impl Iterator<Item = Vec2> + '_ {
        (0..self.ranges_m.len())
            .filter(|&i| self.is_hit(i))
            .map(move |i| {
                let (s, c) = self.beam_angle_rad(i).sin_cos();
                Vec2::new(c, s) * self.ranges_m[i]
            })
    }
}
