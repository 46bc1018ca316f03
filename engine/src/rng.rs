//! Deterministic random streams: one per (scene seed, robot index, purpose), independent of thread
//! count and of the order in which robots are processed.
//!
//! xoshiro256++ seeded through splitmix64; about 40 lines instead of a dependency whose stream
//! could change between versions and silently change every recorded run.

use bevy_ecs::component::Component;

/// What a stream is used for; each purpose of each robot gets its own independent stream.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u64)]
pub enum StreamPurpose {
    /// LiDAR range noise.
    Lidar = 1,
    /// Odometry drift.
    Odometry = 2,
    /// Start placement and other scene-level draws.
    Placement = 3,
    /// Exploration tie-breaking and recovery.
    Behaviour = 4,
}

/// A deterministic pseudo-random stream (xoshiro256++).
#[derive(Component, Clone, Debug, PartialEq, Eq)]
pub struct RngStream {
    state: [u64; 4],
    spare_normal: Option<u64>,
}

fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl RngStream {
    /// A stream from a raw 64-bit seed.
    pub fn from_seed(seed: u64) -> Self {
        let mut sm = seed;
        let state = [
            splitmix64(&mut sm),
            splitmix64(&mut sm),
            splitmix64(&mut sm),
            splitmix64(&mut sm),
        ];
        Self {
            state,
            spare_normal: None,
        }
    }

    /// The stream for one purpose of one robot of a scene run with `scene_seed`.
    pub fn for_robot(scene_seed: u64, robot_index: u32, purpose: StreamPurpose) -> Self {
        let mut sm = scene_seed ^ 0x5DEE_CE66_D1CE_4E5B;
        let a = splitmix64(&mut sm);
        let mut sm2 = a ^ ((robot_index as u64) << 8) ^ (purpose as u64);
        Self::from_seed(splitmix64(&mut sm2))
    }

    /// The next 64 random bits.
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        let s = &mut self.state;
        let result = s[0].wrapping_add(s[3]).rotate_left(23).wrapping_add(s[0]);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        result
    }

    /// Uniform in `[0, 1)`.
    #[inline]
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in `[lo, hi)`.
    #[inline]
    pub fn uniform_range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// A standard normal sample (Box-Muller, the spare sample is kept for the next call).
    pub fn normal(&mut self) -> f64 {
        if let Some(bits) = self.spare_normal.take() {
            return f64::from_bits(bits);
        }
        let u1 = 1.0 - self.uniform(); // (0, 1]
        let u2 = self.uniform();
        let radius = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (core::f64::consts::TAU * u2).sin_cos();
        self.spare_normal = Some((radius * s).to_bits());
        radius * c
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let mut a = RngStream::for_robot(7, 0, StreamPurpose::Lidar);
        let mut b = RngStream::for_robot(7, 0, StreamPurpose::Lidar);
        let mut c = RngStream::for_robot(7, 1, StreamPurpose::Lidar);
        let mut d = RngStream::for_robot(7, 0, StreamPurpose::Odometry);
        let xa: Vec<u64> = (0..8).map(|_| a.next_u64()).collect();
        let xb: Vec<u64> = (0..8).map(|_| b.next_u64()).collect();
        let xc: Vec<u64> = (0..8).map(|_| c.next_u64()).collect();
        let xd: Vec<u64> = (0..8).map(|_| d.next_u64()).collect();
        assert_eq!(xa, xb, "same seed, same stream");
        assert_ne!(xa, xc, "robots get distinct streams");
        assert_ne!(xa, xd, "purposes get distinct streams");
    }

    #[test]
    fn normal_has_unit_variance() {
        let mut r = RngStream::from_seed(1);
        let n = 200_000;
        let samples: Vec<f64> = (0..n).map(|_| r.normal()).collect();
        let mean = samples.iter().sum::<f64>() / n as f64;
        let var = samples.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(mean.abs() < 0.01, "mean {mean}");
        assert!((var - 1.0).abs() < 0.02, "variance {var}");
    }
}
