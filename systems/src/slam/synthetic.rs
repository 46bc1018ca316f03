//! Synthetic scans for tests and benchmarks: a world of line segments and a tiny ray caster. Not
//! the simulator's LiDAR (that one casts against the scene's parry2d shapes); this exists so that
//! the SLAM core can be tested and benchmarked on its own.

use rove_engine::math::{Pose2, Real, Vec2};
use rove_engine::scan::LaserScan;

/// A world of wall segments `(a, b)`.
#[derive(Clone, Debug, Default)]
pub struct SegmentWorld {
    /// The walls.
    pub segments: Vec<(Vec2, Vec2)>,
}

impl SegmentWorld {
    /// Adds the closed polygon through `corners`.
    pub fn add_polygon(&mut self, corners: &[Vec2]) {
        for (i, &a) in corners.iter().enumerate() {
            self.segments.push((a, corners[(i + 1) % corners.len()]));
        }
    }

    /// An indoor-like test world: a 20 m x 12 m room with a free-standing inner wall, two pillars and a few
    /// angled walls, so that scans constrain all three pose dimensions.
    pub fn indoor() -> Self {
        let mut world = Self::default();
        let v = Vec2::new;
        world.add_polygon(&[v(-10.0, -6.0), v(10.0, -6.0), v(10.0, 6.0), v(-10.0, 6.0)]);
        world.segments.push((v(-2.0, -1.0), v(-2.0, 3.0)));
        world.segments.push((v(4.0, 6.0), v(4.0, 2.0)));
        world.segments.push((v(6.0, -6.0), v(10.0, -2.5)));
        world.segments.push((v(-10.0, 3.0), v(-7.0, 6.0)));
        for c in [v(2.0, -2.0), v(-6.0, -2.0), v(7.0, 2.5)] {
            let h = 0.3;
            world.add_polygon(&[c + v(-h, -h), c + v(h, -h), c + v(h, h), c + v(-h, h)]);
        }
        world
    }

    /// Distance from `origin` along the unit `direction` to the nearest wall, if any.
    pub fn cast(&self, origin: Vec2, direction: Vec2) -> Option<Real> {
        let mut best: Option<Real> = None;
        for &(a, b) in &self.segments {
            let e = b - a;
            let denom = direction.perp_dot(e);
            if denom.abs() < 1e-9 {
                continue;
            }
            let w = a - origin;
            let t = w.perp_dot(e) / denom;
            let u = w.perp_dot(direction) / denom;
            if t > 1e-6 && (0.0..=1.0).contains(&u) && best.is_none_or(|d| t < d) {
                best = Some(t);
            }
        }
        best
    }

    /// A scan from `world_from_sensor`: `beams` beams from `angle_min_rad` over `fov_rad`, ranges
    /// beyond `range_max_m` reported as no return (`INFINITY`).
    pub fn scan(
        &self,
        world_from_sensor: &Pose2,
        beams: usize,
        angle_min_rad: Real,
        fov_rad: Real,
        range_max_m: Real,
    ) -> LaserScan {
        let increment = fov_rad / (beams.max(2) - 1) as Real;
        let ranges_m = (0..beams)
            .map(|i| {
                let angle = world_from_sensor.theta + angle_min_rad + increment * i as Real;
                let (s, c) = angle.sin_cos();
                match self.cast(world_from_sensor.translation(), Vec2::new(c, s)) {
                    Some(r) if r < range_max_m => r,
                    _ => Real::INFINITY,
                }
            })
            .collect();
        LaserScan {
            angle_min_rad,
            angle_increment_rad: increment,
            range_min_m: 0.0,
            range_max_m,
            ranges_m,
            stamp_secs: 0.0,
            stamp_tick: None,
        }
    }
}
