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
    /// The simulation tick in which the scan was taken (`None` for scans from a log): the one
    /// notion of a fresh scan, see [`LaserScan::is_fresh_at`].
    pub stamp_tick: Option<u64>,
}

impl LaserScan {
    /// True when this scan was taken in tick `tick` (the LiDAR fired this tick).
    pub fn is_fresh_at(&self, tick: u64) -> bool {
        self.stamp_tick == Some(tick) && !self.ranges_m.is_empty()
    }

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

    /// The beams whose angle lies strictly within `limit_rad` of straight ahead, exactly those
    /// with `beam_angle_rad(i).abs() < limit_rad` (they are contiguous: the angles are
    /// monotonic in the index), found by bisection rather than by visiting every beam.
    pub fn beams_within_rad(&self, limit_rad: Real) -> core::ops::Range<usize> {
        let n = self.ranges_m.len();
        let inside = |i: usize| self.beam_angle_rad(i).abs() < limit_rad;
        if self.angle_increment_rad < 0.0 {
            let lo = (0..n).find(|&i| inside(i)).unwrap_or(n);
            let hi = (lo..n).find(|&i| !inside(i)).unwrap_or(n);
            return lo..hi;
        }
        // The first index for which `beyond` holds, for a predicate false then true.
        let partition = |beyond: &dyn Fn(usize) -> bool| {
            let (mut lo, mut hi) = (0, n);
            while lo < hi {
                let mid = (lo + hi) / 2;
                if beyond(mid) { hi = mid } else { lo = mid + 1 }
            }
            lo
        };
        let lo = partition(&|i| self.beam_angle_rad(i) > -limit_rad);
        let hi = partition(&|i| self.beam_angle_rad(i) >= limit_rad);
        lo..hi.max(lo)
    }

    /// True when beam `beam_index` returned a valid range.
    #[inline]
    pub fn is_hit(&self, beam_index: usize) -> bool {
        let r = self.ranges_m[beam_index];
        r.is_finite() && r >= self.range_min_m && r < self.range_max_m
    }

    /// The beams that returned a valid range, in beam order.
    pub fn hit_indices(&self) -> impl Iterator<Item = usize> + '_ {
        (0..self.ranges_m.len()).filter(|&i| self.is_hit(i))
    }

    /// End point of beam `beam_index`, in the robot frame.
    #[inline]
    pub fn hit_in_robot(&self, beam_index: usize) -> Vec2 {
        let (s, c) = self.beam_angle_rad(beam_index).sin_cos();
        Vec2::new(c, s) * self.ranges_m[beam_index]
    }

    /// End points of the valid returns, in the robot frame, in beam order.
    pub fn hits_in_robot(&self) -> impl Iterator<Item = Vec2> + '_ {
        self.hit_indices().map(|i| self.hit_in_robot(i))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn beams_within_match_the_angle_filter() {
        for (angle_min_rad, inc, beams) in [
            (-2.356_194_5, 0.004_363_323, 1081usize),
            (-1.570_796_4, 0.017_453_292, 180),
            (0.2, 0.01, 50),
            (1.0, -0.01, 300),
            (0.0, 0.0, 3),
            (0.0, 0.1, 0),
        ] {
            let scan = LaserScan {
                angle_min_rad,
                angle_increment_rad: inc,
                ranges_m: vec![1.0; beams],
                ..Default::default()
            };
            for limit in [0.0, 0.3, 0.5, 2.0, 4.0] {
                let expected: Vec<usize> = (0..beams)
                    .filter(|&i| scan.beam_angle_rad(i).abs() < limit)
                    .collect();
                let got: Vec<usize> = scan.beams_within_rad(limit).collect();
                assert_eq!(got, expected, "min {angle_min_rad} inc {inc} limit {limit}");
            }
        }
    }
}
