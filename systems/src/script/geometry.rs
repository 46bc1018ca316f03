//! Dynamic geometry: the scene's static walls plus named doors (open or closed) and movable
//! obstacles. When an event changes one, the world the LiDAR casts against and the robots
//! collide with is rebuilt from the static walls and the current dynamic segments (scenes have a
//! few hundred segments, so a rebuild costs well under a millisecond), and so is the
//! ground-truth map that coverage is measured on.

use rove_engine::grid::{GridGeometry, Occupancy, OccupancyGrid};
use rove_engine::math::{Pose2, Vec2};
use rove_engine::scene::{LoadedScene, ShapeSpec, wall_segments};
use rove_engine::world::{Segment, StaticWorld, reachable_free};

/// Margin kept between a closing door or a moving obstacle and any robot, metres.
pub const CLEARANCE_M: f32 = 0.05;

/// A door's state.
#[derive(Clone, Debug, PartialEq)]
pub struct DoorState {
    /// The door's name.
    pub name: String,
    /// Its leaf.
    pub segments: Vec<Segment>,
    /// True while open (the leaf is absent).
    pub open: bool,
}

/// An obstacle's state.
#[derive(Clone, Debug, PartialEq)]
pub struct ObstacleState {
    /// The obstacle's name.
    pub name: String,
    /// Its outline in its own frame.
    pub shape: ShapeSpec,
    /// Where it is.
    pub pose: Pose2,
}

/// The static walls and the dynamic items of a run.
#[derive(Clone, Debug)]
pub struct DynamicGeometry {
    static_segments: Vec<Segment>,
    /// The doors, in scene order.
    pub doors: Vec<DoorState>,
    /// The obstacles, in scene order.
    pub obstacles: Vec<ObstacleState>,
}

impl DynamicGeometry {
    /// The geometry of a scene as it starts, over the static walls `static_segments`.
    pub fn new(loaded: &LoadedScene, static_segments: Vec<Segment>) -> Self {
        let s = &loaded.scene;
        Self {
            static_segments,
            doors: s
                .doors
                .iter()
                .map(|d| DoorState {
                    name: d.name.clone(),
                    segments: d.walls.iter().flat_map(wall_segments).collect(),
                    open: d.open,
                })
                .collect(),
            obstacles: s
                .obstacles
                .iter()
                .map(|o| ObstacleState {
                    name: o.name.clone(),
                    shape: o.shape.clone(),
                    pose: o.pose.to_pose(),
                })
                .collect(),
        }
    }

    /// True when the scene has no doors and no obstacles.
    pub fn is_static(&self) -> bool {
        self.doors.is_empty() && self.obstacles.is_empty()
    }

    /// Every solid segment now: static walls, closed doors, obstacles at their poses.
    pub fn segments(&self) -> Vec<Segment> {
        let mut out = self.static_segments.clone();
        for d in self.doors.iter().filter(|d| !d.open) {
            out.extend_from_slice(&d.segments);
        }
        for o in &self.obstacles {
            out.extend(o.shape.segments_at(&o.pose));
        }
        out
    }

    /// The world to cast and collide against now.
    pub fn build_world(&self) -> StaticWorld {
        StaticWorld::new(self.segments())
    }

    /// The door named `name`.
    pub fn door_mut(&mut self, name: &str) -> Option<&mut DoorState> {
        self.doors.iter_mut().find(|d| d.name == name)
    }

    /// The obstacle named `name`.
    pub fn obstacle_mut(&mut self, name: &str) -> Option<&mut ObstacleState> {
        self.obstacles.iter_mut().find(|o| o.name == name)
    }

    /// The ground-truth map for coverage now: the free cells of a `geometry` grid reachable
    /// from `seeds_in_world` through the current geometry, and their count. The grid keeps the
    /// geometry of the run's first ground truth, so coverage compares like with like.
    pub fn ground_truth(
        &self,
        world: &StaticWorld,
        geometry: GridGeometry,
        seeds_in_world: &[Vec2],
    ) -> (OccupancyGrid, usize) {
        let raster = world.rasterize(geometry.cell_m, 1.0);
        let mut grid = OccupancyGrid::filled(geometry, Occupancy::Free);
        for i in 0..geometry.len() {
            let (x, y) = geometry.coords(i);
            if raster.at_world(geometry.cell_center(x, y)) == Occupancy::Occupied {
                grid.cells[i] = Occupancy::Occupied;
            }
        }
        reachable_free(&grid, seeds_in_world)
    }
}

/// True when the closed outline `segments` would touch or enclose a robot of half extents
/// `half_extents_m` at `pose` (with [`CLEARANCE_M`] to spare).
pub fn outline_blocks_robot(segments: &[Segment], pose: &Pose2, half_extents_m: Vec2) -> bool {
    let item = StaticWorld::new(segments.to_vec());
    if item.collides_rectangle(pose, half_extents_m + Vec2::splat(CLEARANCE_M)) {
        return true;
    }
    // Entirely inside the outline (even-odd crossings of a ray towards +x).
    let p = pose.translation();
    let crossings = segments
        .iter()
        .filter(|s| {
            (s.a.y > p.y) != (s.b.y > p.y)
                && p.x < s.a.x + (p.y - s.a.y) / (s.b.y - s.a.y) * (s.b.x - s.a.x)
        })
        .count();
    crossings % 2 == 1
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_outline_blocks_robots_it_touches_or_encloses() {
        let square = ShapeSpec::Box((2.0, 2.0)).segments_at(&Pose2::new(0.0, 0.0, 0.0));
        let half = Vec2::new(0.3, 0.2);
        assert!(
            outline_blocks_robot(&square, &Pose2::new(0.0, 0.0, 0.0), half),
            "inside"
        );
        assert!(
            outline_blocks_robot(&square, &Pose2::new(1.1, 0.0, 0.0), half),
            "across"
        );
        assert!(
            !outline_blocks_robot(&square, &Pose2::new(2.0, 0.0, 0.0), half),
            "clear"
        );
    }
}
