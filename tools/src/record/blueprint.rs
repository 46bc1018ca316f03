//! The blueprint every rove recording ships with: the map view beside the coverage plot, the
//! position-error plot and the event log.
//!
//! rerun's blueprint builder (`rerun::blueprint::Blueprint`) cannot set a 3D view's camera, and
//! it gives every view and container a random id. A 2D map opened in its default camera is a
//! tilted perspective over a ground grid, so this module logs the blueprint's archetypes itself:
//! the map view looks straight down with north (+y) up, fitted to the world's bounds, without
//! the ground grid; ids are fixed, so equal runs carry equal blueprints. The blueprint and
//! selection panels start collapsed, to leave the map the room. The blueprint is made
//! active and default, so the native and the web viewer both open with it.

use rerun::RecordingStream;
use rerun::external::re_log_types::BlueprintActivationCommand;
use rerun::external::re_sdk_types::blueprint::archetypes::{
    ContainerBlueprint, EyeControls3D, LineGrid3D, PanelBlueprint, ViewBlueprint, ViewContents,
    ViewportBlueprint,
};
use rerun::external::re_sdk_types::blueprint::components::{
    ColumnShare, ContainerKind, Eye3DKind, IncludedContent, PanelState, RootContainer, RowShare,
    ViewClass,
};
use rerun::external::re_sdk_types::datatypes::{Float32, Uuid};
use rove_engine::math::Vec2;

/// The series name of the coverage plot (the legend of `metrics/coverage`).
pub const COVERAGE_SERIES: &str = "coverage (fraction)";
/// The series name of a robot's position error (`metrics/estimate_error_m/<robot>`), followed
/// by the robot's name.
pub const POSITION_ERROR_SERIES: &str = "position error (m)";

/// The vertical field of view the viewer's 3D camera opens with (rerun 0.36: 55 degrees).
const VIEWER_FOV_Y_RAD: f32 = 55.0 * std::f32::consts::PI / 180.0;

/// An axis-aligned rectangle of the world plane, m.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bounds {
    /// The lower-left corner.
    pub min: Vec2,
    /// The upper-right corner.
    pub max: Vec2,
}

impl Bounds {
    /// The smallest rectangle around `points`; `None` without points or with non-finite ones.
    pub fn around(points: impl IntoIterator<Item = Vec2>) -> Option<Self> {
        let mut bounds: Option<Self> = None;
        for p in points {
            if !p.is_finite() {
                return None;
            }
            bounds = Some(match bounds {
                None => Self { min: p, max: p },
                Some(b) => Self {
                    min: b.min.min(p),
                    max: b.max.max(p),
                },
            });
        }
        bounds
    }

    /// Where a camera looking straight down must be, at the rectangle's centre, to see all of it
    /// (with a 10% margin) in a view whose vertical field of view is the viewer's and whose width
    /// is at least its height: the height follows the longer side.
    pub fn top_down_eye(&self) -> ([f32; 3], [f32; 3]) {
        let centre = (self.min + self.max) * 0.5;
        let extent = (self.max - self.min).max_element().max(1.0);
        let height = 1.1 * 0.5 * extent / (0.5 * VIEWER_FOV_Y_RAD).tan();
        ([centre.x, centre.y, height], [centre.x, centre.y, 0.0])
    }
}

/// A fixed id: `rove` in the first bytes, then `k` (a blueprint's views and containers are
/// numbered in the order they are logged).
fn fixed_id(k: u8) -> Uuid {
    let mut bytes = *b"rove-blueprint\0\0";
    bytes[15] = k;
    Uuid::from(bytes)
}

fn view_path(id: Uuid) -> String {
    format!("view/{id}")
}

fn container_path(id: Uuid) -> String {
    format!("container/{id}")
}

/// Logs a view of `class` named `name` showing everything under `origin`.
fn log_view(
    bp: &RecordingStream,
    id: Uuid,
    class: &str,
    name: &str,
    origin: &str,
) -> rerun::RecordingStreamResult<()> {
    bp.log(
        format!("{}/ViewContents", view_path(id)),
        &ViewContents::new(["$origin/**"]),
    )?;
    bp.log(
        view_path(id),
        &ViewBlueprint::new(ViewClass::from(class))
            .with_display_name(name)
            .with_space_origin(origin),
    )
}

/// Logs the blueprint's views, containers and viewport into `bp`.
fn log_blueprint(bp: &RecordingStream, bounds: Option<Bounds>) -> rerun::RecordingStreamResult<()> {
    // The viewer recognises blueprint data by this timeline.
    bp.set_time_sequence("blueprint", 0);
    let (map, coverage, error, events) = (fixed_id(1), fixed_id(2), fixed_id(3), fixed_id(4));
    let (root, side) = (fixed_id(5), fixed_id(6));

    log_view(bp, map, "3D", "world", "world")?;
    let mut eye = EyeControls3D::new().with_kind(Eye3DKind::Orbital);
    if let Some(b) = bounds {
        let (position, target) = b.top_down_eye();
        eye = eye
            .with_position(position)
            .with_look_target(target)
            .with_eye_up([0.0, 1.0, 0.0]);
    }
    bp.log(format!("{}/EyeControls3D", view_path(map)), &eye)?;
    bp.log(
        format!("{}/LineGrid3D", view_path(map)),
        &LineGrid3D::new().with_visible(false),
    )?;
    log_view(
        bp,
        coverage,
        "TimeSeries",
        COVERAGE_SERIES,
        "metrics/coverage",
    )?;
    log_view(
        bp,
        error,
        "TimeSeries",
        POSITION_ERROR_SERIES,
        "metrics/estimate_error_m",
    )?;
    log_view(bp, events, "TextLog", "events", "events")?;

    let included = |paths: &[String]| {
        paths
            .iter()
            .map(|p| IncludedContent(p.as_str().into()))
            .collect::<Vec<_>>()
    };
    bp.log(
        container_path(side),
        &ContainerBlueprint::new(ContainerKind::Vertical)
            .with_contents(included(&[
                view_path(coverage),
                view_path(error),
                view_path(events),
            ]))
            .with_row_shares([1.0, 1.0, 1.0].map(|s| RowShare(Float32(s)))),
    )?;
    bp.log(
        container_path(root),
        &ContainerBlueprint::new(ContainerKind::Horizontal)
            .with_contents(included(&[view_path(map), container_path(side)]))
            .with_col_shares([3.0, 1.0].map(|s| ColumnShare(Float32(s)))),
    )?;
    bp.log(
        "viewport",
        &ViewportBlueprint::new()
            .with_root_container(RootContainer(root))
            .with_auto_layout(false)
            .with_auto_views(false),
    )?;
    // The map gets the room: the blueprint tree and the selection panel start collapsed (a
    // click opens them); the time panel stays, to scrub through the run.
    for panel in ["blueprint_panel", "selection_panel"] {
        bp.log(
            panel,
            &PanelBlueprint::new().with_state(PanelState::Collapsed),
        )?;
    }
    Ok(())
}

/// Logs the blueprint into a stream of its own and sends it through `rec` (active and default).
/// `bounds` (the world's, when known) fits the map view's camera to them.
pub fn send(
    rec: &RecordingStream,
    recording_id: &str,
    bounds: Option<Bounds>,
) -> Result<(), String> {
    let (bp, storage) = rerun::RecordingStreamBuilder::new("rove")
        .recording_id(format!("{recording_id}-blueprint"))
        .blueprint()
        .memory()
        .map_err(|e| e.to_string())?;
    log_blueprint(&bp, bounds).map_err(|e| e.to_string())?;
    bp.flush_blocking().map_err(|e| e.to_string())?;
    let msgs = storage.take();
    let blueprint_id = bp
        .store_info()
        .map(|info| info.store_id.clone())
        .ok_or("the blueprint stream has no store")?;
    rec.send_blueprint(
        msgs,
        BlueprintActivationCommand {
            blueprint_id,
            make_active: true,
            make_default: true,
        },
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_top_down_eye_sits_over_the_centre_and_sees_the_longer_side() {
        let b = Bounds::around([Vec2::new(-4.0, -3.0), Vec2::new(16.0, 7.0)]).unwrap();
        let (eye, target) = b.top_down_eye();
        assert_eq!(&eye[..2], &[6.0, 2.0]);
        assert_eq!(target, [6.0, 2.0, 0.0]);
        // At that height the view's half height covers half the longer side (10 m) and more.
        let half_seen = eye[2] * (0.5 * VIEWER_FOV_Y_RAD).tan();
        assert!((10.0..=11.5).contains(&half_seen), "{half_seen}");
        assert_eq!(Bounds::around([]), None);
        assert_eq!(Bounds::around([Vec2::new(f32::NAN, 0.0)]), None);
    }
}
