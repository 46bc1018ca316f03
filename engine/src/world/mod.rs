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
}
