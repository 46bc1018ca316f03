//! The one module that knows the math library.
//!
//! rove uses the glam version that parry2d uses (re-exported through `parry2d::math`), so geometry
//! needs no conversion. Angles are radians, lengths metres, everywhere.

pub use parry2d::math::{Real, Vec2};

use serde::{Deserialize, Serialize};

/// Wraps an angle to `(-pi, pi]`. The one angle-wrap helper of the code base.
#[inline]
pub fn wrap_angle(angle_rad: Real) -> Real {
    use core::f32::consts::{PI, TAU};
    if angle_rad.is_finite() && angle_rad > -PI && angle_rad <= PI {
        return angle_rad;
    }
    let mut wrapped = angle_rad.rem_euclid(TAU);
    if wrapped > PI {
        wrapped -= TAU;
    }
    wrapped
}

/// `x.floor() as i32` without the library call that `floor` is on x86-64 CPUs before SSE4.1
/// (rove's baseline target): the same value for every input (NaN gives 0, values beyond the
/// range saturate). Hot cell look-ups use it.
#[inline(always)]
pub fn floor_i32(x: Real) -> i32 {
    let truncated = x as i32;
    // Truncation rounds negative non-integers up; a saturated value is never above `x`.
    truncated.saturating_sub(((truncated as Real) > x) as i32)
}

/// `x.floor() as i64`, as [`floor_i32`].
#[inline(always)]
pub fn floor_i64(x: Real) -> i64 {
    let truncated = x as i64;
    truncated.saturating_sub(((truncated as Real) > x) as i64)
}

/// `x.ceil() as i32`, as [`floor_i32`].
#[inline(always)]
pub fn ceil_i32(x: Real) -> i32 {
    let truncated = x as i32;
    truncated.saturating_add(((truncated as Real) < x) as i32)
}

/// A rigid 2D transform: a position `(x, y)` in metres and a heading `theta` in radians.
///
/// Read names right to left: `world_from_robot * point_in_robot == point_in_world`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose2 {
    /// x position in metres.
    pub x: Real,
    /// y position in metres.
    pub y: Real,
    /// Heading in radians, kept in `(-pi, pi]` by the constructors.
    pub theta: Real,
}

impl Pose2 {
    /// The identity transform.
    pub const IDENTITY: Self = Self {
        x: 0.0,
        y: 0.0,
        theta: 0.0,
    };

    /// A pose from its parts; `theta` is wrapped.
    #[inline]
    pub fn new(x: Real, y: Real, theta: Real) -> Self {
        Self {
            x,
            y,
            theta: wrap_angle(theta),
        }
    }

    /// The translation part.
    #[inline]
    pub fn translation(&self) -> Vec2 {
        Vec2::new(self.x, self.y)
    }

    /// `(cos theta, sin theta)`: the unit heading vector.
    #[inline]
    pub fn heading(&self) -> Vec2 {
        let (s, c) = self.theta.sin_cos();
        Vec2::new(c, s)
    }

    /// `self * other`: the transform that first applies `other`, then `self`.
    #[inline]
    pub fn compose(&self, other: &Pose2) -> Pose2 {
        let (s, c) = self.theta.sin_cos();
        Pose2::new(
            self.x + c * other.x - s * other.y,
            self.y + s * other.x + c * other.y,
            self.theta + other.theta,
        )
    }

    /// The inverse transform: `self.inverse().compose(self) == IDENTITY`.
    #[inline]
    pub fn inverse(&self) -> Pose2 {
        let (s, c) = self.theta.sin_cos();
        Pose2::new(
            -c * self.x - s * self.y,
            s * self.x - c * self.y,
            -self.theta,
        )
    }

    /// `self^-1 * other`: `other` expressed in the frame of `self`.
    #[inline]
    pub fn between(&self, other: &Pose2) -> Pose2 {
        self.inverse().compose(other)
    }

    /// Transforms a point from this pose's frame into the parent frame.
    #[inline]
    pub fn transform_point(&self, point: Vec2) -> Vec2 {
        let (s, c) = self.theta.sin_cos();
        Vec2::new(
            self.x + c * point.x - s * point.y,
            self.y + s * point.x + c * point.y,
        )
    }

    /// Rotates a vector (no translation).
    #[inline]
    pub fn rotate_vector(&self, vector: Vec2) -> Vec2 {
        let (s, c) = self.theta.sin_cos();
        Vec2::new(c * vector.x - s * vector.y, s * vector.x + c * vector.y)
    }

    /// The parry2d isometry of this pose, for collision queries.
    #[inline]
    pub fn to_parry(&self) -> parry2d::math::Pose {
        parry2d::math::Pose::new(self.translation(), self.theta)
    }

    /// True when every component is finite.
    #[inline]
    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.theta.is_finite()
    }
}

impl core::ops::Mul for Pose2 {
    type Output = Pose2;
    #[inline]
    fn mul(self, rhs: Pose2) -> Pose2 {
        self.compose(&rhs)
    }
}

impl core::ops::Mul<Vec2> for Pose2 {
    type Output = Vec2;
    #[inline]
    fn mul(self, rhs: Vec2) -> Vec2 {
        self.transform_point(rhs)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integer_floor_and_ceil_match_the_library_for_every_kind_of_input() {
        let mut values = vec![
            0.0,
            -0.0,
            0.5,
            -0.5,
            -1.0,
            -1.000_000_1,
            2.999_999_8,
            -3e9,
            3e9,
            -1e19,
            1e19,
            Real::NAN,
            Real::INFINITY,
            Real::NEG_INFINITY,
            Real::MIN_POSITIVE,
            -Real::MIN_POSITIVE,
            i32::MIN as Real,
            i32::MAX as Real,
        ];
        values.extend((-4000..4000).map(|i| i as Real * 0.0137));
        for x in values {
            assert_eq!(floor_i32(x), x.floor() as i32, "floor_i32({x})");
            assert_eq!(floor_i64(x), x.floor() as i64, "floor_i64({x})");
            assert_eq!(ceil_i32(x), x.ceil() as i32, "ceil_i32({x})");
        }
    }
    use core::f32::consts::PI;

    #[test]
    fn wrap_angle_stays_in_half_open_range() {
        for k in -20..20 {
            let a = 0.3 + k as f32 * 2.0 * PI;
            let w = wrap_angle(a);
            assert!((w - 0.3).abs() < 1e-4, "wrap({a}) = {w}");
        }
        assert_eq!(wrap_angle(PI), PI);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-6, "-pi maps to pi");
        assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-5);
    }

    #[test]
    fn compose_inverse_is_identity() {
        let p = Pose2::new(1.5, -2.0, 0.7);
        let q = p.inverse().compose(&p);
        assert!(
            q.x.abs() < 1e-6 && q.y.abs() < 1e-6 && q.theta.abs() < 1e-6,
            "{q:?}"
        );
        let r = Pose2::new(-0.3, 0.4, -2.5);
        let back = p.compose(&p.between(&r));
        assert!((back.x - r.x).abs() < 1e-5 && (back.y - r.y).abs() < 1e-5);
        assert!(wrap_angle(back.theta - r.theta).abs() < 1e-5);
    }

    #[test]
    fn transform_point_matches_parry() {
        let p = Pose2::new(2.0, 1.0, PI / 2.0);
        let pt = p * Vec2::new(1.0, 0.0);
        assert!((pt - Vec2::new(2.0, 2.0)).length() < 1e-6, "{pt:?}");
        let via_parry = p.to_parry() * Vec2::new(1.0, 0.0);
        assert!((pt - via_parry).length() < 1e-6);
    }
}
