//! Ray casting entry points: [`cast_scan`] and [`cast_scan_hinted`], with the beam pattern, the
//! hint, the work counts and the reusable scratch they take (the angular sweep itself is in
//! `sweep.rs`).

use super::geometry::Segment;
use super::sweep::{Candidate, Item, Occluders, SensorFrame, exact_hit, facing_edges, sweep_scan};
use crate::math::{Pose2, Real, Vec2};

/// A fixed beam pattern: the directions of every beam in the sensor frame.
#[derive(Clone, Debug)]
pub struct BeamPattern {
    /// Angle of the first beam, radians.
    pub angle_min_rad: Real,
    /// Angle between beams, radians.
    pub angle_increment_rad: Real,
    /// Unit direction of each beam in the sensor frame.
    pub(super) dirs_in_sensor: Vec<Vec2>,
    /// The same directions' x and y components apart, for the sweep's vectorised beam loop.
    pub(super) dir_x: Vec<Real>,
    pub(super) dir_y: Vec<Real>,
}

impl BeamPattern {
    /// `beams` beams spread evenly from `angle_min_rad` to `angle_max_rad` inclusive.
    pub fn new(angle_min_rad: Real, angle_max_rad: Real, beams: usize) -> Self {
        let inc = if beams > 1 {
            (angle_max_rad - angle_min_rad) / (beams - 1) as Real
        } else {
            0.0
        };
        let dirs: Vec<Vec2> = (0..beams)
            .map(|i| {
                let a = angle_min_rad as f64 + inc as f64 * i as f64;
                Vec2::new(a.cos() as Real, a.sin() as Real)
            })
            .collect();
        Self {
            angle_min_rad,
            angle_increment_rad: inc,
            dir_x: dirs.iter().map(|d| d.x).collect(),
            dir_y: dirs.iter().map(|d| d.y).collect(),
            dirs_in_sensor: dirs,
        }
    }

    /// Unit direction of each beam in the sensor frame.
    pub fn dirs_in_sensor(&self) -> &[Vec2] {
        &self.dirs_in_sensor
    }

    /// Number of beams.
    pub fn len(&self) -> usize {
        self.dirs_in_sensor.len()
    }

    /// True for a pattern with no beams.
    pub fn is_empty(&self) -> bool {
        self.dirs_in_sensor.is_empty()
    }
}

/// Reusable buffers for [`cast_scan`], one per worker thread.
#[derive(Default, Debug)]
pub struct ScanScratch {
    /// Items waiting for their distance bucket.
    pub(super) items: Vec<Vec<Item>>,
    /// Candidate segments waiting for their distance bucket.
    pub(super) pending: Vec<Vec<Candidate>>,
    /// `seen[i] == generation` when wall segment `i` was already taken this scan.
    pub(super) seen: Vec<u32>,
    /// `box_seen[j] == generation` when box `j` was already taken this scan.
    pub(super) box_seen: Vec<u32>,
    pub(super) generation: u32,
    /// The occluders swept this scan, the next [`ScanHint`].
    pub(super) swept: Vec<u32>,
    pub(super) block_max_m: Vec<Real>,
    pub(super) block_dirty: Vec<bool>,
    /// What the scans cast with this scratch did, summed.
    pub stats: ScanStats,
}

/// What a scan swept (its wall segments and boxes that were not culled, nearest first), for
/// the next scan from the same sensor: [`cast_scan_hinted`] sweeps those first, which fills the
/// depth buffer at once with what is most likely still in view, so that the rest is culled
/// sooner. It changes how fast a scan is, never a range: a hint from anywhere, even a stale
/// or foreign one, gives the same ranges.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ScanHint {
    /// Wall segment indices, and box indices tagged with `BOX_KIND`.
    pub(super) ids: Vec<u32>,
}

impl ScanHint {
    /// Number of occluders hinted.
    pub fn len(&self) -> usize {
        self.ids.len()
    }

    /// True for no hint (a first scan).
    pub fn is_empty(&self) -> bool {
        self.ids.is_empty()
    }
}

/// Counts of the work of [`cast_scan`], summed over the scans of one [`ScanScratch`]: where a
/// scan's time goes, and how much the culling saves.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ScanStats {
    /// Scans cast.
    pub scans: u64,
    /// Blocks of bins, bins, cells of boxes and boxes within range.
    pub items: u64,
    /// Of those, the ones not culled whole.
    pub items_visible: u64,
    /// Segments in range, in the field of view and not seen edge-on.
    pub segments: u64,
    /// Of those, the ones intersected with their beams (not culled).
    pub segments_swept: u64,
}

/// Casts every beam of `pattern` from `world_from_sensor` against the static walls plus
/// `boxes` (other robots), writing the range to the first hit into `ranges_m` (`INFINITY`
/// when nothing lies within `range_max_m`). Exact, by an angular sweep: each segment in range
/// is projected onto the beam angles it subtends and intersected with just those beams (a 1D
/// depth buffer). Bins of the wall index and boxes are visited nearest first; a bin or box
/// whose beams are all already closer than its nearest point (by a per-block bound on the
/// depth buffer) is skipped whole, and so is each such segment: the culling never changes a
/// range.
pub fn cast_scan(
    occluders: Occluders<'_>,
    world_from_sensor: &Pose2,
    pattern: &BeamPattern,
    range_max_m: Real,
    scratch: &mut ScanScratch,
    ranges_m: &mut Vec<Real>,
) {
    cast_scan_hinted(
        occluders,
        world_from_sensor,
        pattern,
        range_max_m,
        scratch,
        None,
        ranges_m,
    );
}

/// [`cast_scan`] for a sensor that scans again and again: it sweeps what `hint` holds (from
/// this sensor's previous scan) first, and leaves in it what this scan swept. The ranges are
/// the same as [`cast_scan`]'s (and without a hint it is [`cast_scan`]), bit for bit; a scan
/// from near the previous pose is faster.
pub fn cast_scan_hinted(
    occluders: Occluders<'_>,
    world_from_sensor: &Pose2,
    pattern: &BeamPattern,
    range_max_m: Real,
    scratch: &mut ScanScratch,
    hint: Option<&mut ScanHint>,
    ranges_m: &mut Vec<Real>,
) {
    let n = pattern.len();
    // Start just beyond the range so that a hit at exactly `range_max_m` still counts.
    let far_m = range_max_m.next_up();
    ranges_m.clear();
    ranges_m.resize(n, far_m);
    if n == 0 {
        return;
    }
    let frame = SensorFrame::new(world_from_sensor, pattern, range_max_m);
    let origin = frame.origin;
    let inc = pattern.angle_increment_rad;
    if !(inc > 0.0 && n > 1) {
        // All beams share one direction: test every beam of everything in range exactly.
        let mut visit = |s: &Segment| {
            if let Some(c) = frame.candidate(s, 0) {
                for (d, r) in pattern.dirs_in_sensor.iter().zip(ranges_m.iter_mut()) {
                    exact_hit(c.ra, c.rb - c.ra, *d, r);
                }
            }
        };
        occluders
            .walls
            .for_each_segment_near(origin, range_max_m, |_, s| visit(s));
        occluders
            .boxes
            .for_each_near(origin, range_max_m, occluders.skip_box, |j, _| {
                facing_edges(&occluders.boxes.edges[j as usize], origin).for_each(&mut visit);
            });
    } else {
        sweep_scan(
            occluders,
            &frame,
            pattern,
            range_max_m,
            scratch,
            hint,
            ranges_m,
        );
    }
    // (A select rather than a conditional store, so that it vectorises.)
    for r in ranges_m.iter_mut() {
        *r = if *r > range_max_m { Real::INFINITY } else { *r };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::fixtures::square_room;
    use crate::world::{BoxObstacle, BoxSet};
    use core::f32::consts::PI;

    #[test]
    fn a_hint_is_what_the_scan_swept() {
        let world = square_room(5.0);
        let pattern = BeamPattern::new(-PI, PI * 0.999, 360);
        let (mut scratch, mut ranges, mut hint) =
            (ScanScratch::default(), Vec::new(), ScanHint::default());
        let occluders = Occluders::walls(&world);
        let mut cast = |scratch: &mut ScanScratch, hint: &mut ScanHint| {
            let origin = Pose2::IDENTITY;
            cast_scan_hinted(
                occluders,
                &origin,
                &pattern,
                30.0,
                scratch,
                Some(hint),
                &mut ranges,
            );
        };
        cast(&mut scratch, &mut hint);
        // From the middle of a square room every wall is in view, and nothing else is there.
        let mut ids = hint.ids.clone();
        ids.sort_unstable();
        assert_eq!(ids, [0, 1, 2, 3]);
        assert_eq!(scratch.stats.segments_swept, 4);
        // Swept first from the hint, each wall is taken once, not again from the index.
        cast(&mut scratch, &mut hint);
        assert_eq!(scratch.stats.segments, 8);
        assert_eq!(hint.len(), 4);
    }

    #[test]
    fn out_of_range_is_infinite_and_boxes_occlude() {
        let world = square_room(5.0);
        let pattern = BeamPattern::new(-0.1, 0.1, 3);
        let mut scratch = ScanScratch::default();
        let mut ranges = Vec::new();
        cast_scan(
            Occluders::walls(&world),
            &Pose2::IDENTITY,
            &pattern,
            3.0,
            &mut scratch,
            &mut ranges,
        );
        assert!(ranges.iter().all(|r| r.is_infinite()), "{ranges:?}");
        let blocker = BoxSet::new(vec![BoxObstacle {
            pose: Pose2::new(1.5, 0.0, 0.0),
            half_extents_m: Vec2::new(0.5, 1.0),
        }]);
        cast_scan(
            Occluders {
                walls: &world,
                boxes: &blocker,
                skip_box: None,
            },
            &Pose2::IDENTITY,
            &pattern,
            3.0,
            &mut scratch,
            &mut ranges,
        );
        assert!((ranges[1] - 1.0).abs() < 1e-5, "{ranges:?}");
    }
}
