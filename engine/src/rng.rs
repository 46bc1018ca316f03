//! Deterministic random streams: one per (scene seed, robot index, purpose), independent of thread
//! count and of the order in which robots are processed.
//!
//! xoshiro256++ seeded through splitmix64; about 40 lines instead of a dependency whose stream
//! could change between versions and silently change every recorded run.

use bevy_ecs::component::Component;
use std::sync::LazyLock;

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
}

/// One step of xoshiro256++ on `s`: the next 64 random bits.
#[inline(always)]
fn xoshiro_next(s: &mut [u64; 4]) -> u64 {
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

/// One ziggurat trial from 32 bits for [`RngStream::fill_normals_f32`]: the rectangle test in
/// `f32`, the rest in [`RngStream::normal_f32_slow`] (on a stream made from `state`, which
/// gets the stream's state back).
#[inline(always)]
fn normal_f32_from(state: &mut [u64; 4], bits: u32, zig: &Ziggurat) -> f32 {
    let layer = (bits & 0xff) as usize;
    // The other 24 bits as a uniform u = i / 2^23 in [-1, 1): i is exact in f32, and so is the
    // layer's x / 2^23, so that i * (x / 2^23) rounds the same product as u * x.
    let i = ((bits >> 8) as i32 - (1 << 23)) as f32;
    let x = i * zig.x32_scaled[layer];
    if x.abs() < zig.x32[layer + 1] {
        return x; // Inside the layer's rectangle that lies wholly under the curve.
    }
    let (x, next) = normal_f32_slow_from(*state, layer, i * (1.0 / (1u32 << 23) as f32), zig);
    *state = next;
    x
}

/// [`RngStream::normal_f32_slow`] on a stream in state `state`: the sample and the new state
/// (by value, so that the caller's state need not live in memory).
#[cold]
#[inline(never)]
fn normal_f32_slow_from(state: [u64; 4], layer: usize, u: f32, zig: &Ziggurat) -> (f32, [u64; 4]) {
    let mut rng = RngStream { state };
    let x = rng.normal_f32_slow(layer, u, zig);
    (x, rng.state)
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
        Self { state }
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
        xoshiro_next(&mut self.state)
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

    /// Uniform in `(0, 1]`.
    #[inline]
    fn uniform_open_low(&mut self) -> f64 {
        1.0 - self.uniform()
    }

    /// A standard normal sample, exact, by Marsaglia and Tsang's ziggurat with 256 layers (as
    /// `rand_distr` does it): one 64-bit draw and a table look-up for about 99% of the samples,
    /// no logarithm or sine.
    #[inline]
    pub fn normal(&mut self) -> f64 {
        self.normal_from(&ZIGGURAT)
    }

    /// Fills `out` with standard normal samples in `f32`, two from each 64-bit draw: the same
    /// 256-layer ziggurat on 32 bits each (8 for the layer, 24 for the position in it), so
    /// about 99% of the samples cost half a draw, a table look-up and a compare. The rare
    /// wedge and tail samples take the exact `f64` path; the distribution is exact up to `f32`
    /// rounding. For hot loops such as a scan's range noise.
    pub fn fill_normals_f32(&mut self, out: &mut [f32]) {
        let zig: &Ziggurat = &ZIGGURAT;
        // The state as a local that stays in registers through the loop (the slow path gets
        // it by value and gives it back), written back at the end.
        let mut state = self.state;
        let mut pairs = out.chunks_exact_mut(2);
        for pair in &mut pairs {
            let bits = xoshiro_next(&mut state);
            pair[0] = normal_f32_from(&mut state, bits as u32, zig);
            pair[1] = normal_f32_from(&mut state, (bits >> 32) as u32, zig);
        }
        if let [last] = pairs.into_remainder() {
            let bits = xoshiro_next(&mut state);
            *last = normal_f32_from(&mut state, bits as u32, zig);
        }
        self.state = state;
    }

    /// The rest of a trial outside the rectangles: the tail for the base layer, else the
    /// wedge test; a rejected trial starts over (with the `f64` sampler: any exact one will do,
    /// since a rejection sampler's accepted samples do not depend on earlier trials).
    #[inline(always)]
    fn normal_f32_slow(&mut self, layer: usize, u: f32, zig: &Ziggurat) -> f32 {
        if layer == 0 {
            return self.normal_tail(u < 0.0) as f32;
        }
        let x = f64::from(u) * zig.x[layer];
        let y = zig.f[layer + 1] + (zig.f[layer] - zig.f[layer + 1]) * self.uniform();
        if y < (-0.5 * x * x).exp() {
            x as f32
        } else {
            self.normal_from(zig) as f32
        }
    }

    #[inline]
    fn normal_from(&mut self, zig: &Ziggurat) -> f64 {
        loop {
            let bits = self.next_u64();
            let layer = (bits & 0xff) as usize;
            // 52 bits (independent of the layer's 8) as a uniform in [0, 1), then (-1, 1).
            let f = (bits >> 12) as f64 * (1.0 / (1u64 << 52) as f64);
            let u = 2.0 * f - 1.0;
            let x = u * zig.x[layer];
            if x.abs() < zig.x[layer + 1] {
                return x; // Inside the layer's rectangle that lies wholly under the curve.
            }
            if layer == 0 {
                return self.normal_tail(u < 0.0);
            }
            let y = zig.f[layer + 1] + (zig.f[layer] - zig.f[layer + 1]) * self.uniform();
            if y < (-0.5 * x * x).exp() {
                return x;
            }
        }
    }

    /// A sample of the normal tail beyond `ZIGGURAT_R` (Marsaglia's method), negated when
    /// `negative`.
    #[cold]
    fn normal_tail(&mut self, negative: bool) -> f64 {
        loop {
            let x = self.uniform_open_low().ln() / ZIGGURAT_R;
            let y = self.uniform_open_low().ln();
            if -2.0 * y >= x * x {
                return if negative {
                    x - ZIGGURAT_R
                } else {
                    ZIGGURAT_R - x
                };
            }
        }
    }
}

/// Where the ziggurat's base layer meets the tail (256 layers).
const ZIGGURAT_R: f64 = 3.654_152_885_361_009;

/// The area of each ziggurat layer under `exp(-x^2 / 2)` (256 layers).
const ZIGGURAT_V: f64 = 0.004_928_673_233_99;

/// Layer edges `x[i]` (decreasing, `x[0]` the base layer's equivalent width, `x[1] = R`,
/// `x[256] = 0`) and `f[i] = exp(-x[i]^2 / 2)`.
struct Ziggurat {
    x: [f64; 257],
    f: [f64; 257],
    /// `x` rounded to `f32`, for [`RngStream::fill_normals_f32`].
    x32: [f32; 257],
    /// `x32 / 2^23` (exact: a power of two), which takes a 24-bit integer to `u * x32`.
    x32_scaled: [f32; 257],
}

/// The tables, built once from the layer recurrence (the same on every thread).
static ZIGGURAT: LazyLock<Ziggurat> = LazyLock::new(|| {
    let pdf = |x: f64| (-0.5 * x * x).exp();
    let mut x = [0.0; 257];
    x[0] = ZIGGURAT_V / pdf(ZIGGURAT_R);
    x[1] = ZIGGURAT_R;
    for i in 2..256 {
        x[i] = (-2.0 * (ZIGGURAT_V / x[i - 1] + pdf(x[i - 1])).ln()).sqrt();
    }
    x[256] = 0.0;
    let f = x.map(pdf);
    let x32 = x.map(|x| x as f32);
    let x32_scaled = x32.map(|x| x * (1.0 / (1u32 << 23) as f32));
    Ziggurat {
        x,
        f,
        x32,
        x32_scaled,
    }
});

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scaled_layers_give_the_products_of_the_uniform_bit_for_bit() {
        // The fast path's i * (x / 2^23) against u * x with u = b / 2^23 - 1 as a float, for
        // every layer: all 2^24 positions in four layers, a spread of positions in the rest.
        let zig: &Ziggurat = &ZIGGURAT;
        let check = |layer: usize, b: u32| {
            let u = b as f32 * (2.0 / (1u32 << 24) as f32) - 1.0;
            let i = (b as i32 - (1 << 23)) as f32;
            assert_eq!(
                (u * zig.x32[layer]).to_bits(),
                (i * zig.x32_scaled[layer]).to_bits(),
                "layer {layer}, position {b}"
            );
            assert_eq!(u.to_bits(), (i * (1.0 / (1u32 << 23) as f32)).to_bits());
        };
        for layer in [0, 1, 128, 255] {
            (0..1u32 << 24).for_each(|b| check(layer, b));
        }
        for layer in 0..256 {
            (0..1u32 << 24).step_by(4099).for_each(|b| check(layer, b));
            check(layer, (1 << 24) - 1);
        }
    }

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

    /// Checks the mean, variance, the CDF at a few points and the tail beyond the base layer.
    fn assert_standard_normal(samples: &[f64]) {
        let n = samples.len() as f64;
        let mean = samples.iter().sum::<f64>() / n;
        let var = samples.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
        assert!(mean.abs() < 0.01, "mean {mean}");
        assert!((var - 1.0).abs() < 0.02, "variance {var}");
        // The shape, not just two moments: the fraction below a few points of the CDF, and the
        // tail beyond the ziggurat's base layer.
        for (z, cdf) in [
            (-3.0, 0.001_35),
            (-1.5, 0.066_81),
            (-0.5, 0.308_54),
            (0.0, 0.5),
            (1.0, 0.841_34),
            (2.0, 0.977_25),
            (2.8, 0.997_44),
        ] {
            let below = samples.iter().filter(|x| **x < z).count() as f64 / n;
            assert!(
                (below - cdf).abs() < 4.0 * (cdf * (1.0 - cdf) / n).sqrt() + 1e-4,
                "P(x < {z}) = {below}, expected {cdf}"
            );
        }
        let tail = samples.iter().filter(|x| x.abs() > ZIGGURAT_R).count() as f64 / n;
        assert!((tail - 2.58e-4).abs() < 1.5e-4, "tail beyond R: {tail}");
    }

    #[test]
    fn normal_has_unit_variance() {
        let mut r = RngStream::from_seed(1);
        let samples: Vec<f64> = (0..200_000).map(|_| r.normal()).collect();
        assert_standard_normal(&samples);
    }

    #[test]
    fn f32_normals_are_standard_normal() {
        let mut r = RngStream::from_seed(2);
        // An odd length, so that the last sample comes from a draw of its own.
        let mut out = vec![0.0f32; 200_001];
        r.fill_normals_f32(&mut out);
        let samples: Vec<f64> = out.iter().map(|&x| f64::from(x)).collect();
        assert_standard_normal(&samples);
        // Consecutive samples, the two halves of one draw among them, are uncorrelated.
        let lag1 = samples.windows(2).map(|w| w[0] * w[1]).sum::<f64>() / samples.len() as f64;
        assert!(lag1.abs() < 0.01, "lag-1 correlation {lag1}");
    }

    #[test]
    fn f32_normals_are_reproducible_in_any_batching() {
        let mut a = RngStream::from_seed(9);
        let mut b = a.clone();
        let mut whole = vec![0.0f32; 1000];
        a.fill_normals_f32(&mut whole);
        let mut parts = vec![0.0f32; 1000];
        let (first, second) = parts.split_at_mut(400);
        b.fill_normals_f32(first);
        b.fill_normals_f32(second);
        assert_eq!(
            whole, parts,
            "pairs come from one draw, so even batches agree"
        );
        assert_eq!(a, b, "both streams advanced alike");
    }

    #[test]
    fn ziggurat_layers_close_at_zero() {
        let zig = &*ZIGGURAT;
        // The recurrence ends near 0 at layer 255 when R and V belong together.
        let top_area = zig.x[255] * (1.0 - zig.f[255]);
        assert!(
            (top_area - ZIGGURAT_V).abs() < 1e-6 * ZIGGURAT_V + 1e-9,
            "top layer area {top_area} vs {ZIGGURAT_V}"
        );
        assert!(zig.x.windows(2).all(|w| w[0] > w[1]), "edges decrease");
    }
}
