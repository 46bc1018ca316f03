//! The fast `atan2` of the angular sweep: [`fast_atan2`], its two-point form [`fast_atan2_pair`]
//! and the octant polynomial they share.

use crate::math::{Real, Vec2};

/// `atan2(y, x)` by a degree-11 odd polynomial on the first octant, error below 1e-5 rad
/// (checked by a test); 0 at the origin. The sweep only uses it to choose which beams to test,
/// with a margin of slack (1e-4 rad, ten times that error), so the ranges stay exact.
#[inline]
pub fn fast_atan2(y: Real, x: Real) -> Real {
    use core::f32::consts::{FRAC_PI_2, PI};
    let (ax, ay) = (x.abs(), y.abs());
    // Branch-free: the octant, the half-plane and the sign are selected with masks, because
    // the sweep calls this for segments all around the sensor, whose signs no predictor guesses.
    let (num, den) = (ax.min(ay), ax.max(ay));
    if den == 0.0 {
        return 0.0;
    }
    let r = atan_octant(num / den, |c| c);
    let r = select(ay > ax, FRAC_PI_2 - r, r);
    let r = select(x < 0.0, PI - r, r);
    Real::from_bits(r.to_bits() ^ (((y < 0.0) as u32) << 31))
}

/// `atan(z)` for `z` in `[0, 1]` by the odd polynomial of [`fast_atan2`], in `f32` or in the
/// lanes of a vector (`splat` makes a coefficient one): the same operations in the same order
/// either way.
#[inline(always)]
fn atan_octant<T>(z: T, splat: impl Fn(Real) -> T) -> T
where
    T: Copy + core::ops::Mul<Output = T> + core::ops::Add<Output = T>,
{
    let z2 = z * z;
    z * (splat(0.999_977_26)
        + z2 * (splat(-0.332_623_47)
            + z2 * (splat(0.193_543_46)
                + z2 * (splat(-0.116_432_87)
                    + z2 * (splat(0.052_653_32) + z2 * splat(-0.011_721_2))))))
}

/// [`fast_atan2`] of two points at once (`(atan2(p.y, p.x), atan2(q.y, q.x))`), bit for bit
/// the same: the same operations in the lanes of one vector, for the two ends of a segment.
#[inline]
pub fn fast_atan2_pair(p: Vec2, q: Vec2) -> (Real, Real) {
    use core::f32::consts::{FRAC_PI_2, PI};
    use glam::Vec4;
    let c = Vec4::splat;
    // (The upper lanes repeat the lower ones, so that no lane divides 0 by 0 needlessly.)
    let y = Vec4::new(p.y, q.y, p.y, q.y);
    let x = Vec4::new(p.x, q.x, p.x, q.x);
    let (ax, ay) = (x.abs(), y.abs());
    let (num, den) = (ax.min(ay), ax.max(ay));
    let r = atan_octant(num / den, c);
    let r = Vec4::select(ay.cmpgt(ax), c(FRAC_PI_2) - r, r);
    let r = Vec4::select(x.cmplt(Vec4::ZERO), c(PI) - r, r);
    let r = Vec4::select(y.cmplt(Vec4::ZERO), -r, r);
    let r = Vec4::select(den.cmpeq(Vec4::ZERO), Vec4::ZERO, r);
    (r.x, r.y)
}

/// `if cond { a } else { b }` by a bit mask, without a branch.
#[inline(always)]
fn select(cond: bool, a: Real, b: Real) -> Real {
    let mask = (cond as u32).wrapping_neg();
    Real::from_bits((a.to_bits() & mask) | (b.to_bits() & !mask))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_atan2_is_within_its_error_bound() {
        let mut worst = 0.0f64;
        for i in 0..20_000 {
            let a = i as f64 / 20_000.0 * std::f64::consts::TAU - std::f64::consts::PI;
            for r in [1e-3f64, 0.7, 31.0] {
                let (y, x) = ((a.sin() * r) as Real, (a.cos() * r) as Real);
                let reference = (y as f64).atan2(x as f64);
                let mut err = (fast_atan2(y, x) as f64 - reference).abs();
                if err > std::f64::consts::PI {
                    err = std::f64::consts::TAU - err; // -PI and PI are the same direction
                }
                worst = worst.max(err);
            }
        }
        assert!(worst < 1e-5, "fast_atan2 error {worst:e} rad");
        assert_eq!(fast_atan2(0.0, 0.0), 0.0);
    }

    #[test]
    fn branch_free_atan2_equals_the_branching_one_bit_for_bit() {
        // The earlier form of `fast_atan2`, with branches: the masks must not change a bit.
        fn branching(y: Real, x: Real) -> Real {
            use core::f32::consts::{FRAC_PI_2, PI};
            let (ax, ay) = (x.abs(), y.abs());
            let (num, den) = if ay > ax { (ax, ay) } else { (ay, ax) };
            if den == 0.0 {
                return 0.0;
            }
            let z = num / den;
            let z2 = z * z;
            let mut r = z
                * (0.999_977_26
                    + z2 * (-0.332_623_47
                        + z2 * (0.193_543_46
                            + z2 * (-0.116_432_87 + z2 * (0.052_653_32 + z2 * -0.011_721_2)))));
            if ay > ax {
                r = FRAC_PI_2 - r;
            }
            if x < 0.0 {
                r = PI - r;
            }
            if y < 0.0 { -r } else { r }
        }
        let mut rng = crate::rng::RngStream::from_seed(11);
        let mut values: Vec<Real> = vec![0.0, -0.0, 1.0, -1.0, 1e-30, -1e-30, 30.0, -30.0];
        values.extend((0..400).map(|_| rng.uniform_range(-40.0, 40.0) as Real));
        for &y in &values {
            for &x in &values {
                assert_eq!(
                    fast_atan2(y, x).to_bits(),
                    branching(y, x).to_bits(),
                    "atan2({y}, {x})"
                );
            }
        }
        // The two-lane form, with every pair of points of a grid.
        let points: Vec<Vec2> = values
            .iter()
            .step_by(7)
            .flat_map(|&y| values.iter().step_by(5).map(move |&x| Vec2::new(x, y)))
            .collect();
        for (i, &p) in points.iter().enumerate() {
            let q = points[(i * 7919 + 13) % points.len()];
            let (a, b) = fast_atan2_pair(p, q);
            assert_eq!(a.to_bits(), fast_atan2(p.y, p.x).to_bits(), "atan2 of {p}");
            assert_eq!(b.to_bits(), fast_atan2(q.y, q.x).to_bits(), "atan2 of {q}");
        }
    }
}
