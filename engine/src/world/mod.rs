//! Static world geometry, built once from the scene: wall segments for ray casting (an exact
//! per-scan angular sweep into a 1D depth buffer, which culls hidden blocks and bins of the
//! wall index and hidden cells of robots whole, nearest first) and a parry2d polyline with its
//! BVH for collision queries, plus the ground-truth occupancy grid rasterised from the same
//! segments.

mod atan;
mod geometry;
mod raster;
mod raycast;
mod sweep;

pub use atan::{fast_atan2, fast_atan2_pair};
pub use geometry::{
    BoxObstacle, BoxSet, Segment, StaticWorld, rectangle_segments, rectangles_overlap,
};
pub use raster::{grid_boundary_segments, reachable_free, simplify_boundary};
pub use raycast::{BeamPattern, ScanHint, ScanScratch, ScanStats, cast_scan, cast_scan_hinted};
pub use sweep::Occluders;

#[cfg(test)]
mod fixtures {
    //! Fixtures that the tests of several files of the module share.

    use super::{Segment, StaticWorld};
    use crate::math::{Real, Vec2};
    use crate::rng::RngStream;

    /// A square room of half side `half` around the origin: four walls.
    pub(super) fn square_room(half: Real) -> StaticWorld {
        let c = [
            Vec2::new(-half, -half),
            Vec2::new(half, -half),
            Vec2::new(half, half),
            Vec2::new(-half, half),
        ];
        StaticWorld::new((0..4).map(|i| Segment::new(c[i], c[(i + 1) % 4])).collect())
    }

    /// The walls of [`square_room`]`(half)` and `clutter` random segments inside it, each from
    /// a uniform point to that point plus a uniform offset of up to `extent` per axis, drawn
    /// from `rng` in that order.
    pub(super) fn cluttered_room(
        half: Real,
        clutter: usize,
        extent: Real,
        rng: &mut RngStream,
    ) -> Vec<Segment> {
        let mut u = |limit: Real| rng.uniform_range(-limit as f64, limit as f64) as Real;
        let mut segs = square_room(half).segments().to_vec();
        for _ in 0..clutter {
            let a = Vec2::new(u(half), u(half));
            segs.push(Segment::new(a, a + Vec2::new(u(extent), u(extent))));
        }
        segs
    }
}
