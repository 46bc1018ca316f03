//! The angular sweep behind the ray casting: what a scan can hit ([`Occluders`]), the sensor
//! frame and its culling, the 1D depth buffer with its per-block bounds, and [`sweep_scan`],
//! which visits the wall index and the boxes nearest first and culls what is hidden.

use super::atan::{fast_atan2, fast_atan2_pair};
use super::geometry::{BIN_M, BoxSet, DISC_PAD_M, Segment, StaticWorld, square_distance2};
use super::raycast::{BeamPattern, ScanHint, ScanScratch, ScanStats};
use crate::math::{Pose2, Real, Vec2, ceil_i32, floor_i32};

/// Beams per block of the coarse depth bound used to cull hidden segments.
const BLOCK_BEAMS: usize = 32;

/// Angular margin around a segment's ends, radians: beams this close to an end (or beyond it)
/// get the exact ray-segment test, the beams strictly between get the fast one (range only).
/// It covers the error of [`fast_atan2`] (below 1e-5 rad) and the f32 rounding of angles up to
/// a full turn (about 5e-7 rad) with a wide safety factor.
pub(super) const END_MARGIN_RAD: Real = 1e-4;

/// Relative slack of the culling tests: a segment (or the rest of the scan) is culled only when
/// the depth buffer is closer than its nearest point by more than float rounding could blur.
const CULL_SLACK: Real = 1e-5;

/// Distance buckets of the nearest-first order (a counting sort, not a full sort).
const DIST_BUCKETS: usize = 16;

/// The kind of an [`Item`], in the top two bits of its id: a bin of walls (0), a block of
/// bins, a box, or a cell of boxes.
const BLOCK_KIND: u32 = 1 << 30;
const BOX_KIND: u32 = 2 << 30;
const CELL_KIND: u32 = 3 << 30;
const KIND_BITS: u32 = 3 << 30;

/// Ranges up to this take the walls near the sensor one by one instead of culling bins of
/// them, metres.
pub(super) const DIRECT_RANGE_M: Real = 10.0;

/// What a scan can hit: the static walls and a set of boxes (other robots), less the box of
/// the sensor's own robot.
#[derive(Clone, Copy, Debug)]
pub struct Occluders<'a> {
    /// The walls.
    pub walls: &'a StaticWorld,
    /// The boxes.
    pub boxes: &'a BoxSet,
    /// The index of a box to leave out (the sensor's own robot).
    pub skip_box: Option<usize>,
}

impl<'a> Occluders<'a> {
    /// The walls alone.
    pub fn walls(walls: &'a StaticWorld) -> Self {
        static NO_BOXES: std::sync::LazyLock<BoxSet> = std::sync::LazyLock::new(BoxSet::default);
        Self {
            walls,
            boxes: &NO_BOXES,
            skip_box: None,
        }
    }
}

/// Something to visit in distance order: a bin of the wall index, or a box.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct Item {
    /// A lower bound of the distance from the sensor to anything the item holds, metres.
    dist_m: Real,
    /// The index of the bin, block, box or cell, with its kind in the top two bits.
    id: u32,
    /// The centre of the bin, block, box or cell, world frame.
    center: Vec2,
}

/// A segment in range of the sensor, in the sensor frame.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct Candidate {
    /// Distance from the sensor to the closest point of the segment, metres.
    dist_m: Real,
    /// First end point, sensor frame.
    pub(super) ra: Vec2,
    /// Second end point, sensor frame.
    pub(super) rb: Vec2,
    /// `ra x rb`: its sign tells which way the segment turns around the sensor.
    cross_ab: Real,
    /// The wall segment's index, or the box's tagged with `BOX_KIND`.
    id: u32,
}

/// How far past half a turn a pattern may span and still have segments behind it culled.
const BEHIND_SLACK_RAD: Real = 1e-5;

/// The sensor pose and range, and the segment-level culling that needs no depth buffer.
pub(super) struct SensorFrame {
    pub(super) origin: Vec2,
    sin: Real,
    cos: Real,
    range2: Real,
    /// For a pattern of at most half a turn, the direction behind the sensor: segments wholly
    /// behind the line through the sensor across the middle beam are seen by no beam.
    behind: Option<Vec2>,
}

impl SensorFrame {
    pub(super) fn new(world_from_sensor: &Pose2, pattern: &BeamPattern, range_max_m: Real) -> Self {
        let (sin, cos) = world_from_sensor.theta.sin_cos();
        let pattern_span_rad =
            pattern.angle_increment_rad * pattern.len().saturating_sub(1) as Real;
        // (A pattern of exactly half a turn spans a little more in f32, by rounding; its end
        // beams are then BEHIND_SLACK_RAD / 2 at most behind that line, well inside the 1e-4
        // rad margin of `candidate`'s test.)
        let behind = (pattern.angle_increment_rad >= 0.0
            && pattern_span_rad <= core::f32::consts::PI + BEHIND_SLACK_RAD)
            .then(|| {
                let middle_rad = pattern.angle_min_rad + 0.5 * pattern_span_rad;
                -Vec2::new(middle_rad.cos(), middle_rad.sin())
            });
        Self {
            origin: world_from_sensor.translation(),
            sin,
            cos,
            range2: range_max_m * range_max_m,
            behind,
        }
    }

    #[inline]
    fn to_sensor(&self, p: Vec2) -> Vec2 {
        let d = p - self.origin;
        Vec2::new(
            self.cos * d.x + self.sin * d.y,
            self.cos * d.y - self.sin * d.x,
        )
    }

    /// True when the disc of radius `radius_m` around `center` (world frame) lies wholly
    /// behind a pattern of at most half a turn, with the margin of [`SensorFrame::candidate`]'s
    /// test for every point of it: no beam meets anything in it.
    #[inline]
    fn disc_behind(&self, center: Vec2, radius_m: Real) -> bool {
        let Some(back) = self.behind else {
            return false;
        };
        // Each point q of the disc has q.back >= p.back - r and |q|_1 <= |p|_1 + sqrt(2) r.
        let p = self.to_sensor(center);
        p.dot(back) - radius_m > 1e-4 * (p.x.abs() + p.y.abs() + 1.5 * radius_m)
    }

    /// The segment in the sensor frame, unless it is behind the sensor, out of range or seen
    /// edge-on.
    #[inline]
    pub(super) fn candidate(&self, s: &Segment, id: u32) -> Option<Candidate> {
        let ra = self.to_sensor(s.a);
        let rb = self.to_sensor(s.b);
        // (With 1e-4 rad of margin for the rounding of the beam directions.)
        let is_behind = |p: Vec2, back: Vec2| p.dot(back) > 1e-4 * (p.x.abs() + p.y.abs());
        if let Some(back) = self.behind
            && is_behind(ra, back)
            && is_behind(rb, back)
        {
            return None;
        }
        let e = rb - ra;
        let len2 = e.length_squared();
        let t = if len2 > 0.0 {
            (-ra.dot(e) / len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let dist2 = (ra + e * t).length_squared();
        if dist2 > self.range2 {
            return None; // Range culling: the whole segment is out of range.
        }
        let cross_ab = ra.perp_dot(rb);
        if cross_ab.abs() < 1e-12 {
            return None; // The segment points at the sensor: it is seen edge-on.
        }
        Some(Candidate {
            dist_m: dist2.sqrt(),
            ra,
            rb,
            cross_ab,
            id,
        })
    }
}

/// The edges of a box that face `origin` (seen from outside a rectangle, its far edges are
/// always hidden by its near ones).
pub(super) fn facing_edges(edges: &[Segment; 4], origin: Vec2) -> impl Iterator<Item = &Segment> {
    // The rectangle's edges run counter-clockwise: an edge faces the sensor when the sensor
    // lies on its right (outer) side.
    edges
        .iter()
        .filter(move |s| (s.a - origin).perp_dot(s.b - origin) < 0.0)
}

/// Up to three runs of beams (a span may cross the seam of a full-circle pattern), each as
/// (exact from, fast from, fast to, exact to).
type Runs = ([(usize, usize, usize, usize); 3], usize);

/// The largest of `depths` (0 when empty), in two four-lane vectors: a single running maximum
/// is a chain of dependent steps, and the compiler does not vectorise it by itself. Depths are
/// never NaN, so the order of the comparisons does not change the result.
#[inline]
fn max_depth(depths: &[Real]) -> Real {
    use glam::Vec4;
    let (mut lo, mut hi) = (Vec4::ZERO, Vec4::ZERO);
    let mut chunks = depths.chunks_exact(8);
    for chunk in &mut chunks {
        lo = lo.max(Vec4::from_slice(&chunk[..4]));
        hi = hi.max(Vec4::from_slice(&chunk[4..]));
    }
    let m = lo.max(hi).max_element();
    chunks
        .remainder()
        .iter()
        .fold(m, |m, &d| if d > m { d } else { m })
}

/// The depth buffer of one scan with its per-block bounds, and the beam geometry.
struct DepthBuffer<'a> {
    dirs: &'a [Vec2],
    dir_x: &'a [Real],
    dir_y: &'a [Real],
    depth: &'a mut [Real],
    block_max: &'a mut [Real],
    block_dirty: &'a mut [bool],
    /// The first beam's angle, wrapped into [-PI, PI].
    base_rad: Real,
    inv_inc: Real,
    last: i32,
    last_beam_rad: Real,
}

impl DepthBuffer<'_> {
    /// The largest depth of block `b` of beams, recomputed if the block changed since.
    #[inline]
    fn block_bound(&mut self, b: usize) -> Real {
        if self.block_dirty[b] {
            let beams = &self.depth[b * BLOCK_BEAMS..((b + 1) * BLOCK_BEAMS).min(self.depth.len())];
            self.block_max[b] = max_depth(beams);
            self.block_dirty[b] = false;
        }
        self.block_max[b]
    }

    /// True when some beam is deeper than `dist_m`. A block's bound only falls as the scan
    /// goes on, so a stale one that is not deeper needs no update; the search stops at the
    /// first block that is.
    fn any_beam_deeper(&mut self, dist_m: Real) -> bool {
        (0..self.block_max.len())
            .any(|b| self.block_max[b] > dist_m && self.block_bound(b) > dist_m)
    }

    /// `from_rad` (in `[-2 TAU, 2 TAU)`) from the first beam, wrapped into `[0, TAU)`.
    #[inline(always)]
    fn wrap_start(&self, from_rad: Real) -> Real {
        use core::f32::consts::TAU;
        let mut start_rad = from_rad - self.base_rad;
        if start_rad < 0.0 {
            start_rad += TAU;
        }
        if start_rad < 0.0 {
            start_rad += TAU;
        }
        if start_rad >= TAU {
            start_rad -= TAU;
        }
        start_rad
    }

    /// The beams within the angles `start_rad ..= start_rad + span_rad` from the first beam
    /// (`start_rad` from [`DepthBuffer::wrap_start`], `span_rad` in `[0, PI)`), widened by
    /// [`END_MARGIN_RAD`]; `main` is `widened_beams(start_rad, span_rad)`.
    #[inline(always)]
    fn runs(&self, start_rad: Real, span_rad: Real, main: Option<(i32, i32)>) -> Runs {
        use core::f32::consts::TAU;
        let mut runs = [(0usize, 0usize, 0usize, 0usize); 3];
        let mut run_count = 0;
        for shift in [-TAU, 0.0, TAU] {
            if !self.copy_may_meet_beams(start_rad, span_rad, shift) {
                continue;
            }
            let lo = start_rad + shift;
            let hi = lo + span_rad;
            let beams = if shift == 0.0 {
                main
            } else {
                self.widened_beams(lo, span_rad)
            };
            let Some((i0, i1)) = beams else {
                continue;
            };
            let j0 = ceil_i32((lo + END_MARGIN_RAD) * self.inv_inc).max(i0);
            let j1 = floor_i32((hi - END_MARGIN_RAD) * self.inv_inc).min(i1);
            let (j0, j1) = if j0 <= j1 {
                (j0, j1 + 1)
            } else {
                (i1 + 1, i1 + 1)
            };
            runs[run_count] = (i0 as usize, j0 as usize, j1 as usize, i1 as usize + 1);
            run_count += 1;
        }
        (runs, run_count)
    }

    /// True when a block of the beams within the angles `from_rad ..= from_rad + span_rad`
    /// (widened by [`END_MARGIN_RAD`], and with the copies of the span a turn away, exactly as
    /// [`DepthBuffer::runs`] takes them) holds a beam deeper than `dist_m` (less the culling
    /// slack). The occlusion test, by block indices alone: most of what it is asked about is
    /// culled, and needs no beam runs.
    #[inline(always)]
    fn span_deeper(&mut self, from_rad: Real, span_rad: Real, dist_m: Real) -> bool {
        let start_rad = self.wrap_start(from_rad);
        let main = self.widened_beams(start_rad, span_rad);
        self.wrapped_span_deeper(start_rad, span_rad, main, dist_m)
    }

    /// [`DepthBuffer::span_deeper`] from `start_rad` already wrapped by
    /// [`DepthBuffer::wrap_start`], with its `main = widened_beams(start_rad, span_rad)`.
    #[inline(always)]
    fn wrapped_span_deeper(
        &mut self,
        start_rad: Real,
        span_rad: Real,
        main: Option<(i32, i32)>,
        dist_m: Real,
    ) -> bool {
        use core::f32::consts::TAU;
        let cull_below_m = dist_m * (1.0 - CULL_SLACK);
        // The span itself first: the copies a turn away rarely meet any beam.
        self.beams_deeper(main, cull_below_m)
            || (self.copy_may_meet_beams(start_rad, span_rad, -TAU)
                && self.blocks_deeper(start_rad - TAU, span_rad, cull_below_m))
            || (self.copy_may_meet_beams(start_rad, span_rad, TAU)
                && self.blocks_deeper(start_rad + TAU, span_rad, cull_below_m))
    }

    /// False for a copy of the span `shift` (`-TAU`, 0 or `TAU`) away that surely meets no
    /// beam: the copies a turn away only matter for spans across the seam of a (nearly)
    /// full-circle pattern. `start_rad` is from the first beam, in `[0, TAU)`.
    #[inline(always)]
    fn copy_may_meet_beams(&self, start_rad: Real, span_rad: Real, shift: Real) -> bool {
        use core::f32::consts::TAU;
        !((shift < 0.0 && start_rad + span_rad + END_MARGIN_RAD < TAU)
            || (shift > 0.0 && start_rad + TAU - END_MARGIN_RAD > self.last_beam_rad))
    }

    /// The first and last beam within `lo_rad ..= lo_rad + span_rad` from the first beam,
    /// widened by [`END_MARGIN_RAD`] (beams more than the margin outside cannot meet it);
    /// `None` when there is none.
    #[inline(always)]
    fn widened_beams(&self, lo_rad: Real, span_rad: Real) -> Option<(i32, i32)> {
        let i0 = ceil_i32((lo_rad - END_MARGIN_RAD) * self.inv_inc).max(0);
        let i1 = floor_i32((lo_rad + span_rad + END_MARGIN_RAD) * self.inv_inc).min(self.last);
        (i0 <= i1).then_some((i0, i1))
    }

    /// True when a block of the beams within `lo_rad ..= lo_rad + span_rad` from the first
    /// beam (widened by [`END_MARGIN_RAD`]) holds a beam deeper than `cull_below_m`.
    #[inline(always)]
    fn blocks_deeper(&mut self, lo_rad: Real, span_rad: Real, cull_below_m: Real) -> bool {
        let beams = self.widened_beams(lo_rad, span_rad);
        self.beams_deeper(beams, cull_below_m)
    }

    /// True when a block of the beams `i0 ..= i1` holds a beam deeper than `cull_below_m`.
    #[inline(always)]
    fn beams_deeper(&mut self, beams: Option<(i32, i32)>, cull_below_m: Real) -> bool {
        let Some((i0, i1)) = beams else {
            return false;
        };
        for b in i0 as usize / BLOCK_BEAMS..=i1 as usize / BLOCK_BEAMS {
            if self.block_bound(b) > cull_below_m {
                return true;
            }
        }
        false
    }

    /// True when a beam could still reach something in the disc of radius `radius_m` around
    /// `center` (sensor frame) at `dist_m` or beyond: false only when every beam through the
    /// disc is already closer.
    #[inline(always)]
    fn disc_visible(&mut self, center: Vec2, radius_m: Real, dist_m: Real) -> bool {
        let d2 = center.length_squared();
        let r2 = radius_m * radius_m;
        if d2 <= r2 * 1.001 {
            return true; // The sensor is (nearly) inside.
        }
        // The disc subtends +-asin(r / d) <= +-tan(asin(r / d)).
        let half_rad = radius_m / (d2 - r2).sqrt();
        if half_rad.is_nan() || half_rad >= 1.5 {
            return true;
        }
        self.span_deeper(
            fast_atan2(center.y, center.x) - half_rad,
            2.0 * half_rad,
            dist_m,
        )
    }

    /// Lowers the depth of every beam that meets the candidate segment closer; false when the
    /// segment was culled.
    #[inline(always)]
    fn sweep(&mut self, c: &Candidate) -> bool {
        let (mut ang_a, mut ang_b) = fast_atan2_pair(c.ra, c.rb);
        if c.cross_ab < 0.0 {
            core::mem::swap(&mut ang_a, &mut ang_b);
        }
        // Now the segment spans counter-clockwise from ang_a to ang_b (less than half a turn).
        let mut span_rad = ang_b - ang_a;
        if span_rad < 0.0 {
            span_rad += core::f32::consts::TAU;
        }
        // Occlusion culling: skip when every beam of the span is already closer.
        let start_rad = self.wrap_start(ang_a);
        let main = self.widened_beams(start_rad, span_rad);
        if !self.wrapped_span_deeper(start_rad, span_rad, main, c.dist_m) {
            return false;
        }
        let runs = self.runs(start_rad, span_rad, main);
        let e = c.rb - c.ra;
        let num = c.ra.perp_dot(e);
        for &(i0, j0, j1, i1) in &runs.0[..runs.1] {
            for i in (i0..j0).chain(j1..i1) {
                exact_hit(c.ra, e, self.dirs[i], &mut self.depth[i]);
            }
            // Strictly inside the span: every beam meets the segment, only the range decides
            // (a loop the compiler vectorises).
            // (Directions by component, so that the loop loads whole lanes; the same
            // arithmetic as `d.perp_dot(e)`.)
            let beams = self.dir_x[j0..j1]
                .iter()
                .zip(&self.dir_y[j0..j1])
                .zip(&mut self.depth[j0..j1]);
            for ((dx, dy), r) in beams {
                let t = num / (dx * e.y - dy * e.x);
                // (`t` if it is ahead and closer, else the depth as it was, written as a
                // minimum so that every depth is stored: the select `if t < *r { t } else {
                // *r }` becomes a masked store with AVX2, which is slow on AMD CPUs. The same
                // result, NaN included: a NaN `t` is not ahead.)
                let ahead = if t > 0.0 { t } else { Real::INFINITY };
                *r = r.min(ahead);
            }
            // (A loop over the few blocks, not a `fill`, which may call memset.)
            for b in i0 / BLOCK_BEAMS..=(i1 - 1) / BLOCK_BEAMS {
                self.block_dirty[b] = true;
            }
        }
        true
    }
}

/// The angular sweep of [`cast_scan`](super::cast_scan) for patterns of distinct beam directions.
///
/// On a CPU with AVX2 it runs [`sweep_scan_avx2`], the same code compiled for 8-lane vectors:
/// its beam loops do the same IEEE operations (no fused multiply-add) in the same order per
/// beam, so the ranges are bit for bit those of the portable build, on any machine.
pub(super) fn sweep_scan(
    occluders: Occluders<'_>,
    frame: &SensorFrame,
    pattern: &BeamPattern,
    range_max_m: Real,
    scratch: &mut ScanScratch,
    hint: Option<&mut ScanHint>,
    ranges_m: &mut [Real],
) {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2, checked just above. (The one unsafe block of the engine:
        // calling a function compiled for a CPU feature needs the caller's word for it.)
        #[allow(unsafe_code)]
        unsafe {
            sweep_scan_avx2(
                occluders,
                frame,
                pattern,
                range_max_m,
                scratch,
                hint,
                ranges_m,
            )
        };
        return;
    }
    sweep_scan_portable(
        occluders,
        frame,
        pattern,
        range_max_m,
        scratch,
        hint,
        ranges_m,
    );
}

/// [`sweep_scan_body`] compiled for the baseline CPU.
pub(super) fn sweep_scan_portable(
    occluders: Occluders<'_>,
    frame: &SensorFrame,
    pattern: &BeamPattern,
    range_max_m: Real,
    scratch: &mut ScanScratch,
    hint: Option<&mut ScanHint>,
    ranges_m: &mut [Real],
) {
    sweep_scan_body(
        occluders,
        frame,
        pattern,
        range_max_m,
        scratch,
        hint,
        ranges_m,
    );
}

/// [`sweep_scan_body`] compiled with AVX2 (8-lane beam loops); to be called only on a CPU with
/// AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
pub(super) fn sweep_scan_avx2(
    occluders: Occluders<'_>,
    frame: &SensorFrame,
    pattern: &BeamPattern,
    range_max_m: Real,
    scratch: &mut ScanScratch,
    hint: Option<&mut ScanHint>,
    ranges_m: &mut [Real],
) {
    sweep_scan_body(
        occluders,
        frame,
        pattern,
        range_max_m,
        scratch,
        hint,
        ranges_m,
    );
}

/// The sweep itself, inlined into each of its builds.
#[inline(always)]
fn sweep_scan_body(
    occluders: Occluders<'_>,
    frame: &SensorFrame,
    pattern: &BeamPattern,
    range_max_m: Real,
    scratch: &mut ScanScratch,
    hint: Option<&mut ScanHint>,
    ranges_m: &mut [Real],
) {
    let Occluders {
        walls: world,
        boxes,
        skip_box,
    } = occluders;
    let n = pattern.len();
    let origin = frame.origin;
    let bucket_m = range_max_m.max(1e-6) / DIST_BUCKETS as Real;
    let per_bucket = 1.0 / bucket_m;
    // (Distances are never negative; the clamp comes first so that the conversion is short.)
    let bucket_of =
        |dist_m: Real| (dist_m * per_bucket).min((DIST_BUCKETS - 1) as Real) as u32 as usize;
    // The work, nearest first by buckets of distance: items (blocks of bins, bins, boxes) by
    // a lower bound of their distance, and candidate segments by theirs. Work found while
    // bucket k is processed goes into bucket k at the earliest. The order never changes a
    // range, only how much is culled.
    let items = &mut scratch.items;
    items.resize_with(DIST_BUCKETS, Vec::new);
    items.iter_mut().for_each(Vec::clear);
    let pending = &mut scratch.pending;
    pending.resize_with(DIST_BUCKETS, Vec::new);
    pending.iter_mut().for_each(Vec::clear);
    // A wall listed in several bins, or swept from the hint, is taken once; so is a box.
    let (segment_count, box_count) = (world.segments().len(), boxes.boxes.len());
    if scratch.seen.len() < segment_count || scratch.box_seen.len() < box_count {
        scratch.seen.clear();
        scratch.seen.resize(segment_count, 0);
        scratch.box_seen.clear();
        scratch.box_seen.resize(box_count, 0);
        scratch.generation = 0;
    }
    scratch.generation = scratch.generation.wrapping_add(1);
    if scratch.generation == 0 {
        scratch.seen.fill(0);
        scratch.box_seen.fill(0);
        scratch.generation = 1;
    }
    let generation = scratch.generation;
    let seen = &mut scratch.seen;
    let box_seen = &mut scratch.box_seen;
    let swept = &mut scratch.swept;
    swept.clear();
    let stats = &mut scratch.stats;
    stats.scans += 1;
    let blocks = n.div_ceil(BLOCK_BEAMS);
    scratch.block_max_m.clear();
    scratch.block_max_m.resize(blocks, range_max_m.next_up());
    scratch.block_dirty.clear();
    scratch.block_dirty.resize(blocks, false);
    let inc = pattern.angle_increment_rad;
    let last = n as i32 - 1;
    let mut buffer = DepthBuffer {
        dirs: &pattern.dirs_in_sensor,
        dir_x: &pattern.dir_x,
        dir_y: &pattern.dir_y,
        depth: ranges_m,
        block_max: &mut scratch.block_max_m,
        block_dirty: &mut scratch.block_dirty,
        base_rad: (pattern.angle_min_rad + core::f32::consts::PI)
            .rem_euclid(core::f32::consts::TAU)
            - core::f32::consts::PI,
        inv_inc: 1.0 / inc,
        last,
        last_beam_rad: last as Real * inc,
    };
    // The hint first: what the previous scan swept is most likely still in view, and with it
    // in the depth buffer the rest is culled sooner. Each is taken (once), so that the index
    // does not offer it again.
    if let Some(hint) = hint.as_deref() {
        for &id in &hint.ids {
            let (kind, index) = (id & KIND_BITS, (id & !KIND_BITS) as usize);
            // (A function, not a closure: a closure is compiled on its own, without AVX2.)
            if kind == BOX_KIND
                && index < box_count
                && first_visit(&mut box_seen[index], generation)
            {
                if Some(index) != skip_box {
                    for s in facing_edges(&boxes.edges[index], origin) {
                        sweep_hinted(frame.candidate(s, id), &mut buffer, stats, swept);
                    }
                }
            } else if kind == 0
                && index < segment_count
                && first_visit(&mut seen[index], generation)
            {
                let c = frame.candidate(&world.segments[index], id);
                sweep_hinted(c, &mut buffer, stats, swept);
            }
        }
    }
    let bin_radius_m = world.bin_half_diagonal_m() + DISC_PAD_M;
    // Within a short range the walls are few enough to take one by one: culling bins would
    // cost more than it saves (and where that range covers the whole index, the walls are
    // taken straight from the list). A long range culls bins even where it covers the whole
    // index: in the 40 x 40 m office tiles a 30 m scan then tests 53 walls instead of 119.
    let direct = range_max_m <= DIRECT_RANGE_M;
    if direct && world.covers_all_bins(origin, range_max_m) {
        for (i, s) in world.segments.iter().enumerate() {
            if seen[i] != generation
                && let Some(c) = frame.candidate(s, i as u32)
            {
                stats.segments += 1;
                pending[bucket_of(c.dist_m)].push(c);
            }
        }
    } else if direct {
        // The walls of the bins within range (each once, by `seen`; those the hint took are
        // seen already).
        world.for_each_bin_near(origin, range_max_m, |bin, center| {
            // A bin wholly behind a half-turn pattern holds nothing in view there: a wall
            // through it that is in view somewhere is listed in that bin too.
            if frame.disc_behind(center, bin_radius_m) {
                return;
            }
            for &i in world.bin_segments(bin) {
                if !first_visit(&mut seen[i as usize], generation) {
                    continue;
                }
                if let Some(c) = frame.candidate(&world.segments[i as usize], i) {
                    stats.segments += 1;
                    pending[bucket_of(c.dist_m)].push(c);
                }
            }
        });
    } else {
        world.for_each_block_near(origin, range_max_m, |id, center, dist_m| {
            let dist_m = (dist_m - DISC_PAD_M).max(0.0);
            items[bucket_of(dist_m)].push(Item {
                dist_m,
                id: id | BLOCK_KIND,
                center,
            });
        });
    }
    let range_reach = range_max_m + DISC_PAD_M;
    let box_reach_m = boxes.max_reach_m + DISC_PAD_M;
    let cell_half_m = 0.5 * boxes.grid.cell_m();
    if direct {
        // Likewise the boxes in a short range, one by one; each waits for its distance as an
        // item, so that one hidden behind nearer walls or boxes is culled whole (in a crowd,
        // most are).
        boxes.for_each_near(origin, range_max_m, skip_box, |j, b| {
            let center = b.pose.translation();
            let reach_m = boxes.reach_m[j as usize] + DISC_PAD_M;
            if box_seen[j as usize] == generation || frame.disc_behind(center, reach_m) {
                return;
            }
            let dist_m = ((center - origin).length() - reach_m).max(0.0);
            items[bucket_of(dist_m)].push(Item {
                dist_m,
                id: j | BOX_KIND,
                center,
            });
        });
    } else {
        boxes
            .grid
            .for_each_cell_near(origin, range_max_m + box_reach_m, |cell, center| {
                let dist_m = square_distance2(center, cell_half_m, origin).sqrt() - box_reach_m;
                if dist_m <= range_reach {
                    let dist_m = dist_m.max(0.0);
                    items[bucket_of(dist_m)].push(Item {
                        dist_m,
                        id: cell | CELL_KIND,
                        center,
                    });
                }
            });
    }
    let block_radius_m = world.block_half_diagonal_m() + DISC_PAD_M;
    let cell_radius_m = boxes.grid.cell_m() * core::f32::consts::FRAC_1_SQRT_2 + box_reach_m;
    for k in 0..DIST_BUCKETS {
        if items[k].is_empty() && pending[k].is_empty() {
            continue;
        }
        // Early stop: every beam is already closer than anything left (every item and
        // candidate from here on is at least this far).
        if !buffer.any_beam_deeper(k as Real * bucket_m * (1.0 - CULL_SLACK)) {
            break;
        }
        loop {
            // Sweep the candidates first, so that the items are tested against them.
            if let Some(c) = pending[k].pop() {
                sweep_into(&mut buffer, &c, stats, swept);
                continue;
            }
            let Some(it) = items[k].pop() else {
                break;
            };
            stats.items += 1;
            let id = it.id & !KIND_BITS;
            let kind = it.id & KIND_BITS;
            if kind == CELL_KIND {
                // A cell of one box is not worth testing whole.
                let cell_boxes = boxes.grid.cell_items(id);
                if cell_boxes.len() <= 1
                    || buffer.disc_visible(frame.to_sensor(it.center), cell_radius_m, it.dist_m)
                {
                    stats.items_visible += 1;
                    for &j in cell_boxes {
                        let b = &boxes.boxes[j as usize];
                        let dist_m =
                            (b.pose.translation() - origin).length() - boxes.reach_m[j as usize];
                        if Some(j as usize) != skip_box
                            && box_seen[j as usize] != generation
                            && dist_m <= range_reach
                        {
                            let dist_m = (dist_m - DISC_PAD_M).max(0.0);
                            items[bucket_of(dist_m).max(k)].push(Item {
                                dist_m,
                                id: j | BOX_KIND,
                                center: b.pose.translation(),
                            });
                        }
                    }
                }
            } else if kind == BOX_KIND {
                let center = frame.to_sensor(it.center);
                let radius_m = boxes.reach_m[id as usize] + DISC_PAD_M;
                if buffer.disc_visible(center, radius_m, it.dist_m) {
                    stats.items_visible += 1;
                    for s in facing_edges(&boxes.edges[id as usize], origin) {
                        if let Some(c) = frame.candidate(s, id | BOX_KIND) {
                            stats.segments += 1;
                            let at = bucket_of(c.dist_m);
                            sweep_or_defer(c, at, k, &mut buffer, pending, stats, swept);
                        }
                    }
                }
            } else if kind == BLOCK_KIND {
                let center = frame.to_sensor(it.center);
                if buffer.disc_visible(center, block_radius_m, it.dist_m) {
                    stats.items_visible += 1;
                    world.for_each_bin_in_block(id, origin, range_max_m, |bin, center, dist_m| {
                        let dist_m = (dist_m - DISC_PAD_M).max(0.0);
                        items[bucket_of(dist_m).max(k)].push(Item {
                            dist_m,
                            id: bin,
                            center,
                        });
                    });
                }
            } else {
                // A bin of one or two walls, or one next to the sensor, is not worth testing
                // whole: its walls' own tests cost no more.
                let walls = world.bin_segments(id);
                if walls.len() <= 2
                    || it.dist_m < BIN_M
                    || buffer.disc_visible(frame.to_sensor(it.center), bin_radius_m, it.dist_m)
                {
                    stats.items_visible += 1;
                    for &s in walls {
                        if !first_visit(&mut seen[s as usize], generation) {
                            continue;
                        }
                        if let Some(c) = frame.candidate(&world.segments[s as usize], s) {
                            stats.segments += 1;
                            let at = bucket_of(c.dist_m);
                            sweep_or_defer(c, at, k, &mut buffer, pending, stats, swept);
                        }
                    }
                }
            }
        }
    }
    // What this scan swept is the next one's hint (and the old hint's buffer is reused).
    if let Some(hint) = hint {
        core::mem::swap(&mut hint.ids, swept);
    }
}

/// True the first time in a scan that the item with mark `mark` is visited (marking it so):
/// a wall listed in several bins, or taken from the hint, is taken once; so is a box.
#[inline(always)]
fn first_visit(mark: &mut u32, generation: u32) -> bool {
    let first = *mark != generation;
    *mark = generation;
    first
}

/// A candidate found while bucket `k` is processed, `at` its own bucket: one of this bucket
/// (or a nearer one) is swept at once, one farther away waits for its bucket.
#[inline(always)]
fn sweep_or_defer(
    c: Candidate,
    at: usize,
    k: usize,
    buffer: &mut DepthBuffer<'_>,
    pending: &mut [Vec<Candidate>],
    stats: &mut ScanStats,
    swept: &mut Vec<u32>,
) {
    if at > k {
        pending[at].push(c);
    } else {
        sweep_into(buffer, &c, stats, swept);
    }
}

/// Sweeps a hinted occluder's candidate, if it has one, into the depth buffer (counting it).
#[inline(always)]
fn sweep_hinted(
    c: Option<Candidate>,
    buffer: &mut DepthBuffer<'_>,
    stats: &mut ScanStats,
    swept: &mut Vec<u32>,
) {
    if let Some(c) = c {
        stats.segments += 1;
        sweep_into(buffer, &c, stats, swept);
    }
}

/// Sweeps candidate `c` into the depth buffer; when it was not culled, counts it and records
/// it for the next scan's hint.
#[inline(always)]
fn sweep_into(
    buffer: &mut DepthBuffer<'_>,
    c: &Candidate,
    stats: &mut ScanStats,
    swept: &mut Vec<u32>,
) {
    if buffer.sweep(c) {
        stats.segments_swept += 1;
        swept.push(c.id);
    }
}

/// The exact ray-segment test of one beam: lowers `depth_m` to the hit distance when the beam
/// along `dir` meets the segment `ra + u e` (`u` in `[0, 1]`, with 1e-6 of slack) closer.
#[inline]
pub(super) fn exact_hit(ra: Vec2, e: Vec2, dir: Vec2, depth_m: &mut Real) {
    let denom = dir.perp_dot(e);
    if denom.abs() < 1e-12 {
        return;
    }
    // origin + t d = a + u e  =>  t = (ra x e) / (d x e), u = (ra x d) / (d x e)
    let t = ra.perp_dot(e) / denom;
    let u = ra.perp_dot(dir) / denom;
    if t > 0.0 && (-1e-6..=1.0 + 1e-6).contains(&u) && t < *depth_m {
        *depth_m = t;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::fixtures::{cluttered_room, square_room};
    use crate::world::{BoxObstacle, cast_scan, cast_scan_hinted, rectangle_segments};
    use core::f32::consts::PI;

    #[test]
    fn sweep_matches_parry_ray_cast_everywhere() {
        // A room with an inner pillar and a diagonal wall.
        let mut segs = square_room(5.0).segments().to_vec();
        segs.extend(rectangle_segments(
            &Pose2::new(1.0, 1.5, 0.3),
            Vec2::new(0.5, 0.8),
        ));
        segs.push(Segment::new(Vec2::new(-4.0, -1.0), Vec2::new(-1.0, -4.0)));
        let world = StaticWorld::new(segs);
        let pattern = BeamPattern::new(-135f32.to_radians(), 135f32.to_radians(), 1081);
        let mut scratch = ScanScratch::default();
        let mut ranges = Vec::new();
        for (k, pose) in [
            Pose2::new(0.1, 0.23, 0.05),
            Pose2::new(-2.0, 3.0, 2.0),
            Pose2::new(3.9, -4.2, -PI),
        ]
        .iter()
        .enumerate()
        {
            cast_scan(
                Occluders::walls(&world),
                pose,
                &pattern,
                30.0,
                &mut scratch,
                &mut ranges,
            );
            for (i, r) in ranges.iter().enumerate() {
                let dir = pose.rotate_vector(pattern.dirs_in_sensor()[i]);
                let reference = world
                    .cast_ray_parry(pose.translation(), dir, 30.0)
                    .unwrap_or(Real::INFINITY);
                assert!(
                    (r - reference).abs() < 1e-3,
                    "pose {k} beam {i}: sweep {r} parry {reference}"
                );
            }
        }
    }

    #[test]
    fn lane_maximum_equals_a_running_maximum() {
        let mut rng = crate::rng::RngStream::from_seed(5);
        for len in 0..70 {
            let depths: Vec<Real> = (0..len)
                .map(|_| rng.uniform_range(0.0, 30.0) as Real)
                .collect();
            let running = depths.iter().fold(0.0, |m: Real, &d| m.max(d));
            assert_eq!(
                max_depth(&depths).to_bits(),
                running.to_bits(),
                "{len} depths"
            );
        }
    }

    /// The range of every beam by testing every segment exactly (no culling, no fast path),
    /// in the same sensor frame as `cast_scan`.
    fn brute_force_scan(
        segments: &[Segment],
        pose: &Pose2,
        pattern: &BeamPattern,
        range_max_m: Real,
    ) -> Vec<Real> {
        let origin = pose.translation();
        let (sin, cos) = pose.theta.sin_cos();
        let to_sensor = |p: Vec2| {
            let d = p - origin;
            Vec2::new(cos * d.x + sin * d.y, cos * d.y - sin * d.x)
        };
        pattern
            .dirs_in_sensor
            .iter()
            .map(|d| {
                let mut r = range_max_m.next_up();
                for s in segments {
                    let ra = to_sensor(s.a);
                    let rb = to_sensor(s.b);
                    if ra.perp_dot(rb).abs() >= 1e-12 {
                        exact_hit(ra, rb - ra, *d, &mut r);
                    }
                }
                if r > range_max_m { Real::INFINITY } else { r }
            })
            .collect()
    }

    /// Compares `cast_scan` bit for bit with the brute-force scan (walls plus the boxes'
    /// facing edges) from `poses` random poses in the square of half side `half_m`, for
    /// full circles (the seam), 270 degrees, half turns and narrow patterns.
    fn assert_sweep_is_exact(
        segs: Vec<Segment>,
        boxes: &[BoxObstacle],
        half_m: f64,
        seed: u64,
    ) -> (ScanStats, ScanStats) {
        let world = StaticWorld::new(segs);
        // The boxes binned as for any range, and as for 8 m and 3.5 m scans (2 and 1 m cells).
        let box_sets = [
            BoxSet::new(boxes.to_vec()),
            BoxSet::for_range(boxes.to_vec(), 8.0),
            BoxSet::for_range(boxes.to_vec(), 3.5),
        ];
        let patterns = [
            BeamPattern::new(-135f32.to_radians(), 135f32.to_radians(), 1081),
            BeamPattern::new(-PI, PI, 720),
            BeamPattern::new(0.0, core::f32::consts::TAU * 719.0 / 720.0, 720),
            BeamPattern::new(-0.1, 0.1, 7),
            BeamPattern::new(-90f32.to_radians(), 90f32.to_radians(), 180),
            BeamPattern::new(0.3, 0.3, 1),
        ];
        let mut rng = crate::rng::RngStream::from_seed(seed);
        let mut scratch = ScanScratch::default();
        let mut hinted_scratch: [ScanScratch; 3] = Default::default();
        let mut ranges = Vec::new();
        let mut hinted = Vec::new();
        let mut other_ranges = Vec::new();
        // The hint a scan 30 cm and 0.1 rad away left (what a moving robot's next scan gets),
        // one left by the previous case (from anywhere), and one of random indices, some out
        // of range or the skipped box.
        let mut near_hint = ScanHint::default();
        let mut foreign_hint = ScanHint::default();
        for k in 0..120 {
            let pose = Pose2::new(
                rng.uniform_range(-half_m, half_m) as Real,
                rng.uniform_range(-half_m, half_m) as Real,
                rng.uniform_range(-7.0, 7.0) as Real,
            );
            // Every pattern with every range (and from inside a box or not).
            let pattern = &patterns[(k / 3) % patterns.len()];
            let range = [30.0, 8.0, 3.5][k % 3];
            let box_set = &box_sets[(k / 7) % box_sets.len()];
            // Every third scan is cast from inside the first box, skipping it.
            let (pose, skip) = if k % 3 == 1 && !boxes.is_empty() {
                (
                    Pose2 {
                        theta: pose.theta,
                        ..boxes[0].pose
                    },
                    Some(0),
                )
            } else {
                (pose, None)
            };
            let occluders = Occluders {
                walls: &world,
                boxes: box_set,
                skip_box: skip,
            };
            cast_scan(occluders, &pose, pattern, range, &mut scratch, &mut ranges);
            let before = Pose2::new(pose.x - 0.3, pose.y + 0.1, pose.theta - 0.1);
            let mut other = ScanScratch::default();
            cast_scan_hinted(
                occluders,
                &before,
                pattern,
                range,
                &mut other,
                Some(&mut near_hint),
                &mut other_ranges,
            );
            let mut random_hint = ScanHint {
                ids: (0..40)
                    .map(|_| {
                        let box_id = (rng.uniform() * (boxes.len() + 2) as f64) as u32;
                        let wall_id = (rng.uniform() * (world.segments().len() + 5) as f64) as u32;
                        if rng.uniform() < 0.3 {
                            box_id | BOX_KIND
                        } else {
                            wall_id
                        }
                    })
                    .collect(),
            };
            let mut hinted_cases = [
                ("near", &mut near_hint),
                ("foreign", &mut foreign_hint),
                ("random", &mut random_hint),
            ];
            for ((what, hint), scratch) in hinted_cases.iter_mut().zip(&mut hinted_scratch) {
                cast_scan_hinted(
                    occluders,
                    &pose,
                    pattern,
                    range,
                    scratch,
                    Some(hint),
                    &mut hinted,
                );
                assert_eq!(
                    ranges.iter().map(|r| r.to_bits()).collect::<Vec<_>>(),
                    hinted.iter().map(|r| r.to_bits()).collect::<Vec<_>>(),
                    "case {k}: the {what} hint changed a range"
                );
            }
            let mut all = world.segments().to_vec();
            all.extend(
                boxes
                    .iter()
                    .enumerate()
                    .filter(|(j, _)| Some(*j) != skip)
                    .flat_map(|(_, b)| {
                        let edges = rectangle_segments(&b.pose, b.half_extents_m);
                        facing_edges(&edges, pose.translation())
                            .copied()
                            .collect::<Vec<_>>()
                    }),
            );
            let reference = brute_force_scan(&all, &pose, pattern, range);
            for (i, (r, b)) in ranges.iter().zip(&reference).enumerate() {
                assert_eq!(
                    r.to_bits(),
                    b.to_bits(),
                    "case {k} beam {i}: sweep {r} exact {b}"
                );
            }
        }
        (scratch.stats, hinted_scratch[0].stats)
    }

    /// `count` robot-sized boxes at random poses in the square of half side `half_m`.
    fn random_boxes(count: usize, half_m: f64, seed: u64) -> Vec<BoxObstacle> {
        let mut rng = crate::rng::RngStream::from_seed(seed);
        (0..count)
            .map(|_| BoxObstacle {
                pose: Pose2::new(
                    rng.uniform_range(-half_m, half_m) as Real,
                    rng.uniform_range(-half_m, half_m) as Real,
                    rng.uniform_range(-3.2, 3.2) as Real,
                ),
                half_extents_m: Vec2::new(0.5, 0.3),
            })
            .collect()
    }

    #[test]
    fn sweep_equals_brute_force_bit_for_bit() {
        // Random clutter in one room (many hidden segments, so the culling is exercised).
        let mut rng = crate::rng::RngStream::from_seed(11);
        let segs = cluttered_room(12.0, 300, 2.0, &mut rng);
        assert_sweep_is_exact(segs, &random_boxes(20, 10.0, 12), 11.0, 13);
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_avx2_build_gives_the_portable_ranges_bit_for_bit() {
        if !std::is_x86_feature_detected!("avx2") {
            println!("skipped: this CPU has no AVX2, so only the portable build runs here");
            return;
        }
        let mut rng = crate::rng::RngStream::from_seed(5);
        let world = StaticWorld::new(cluttered_room(12.0, 300, 2.0, &mut rng));
        let mut u = |lo: f64, hi: f64| rng.uniform_range(lo, hi) as Real;
        let boxes = BoxSet::new(random_boxes(20, 10.0, 6));
        let patterns = [
            BeamPattern::new(-0.75 * PI, 0.75 * PI, 1081),
            BeamPattern::new(-0.5 * PI, 0.5 * PI, 180),
            BeamPattern::new(-PI, PI * 0.999, 360),
        ];
        let (mut portable, mut avx2) = (ScanScratch::default(), ScanScratch::default());
        for k in 0..300 {
            let pose = Pose2::new(u(-11.0, 11.0), u(-11.0, 11.0), u(-3.2, 3.2));
            let pattern = &patterns[k % patterns.len()];
            let range_m = [3.5, 8.0, 30.0][k % 3];
            let occluders = Occluders {
                walls: &world,
                boxes: &boxes,
                skip_box: Some(k % 20),
            };
            let frame = SensorFrame::new(&pose, pattern, range_m);
            let mut a = vec![range_m.next_up(); pattern.len()];
            let mut b = a.clone();
            sweep_scan_portable(
                occluders,
                &frame,
                pattern,
                range_m,
                &mut portable,
                None,
                &mut a,
            );
            // (On this CPU `sweep_scan` runs the AVX2 build.)
            sweep_scan(occluders, &frame, pattern, range_m, &mut avx2, None, &mut b);
            assert_eq!(
                a.iter().map(|r| r.to_bits()).collect::<Vec<_>>(),
                b.iter().map(|r| r.to_bits()).collect::<Vec<_>>(),
                "case {k}"
            );
        }
        assert_eq!(portable.stats, avx2.stats);
    }

    #[test]
    fn a_dense_crowd_is_exact_and_hidden_robots_are_culled() {
        // Stage's density (0.4 robots per square metre) in a cluttered room: short-range
        // scans take the boxes as items, and many are hidden behind nearer ones.
        let mut rng = crate::rng::RngStream::from_seed(21);
        let segs = cluttered_room(10.0, 60, 1.0, &mut rng);
        let (stats, _) = assert_sweep_is_exact(segs, &random_boxes(160, 9.5, 22), 9.0, 23);
        // (Over every range and pattern, from inside a box too: 53% of the items are visible.)
        assert!(
            stats.items_visible * 4 < stats.items * 3,
            "a quarter of the items at least are culled whole: {stats:?}"
        );
    }

    #[test]
    fn a_half_turn_pattern_culls_what_is_behind_it() {
        // -90..90 degrees spans a little more than PI in f32; its back is still culled.
        let pattern = BeamPattern::new(-90f32.to_radians(), 90f32.to_radians(), 180);
        let frame = SensorFrame::new(&Pose2::IDENTITY, &pattern, 8.0);
        let back = frame.behind.expect("a half-turn pattern has a back");
        assert!((back - Vec2::new(-1.0, 0.0)).length() < 1e-6, "{back}");
        let behind = Segment::new(Vec2::new(-1.0, -2.0), Vec2::new(-1.0, 2.0));
        assert!(frame.candidate(&behind, 0).is_none());
        let beside = Segment::new(Vec2::new(-1.0, 1.0), Vec2::new(1.0, 1.0));
        assert!(frame.candidate(&beside, 0).is_some());
        let wider = BeamPattern::new(-91f32.to_radians(), 91f32.to_radians(), 180);
        assert!(
            SensorFrame::new(&Pose2::IDENTITY, &wider, 8.0)
                .behind
                .is_none()
        );
    }

    #[test]
    fn sweep_culls_exactly_across_a_large_floor() {
        // A 120 m floor of 6 m rooms with door gaps, long corridors and clutter, larger than
        // the LiDAR's range, and a crowd of boxes: bins and boxes are culled whole here.
        let mut rng = crate::rng::RngStream::from_seed(21);
        let mut segs = square_room(60.0).segments().to_vec();
        for i in -9..=9 {
            let c = i as Real * 6.0;
            for j in -10..10 {
                let (lo, hi) = (j as Real * 6.0, (j + 1) as Real * 6.0);
                // A wall along x = c and one along y = c, each with a door gap most of the
                // time; every third line is a corridor edge with long open stretches.
                let door = rng.uniform_range(1.0, 4.0) as Real;
                if rng.uniform() < 0.8 {
                    segs.push(Segment::new(Vec2::new(c, lo), Vec2::new(c, lo + door)));
                    segs.push(Segment::new(
                        Vec2::new(c, lo + door + 1.0),
                        Vec2::new(c, hi),
                    ));
                }
                if i % 3 != 0 || rng.uniform() < 0.5 {
                    segs.push(Segment::new(Vec2::new(lo, c), Vec2::new(lo + door, c)));
                    segs.push(Segment::new(
                        Vec2::new(lo + door + 1.0, c),
                        Vec2::new(hi, c),
                    ));
                }
            }
        }
        for _ in 0..400 {
            let a = Vec2::new(
                rng.uniform_range(-60.0, 60.0) as Real,
                rng.uniform_range(-60.0, 60.0) as Real,
            );
            let d = Vec2::new(
                rng.uniform_range(-1.0, 1.0) as Real,
                rng.uniform_range(-1.0, 1.0) as Real,
            );
            segs.push(Segment::new(a, a + d));
        }
        let (stats, hinted) = assert_sweep_is_exact(segs, &random_boxes(600, 58.0, 22), 58.0, 23);
        // And the culling works: a good share of the blocks, bins, cells and boxes in range
        // is skipped whole (a third here, through the many doors), and most walls taken are
        // hidden.
        assert!(stats.items_visible * 4 < stats.items * 3, "{stats:?}");
        assert!(stats.segments_swept * 3 < stats.segments * 2, "{stats:?}");
        // A hint from a nearby pose culls more: fewer blocks, bins and boxes are opened (at
        // the price of sweeping the hinted walls that are no longer in view).
        assert!(
            hinted.items_visible < stats.items_visible,
            "{hinted:?} vs {stats:?}"
        );
    }
}
