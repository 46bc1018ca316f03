//! Scene validation: the checks serde cannot make, and the errors that name the file and line
//! (found by [`line_of`]) with what to fix.

use super::build::{LoadedScene, wall_segments};
use super::schema::{
    ActionSpec, Behaviour, EventSpec, RobotSpec, ShapeSpec, TriggerSpec, WallSpec, WorldSpec,
};
use std::path::PathBuf;

/// The most robots a scene's `crowd` may ask for.
pub const MAX_CROWD: usize = 100_000;

/// The most beams a LiDAR may have (a full 360-degree scan at 0.01 degree is 36,000).
pub const MAX_BEAMS: u32 = 100_000;

/// The largest coordinate a scene may use, metres: walls, poses, goals and points lie within
/// this distance of the origin along each axis.
pub const MAX_COORDINATE_M: f64 = 100_000.0;

/// The largest side of a world's bounding box, metres (the ground-truth grid at 0.05 m then has
/// at most 20,000 x 20,000 cells).
pub const MAX_WORLD_SIZE_M: f64 = 1_000.0;

/// Why a scene could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// The scene file could not be read.
    #[error("{path}: cannot read the scene: {source}")]
    Io {
        /// The scene file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The RON text does not parse or has an unknown or ill-typed field.
    #[error("{path}:{line}:{column}: {message}")]
    Parse {
        /// The scene file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// The parser's message.
        message: String,
    },
    /// The scene parses but describes something impossible.
    #[error("{path}{}: {message}", line.map(|l| format!(":{l}")).unwrap_or_default())]
    Invalid {
        /// The scene file.
        path: PathBuf,
        /// 1-based line of the offending item, where it can be found.
        line: Option<usize>,
        /// What is wrong and how to fix it.
        message: String,
    },
    /// No scene file of that path or shipped scene of that name.
    #[error(
        "{path}: no such scene file; give a path to a .ron scene or the name of one in scenes/"
    )]
    NotFound {
        /// What was asked for.
        path: PathBuf,
    },
    /// A referenced map could not be loaded.
    #[error("{path}: world map: {source}")]
    Map {
        /// The scene file.
        path: PathBuf,
        /// The map reader's error (it names the map file and line).
        source: Box<dyn std::error::Error + Send + Sync>,
    },
}

/// `error` with its line set to `line`.
fn with_line(error: SceneError, line: Option<usize>) -> SceneError {
    match error {
        SceneError::Invalid { path, message, .. } => SceneError::Invalid {
            path,
            line,
            message,
        },
        other => other,
    }
}

/// The points of a wall item, for the coordinate check.
fn wall_points(wall: &WallSpec) -> Vec<(crate::math::Real, crate::math::Real)> {
    match wall {
        WallSpec::Segment(a, b) => vec![*a, *b],
        WallSpec::Polyline { points, .. } | WallSpec::Polygon(points) => points.clone(),
        WallSpec::Box {
            center,
            size,
            angle_deg,
        } => vec![*center, *size, (*angle_deg, 0.0)],
    }
}

/// The name `--robots N` gives the extra robot at `index` (the scene's robots come first;
/// a name a scene robot already has gets a `_` appended).
pub fn extra_robot_name(index: usize) -> String {
    format!("robot{index}")
}

/// The robots `event` names (by its trigger, then its actions in order; not those it spawns),
/// the one list both the scene check and the run's check go by.
fn robots_named_by(event: &EventSpec) -> Vec<&str> {
    let mut names = Vec::new();
    if let TriggerSpec::Reached { robot, .. } | TriggerSpec::Blocked { robot, .. } = &event.when {
        names.push(robot.as_str());
    }
    for a in &event.then {
        if let ActionSpec::Remove(robot)
        | ActionSpec::Goal { robot, .. }
        | ActionSpec::Waypoints { robot, .. }
        | ActionSpec::SetMaxSpeed { robot, .. } = a
        {
            names.push(robot.as_str());
        }
    }
    names
}

/// The index of the extra robot `--robots N` would name `name`, for a scene of `scene_robots`
/// robots (`None` for any other name).
fn extra_robot_index(name: &str, scene_robots: usize) -> Option<usize> {
    let k: usize = name.strip_prefix("robot")?.parse().ok()?;
    (k >= scene_robots && extra_robot_name(k) == name).then_some(k)
}

/// The 1-based line of the first occurrence of `needle` in `text`.
pub fn line_of(text: &str, needle: &str) -> Option<usize> {
    text.find(needle)
        .map(|at| text[..at].lines().count().max(1) + usize::from(text[..at].ends_with('\n')))
}

/// The 1-based line of the `n`-th (0-based) occurrence of `needle` in `text`.
pub fn line_of_nth(text: &str, needle: &str, n: usize) -> Option<usize> {
    let (at, _) = text.match_indices(needle).nth(n)?;
    Some(text[..at].matches('\n').count() + 1)
}

impl LoadedScene {
    pub(super) fn invalid(&self, needle: Option<&str>, message: String) -> SceneError {
        SceneError::Invalid {
            path: self.path.clone(),
            line: needle.and_then(|n| line_of(&self.text, n)),
            message,
        }
    }

    /// Checks the numbers that serde cannot: positive steps and ranges, beams, unique names.
    pub fn validate(&self) -> Result<(), SceneError> {
        let s = &self.scene;
        if !(s.dt_secs > 0.0 && s.dt_secs <= 1.0) {
            return Err(self.invalid(
                Some("dt_secs"),
                format!("dt_secs must be in (0, 1], found {}", s.dt_secs),
            ));
        }
        if !(s.duration_secs > 0.0 && s.duration_secs.is_finite()) {
            return Err(self.invalid(
                Some("duration_secs"),
                format!("duration_secs must be positive, found {}", s.duration_secs),
            ));
        }
        if let Some(c) = s.stop_at_coverage
            && !(c > 0.0 && c <= 1.0)
        {
            return Err(self.invalid(
                Some("stop_at_coverage"),
                format!("stop_at_coverage is a fraction in (0, 1], found {c}"),
            ));
        }
        if s.behaviour == Behaviour::Explore && !s.slam.enabled {
            return Err(self.invalid(
                Some("enabled"),
                "exploration needs SLAM: set `slam: (enabled: true)` or another behaviour (Idle, Wander)"
                    .to_string(),
            ));
        }
        if !s.slam.known_starts && !s.slam.enabled {
            return Err(self.invalid(
                Some("known_starts"),
                "unknown starts are found by SLAM: set `slam: (enabled: true)` or `known_starts: true`"
                    .to_string(),
            ));
        }
        if let Some(c) = &s.crowd
            && !(1..=MAX_CROWD).contains(&c.robots)
        {
            return Err(self.invalid(
                Some("Crowd("),
                format!(
                    "crowd.robots must be between 1 and {MAX_CROWD}, found {}",
                    c.robots
                ),
            ));
        }
        let e = &s.exploration;
        let positive = [
            ("gain_radius_m", e.gain_radius_m),
            ("repulsion_radius_m", e.repulsion_radius_m),
            ("rrt_step_m", Some(e.rrt_step_m)),
        ];
        for (field, value) in positive {
            if let Some(v) = value
                && !(v > 0.0 && v.is_finite())
            {
                return Err(self.invalid(
                    Some(field),
                    format!("exploration.{field} must be a positive number of metres, found {v}"),
                ));
            }
        }
        let non_negative = [
            ("cost_weight_per_m", e.cost_weight_per_m),
            ("hysteresis", e.hysteresis),
            ("repulsion_m", e.repulsion_m),
        ];
        for (field, v) in non_negative {
            if !(v >= 0.0 && v.is_finite()) {
                return Err(self.invalid(
                    Some(field),
                    format!("exploration.{field} must be zero or more, found {v}"),
                ));
            }
        }
        if e.rrt_iterations == 0 {
            return Err(self.invalid(
                Some("rrt_iterations"),
                "exploration.rrt_iterations must be at least 1".to_string(),
            ));
        }
        if let WorldSpec::MovingAiMap { cell_m, .. } = &s.world
            && !(*cell_m > 0.0 && cell_m.is_finite())
        {
            return Err(self.invalid(
                Some("cell_m"),
                format!("cell_m must be positive, found {cell_m}"),
            ));
        }
        if let WorldSpec::FloorPlan { simplify_px, .. } = &s.world
            && !(*simplify_px >= 0.0 && *simplify_px <= 10.0)
        {
            return Err(self.invalid(
                Some("simplify_px"),
                format!("simplify_px must be between 0 and 10 pixels, found {simplify_px}"),
            ));
        }
        if let WorldSpec::FloorPlan { resolution_m, .. } = &s.world
            && !(*resolution_m > 0.0 && resolution_m.is_finite())
        {
            return Err(self.invalid(
                Some("resolution_m"),
                format!("resolution_m (metres per pixel) must be positive, found {resolution_m}"),
            ));
        }
        if let WorldSpec::FloorPlan { origin, .. } = &s.world
            && !(origin.0.is_finite() && origin.1.is_finite())
        {
            return Err(self.invalid(
                Some("origin"),
                format!("the floor plan's origin must be finite, found {origin:?}"),
            ));
        }
        if let WorldSpec::Geometry { walls } = &s.world {
            for wall in walls {
                self.check_points(Some("world"), "a wall", &wall_points(wall))?;
            }
        }
        for (i, r) in s.robots.iter().enumerate() {
            let at = format!("\"{}\"", r.name);
            let here = Some(at.as_str());
            let who = format!("robot {i} \"{}\"", r.name);
            if s.robots[..i].iter().any(|o| o.name == r.name) {
                return Err(self.invalid(
                    here,
                    format!("{who}: the name is used twice; give each robot its own name"),
                ));
            }
            self.validate_robot(r, &who)?;
        }
        self.validate_timeline()
    }

    /// Checks one robot's name and numbers; `who` names it in messages.
    #[expect(
        clippy::neg_cmp_op_on_partial_ord,
        reason = "`!(x > 0.0)` also rejects NaN, which `x <= 0.0` would let through"
    )]
    fn validate_robot(&self, r: &RobotSpec, who: &str) -> Result<(), SceneError> {
        let at = format!("\"{}\"", r.name);
        let here = Some(at.as_str());
        if r.name.is_empty()
            || !r
                .name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_')
        {
            return Err(self.invalid(
                here,
                format!("{who}: names use letters, digits and _ only (they become topic names)"),
            ));
        }
        let mut points = vec![(r.start.x, r.start.y), (r.start.theta_deg, 0.0)];
        points.extend(&r.waypoints);
        self.check_points(
            here,
            &format!("{who}: the start pose or a waypoint"),
            &points,
        )?;
        let l = &r.lidar;
        if l.beams > MAX_BEAMS {
            return Err(self.invalid(
                here,
                format!("{who}: lidar.beams is {}, more than {MAX_BEAMS}", l.beams),
            ));
        }
        if l.beams == 0 {
            return Err(self.invalid(
                here,
                format!("{who}: lidar.beams is 0; a LiDAR needs at least one beam"),
            ));
        }
        if !(l.range_min_m >= 0.0) || !(l.range_max_m > l.range_min_m) {
            return Err(self.invalid(here, format!(
                    "{who}: lidar ranges must satisfy 0 <= range_min_m < range_max_m, found {} and {}",
                    l.range_min_m, l.range_max_m
                )));
        }
        if !(l.angle_max_deg >= l.angle_min_deg) || l.angle_max_deg - l.angle_min_deg > 360.0 {
            return Err(self.invalid(here, format!(
                    "{who}: lidar angles must satisfy angle_min_deg <= angle_max_deg within 360 degrees, found {} and {}",
                    l.angle_min_deg, l.angle_max_deg
                )));
        }
        if !(l.rate_hz > 0.0) || !(l.noise_std_m >= 0.0) {
            return Err(self.invalid(
                here,
                format!("{who}: lidar.rate_hz must be positive and noise_std_m non-negative"),
            ));
        }
        let m = &r.model;
        if !(m.length_m > 0.0
            && m.width_m > 0.0
            && m.max_speed_mps > 0.0
            && m.max_turn_rate_rps > 0.0)
        {
            return Err(self.invalid(
                here,
                format!("{who}: model sizes, speed and turn rate must be positive"),
            ));
        }
        if !(m.max_accel_mps2 > 0.0 && m.max_turn_accel_rps2 > 0.0 && m.max_reverse_mps >= 0.0) {
            return Err(self.invalid(
                here,
                format!("{who}: model acceleration limits must be positive"),
            ));
        }
        let o = &r.odometry;
        if [o.trans_per_m, o.trans_per_rad, o.rot_per_rad, o.rot_per_m]
            .iter()
            .any(|v| !(*v >= 0.0))
        {
            return Err(self.invalid(
                here,
                format!("{who}: odometry noise terms must be non-negative"),
            ));
        }
        Ok(())
    }

    /// Checks that every coordinate of `points` is finite and within [`MAX_COORDINATE_M`];
    /// `what` names them in the message.
    fn check_points(
        &self,
        needle: Option<&str>,
        what: &str,
        points: &[(crate::math::Real, crate::math::Real)],
    ) -> Result<(), SceneError> {
        let bad = |v: crate::math::Real| {
            let size = f64::from(v).abs();
            size.is_nan() || size > MAX_COORDINATE_M
        };
        if let Some(p) = points.iter().find(|p| bad(p.0) || bad(p.1)) {
            return Err(self.invalid(
                needle,
                format!(
                    "{what} has the coordinate ({}, {}); coordinates must be finite and within {MAX_COORDINATE_M} m",
                    p.0, p.1
                ),
            ));
        }
        Ok(())
    }

    /// The line of event `index` (its `Event(`), for messages.
    pub fn event_line(&self, index: usize) -> Option<usize> {
        line_of_nth(&self.text, "Event(", index)
    }

    fn invalid_event(&self, index: usize, message: String) -> SceneError {
        let name = &self.scene.events[index].name;
        let who = if name.is_empty() {
            format!("event {index}")
        } else {
            format!("event {index} \"{name}\"")
        };
        SceneError::Invalid {
            path: self.path.clone(),
            line: self.event_line(index),
            message: format!("{who}: {message}"),
        }
    }

    /// Checks doors, obstacles and events: unique names, known references, sensible numbers.
    #[expect(
        clippy::neg_cmp_op_on_partial_ord,
        reason = "`!(x > 0.0)` also rejects NaN, which `x <= 0.0` would let through"
    )]
    fn validate_timeline(&self) -> Result<(), SceneError> {
        let s = &self.scene;
        let mut items: Vec<&str> = Vec::new();
        for name in s
            .doors
            .iter()
            .map(|d| &d.name)
            .chain(s.obstacles.iter().map(|o| &o.name))
        {
            let at = format!("\"{name}\"");
            if name.is_empty() || items.contains(&name.as_str()) {
                return Err(self.invalid(
                    Some(&at),
                    format!("door or obstacle \"{name}\": give each door and obstacle its own non-empty name"),
                ));
            }
            items.push(name);
        }
        for d in &s.doors {
            if d.walls.iter().flat_map(wall_segments).next().is_none() {
                return Err(self.invalid(
                    Some(&format!("\"{}\"", d.name)),
                    format!(
                        "door \"{}\" has no walls; give it a Segment across the doorway",
                        d.name
                    ),
                ));
            }
        }
        for d in &s.doors {
            for wall in &d.walls {
                let at = format!("\"{}\"", d.name);
                self.check_points(
                    Some(&at),
                    &format!("door \"{}\"", d.name),
                    &wall_points(wall),
                )?;
            }
        }
        for o in &s.obstacles {
            let at = format!("\"{}\"", o.name);
            let mut points = vec![(o.pose.x, o.pose.y), (o.pose.theta_deg, 0.0)];
            match &o.shape {
                ShapeSpec::Box(size) => points.push(*size),
                ShapeSpec::Polygon(p) => points.extend(p),
            }
            self.check_points(Some(&at), &format!("obstacle \"{}\"", o.name), &points)?;
            let ok = match &o.shape {
                ShapeSpec::Box((w, h)) => *w > 0.0 && *h > 0.0,
                ShapeSpec::Polygon(points) => points.len() >= 3,
            };
            if !ok {
                return Err(self.invalid(
                    Some(&format!("\"{}\"", o.name)),
                    format!(
                        "obstacle \"{}\": a Box needs a positive size, a Polygon at least 3 points",
                        o.name
                    ),
                ));
            }
        }
        // Every robot an event may name: the scene's and the spawned ones.
        let mut robots: Vec<&str> = s.robots.iter().map(|r| r.name.as_str()).collect();
        for (i, e) in s.events.iter().enumerate() {
            for a in &e.then {
                if let ActionSpec::Spawn(spec) = a {
                    if robots.contains(&spec.name.as_str()) {
                        return Err(self.invalid_event(i, format!(
                            "spawns robot \"{}\", a name already in use; give the new robot its own name",
                            spec.name
                        )));
                    }
                    if e.repeat || matches!(e.when, TriggerSpec::Every(_)) {
                        return Err(self.invalid_event(i, "a repeating event cannot spawn (robot names must stay unique); use one event per robot".into()));
                    }
                    robots.push(&spec.name);
                }
            }
        }
        // (A robot `--robots N` adds, such as "robot5", is checked when the run is built: see
        // `check_event_robots`.)
        let known_robot = |i: usize, name: &str| -> Result<(), SceneError> {
            if robots.contains(&name) || extra_robot_index(name, s.robots.len()).is_some() {
                Ok(())
            } else {
                Err(self.invalid_event(
                    i,
                    format!(
                        "no robot named \"{name}\" (robots: {}, or robot{} and on with --robots); fix the name",
                        robots.join(", "),
                        s.robots.len()
                    ),
                ))
            }
        };
        for (i, e) in s.events.iter().enumerate() {
            for name in robots_named_by(e) {
                known_robot(i, name)?;
            }
            match &e.when {
                TriggerSpec::At(t) if !(*t >= 0.0 && t.is_finite()) => {
                    return Err(
                        self.invalid_event(i, format!("At needs a time >= 0 seconds, found {t}"))
                    );
                }
                TriggerSpec::Every(t) if !(*t > 0.0 && t.is_finite()) => {
                    return Err(self
                        .invalid_event(i, format!("Every needs a period > 0 seconds, found {t}")));
                }
                TriggerSpec::Coverage(c) if !(*c > 0.0 && *c <= 1.0) => {
                    return Err(self
                        .invalid_event(i, format!("Coverage is a fraction in (0, 1], found {c}")));
                }
                TriggerSpec::Reached { tolerance_m, .. } if !(*tolerance_m > 0.0) => {
                    return Err(self.invalid_event(
                        i,
                        format!("Reached needs tolerance_m > 0, found {tolerance_m}"),
                    ));
                }
                TriggerSpec::Blocked { for_secs, .. }
                    if !(*for_secs >= 0.0 && for_secs.is_finite()) =>
                {
                    return Err(self.invalid_event(
                        i,
                        format!("Blocked needs for_secs >= 0, found {for_secs}"),
                    ));
                }
                _ => {}
            }
            for a in &e.then {
                let door = |name: &String| {
                    if s.doors.iter().any(|d| &d.name == name) {
                        Ok(())
                    } else {
                        Err(self.invalid_event(i, format!(
                            "no door named \"{name}\" (doors: {}); declare it in `doors: [...]` or fix the name",
                            s.doors.iter().map(|d| d.name.as_str()).collect::<Vec<_>>().join(", ")
                        )))
                    }
                };
                match a {
                    ActionSpec::Spawn(spec) => {
                        self.validate_robot(spec, &format!("spawned robot \"{}\"", spec.name))?
                    }
                    ActionSpec::Goal { x, y, .. }
                        if !(f64::from(x.abs()) <= MAX_COORDINATE_M
                            && f64::from(y.abs()) <= MAX_COORDINATE_M) =>
                    {
                        return Err(self.invalid_event(
                            i,
                            format!("Goal needs finite coordinates within {MAX_COORDINATE_M} m"),
                        ));
                    }
                    ActionSpec::Waypoints { points, .. } if points.is_empty() => {
                        return Err(
                            self.invalid_event(i, "Waypoints needs at least one point".into())
                        );
                    }
                    ActionSpec::Waypoints { points, .. } => {
                        let at = self.event_line(i);
                        self.check_points(None, &format!("event {i}: a waypoint"), points)
                            .map_err(|e| with_line(e, at))?;
                    }
                    ActionSpec::OpenDoor(name) | ActionSpec::CloseDoor(name) => door(name)?,
                    ActionSpec::MoveObstacle { name, .. }
                        if !s.obstacles.iter().any(|o| &o.name == name) =>
                    {
                        return Err(self.invalid_event(i, format!(
                            "no obstacle named \"{name}\"; declare it in `obstacles: [...]` or fix the name"
                        )));
                    }
                    ActionSpec::MoveObstacle { to, .. } => {
                        let at = self.event_line(i);
                        let points = [(to.x, to.y), (to.theta_deg, 0.0)];
                        self.check_points(None, &format!("event {i}: MoveObstacle"), &points)
                            .map_err(|e| with_line(e, at))?;
                    }
                    ActionSpec::SetMaxSpeed { mps, .. } if !(*mps > 0.0) => {
                        return Err(self
                            .invalid_event(i, format!("SetMaxSpeed needs mps > 0, found {mps}")));
                    }
                    ActionSpec::SetInflation(m) if !(*m >= 0.0 && m.is_finite()) => {
                        return Err(self.invalid_event(
                            i,
                            format!("SetInflation needs metres >= 0, found {m}"),
                        ));
                    }
                    ActionSpec::SetStopAtCoverage(Some(c)) if !(*c > 0.0 && *c <= 1.0) => {
                        return Err(self.invalid_event(
                            i,
                            format!("SetStopAtCoverage is a fraction in (0, 1], found {c}"),
                        ));
                    }
                    ActionSpec::End(outcome) if outcome.trim().is_empty() => {
                        return Err(self.invalid_event(i, "End needs an outcome text".into()));
                    }
                    _ => {}
                }
            }
        }
        Ok(())
    }

    /// The robots the events name, as (event index, robot name), in event order.
    fn event_robot_references(&self) -> Vec<(usize, &str)> {
        let events = self.scene.events.iter().enumerate();
        events
            .flat_map(|(i, e)| robots_named_by(e).into_iter().map(move |name| (i, name)))
            .collect()
    }

    /// The fewest robots a run needs for every robot the events name: the scene's, or more
    /// when an event names one that only `--robots N` adds (robot5 needs 6).
    pub fn robots_events_need(&self) -> usize {
        let scene_robots = self.scene.robots.len();
        self.event_robot_references()
            .into_iter()
            .filter_map(|(_, name)| extra_robot_index(name, scene_robots))
            .map(|k| k + 1)
            .fold(scene_robots, usize::max)
    }

    /// Checks that every robot the events name is in a run with the robots `run_robots` (the
    /// scene's, less those `--robots N` left out, plus those it added) or spawned by an event:
    /// a scene may name a robot that only `--robots N` adds, such as "robot5", and a run with
    /// too few robots for it is refused before it starts, naming the event and the fix.
    pub fn check_event_robots(&self, run_robots: &[&str]) -> Result<(), SceneError> {
        let spawned = self
            .scene
            .events
            .iter()
            .flat_map(|e| &e.then)
            .filter_map(|a| match a {
                ActionSpec::Spawn(spec) => Some(spec.name.as_str()),
                _ => None,
            });
        let known: Vec<&str> = run_robots.iter().copied().chain(spawned).collect();
        for (i, name) in self.event_robot_references() {
            if known.contains(&name) {
                continue;
            }
            let needs = match extra_robot_index(name, self.scene.robots.len()) {
                Some(k) => format!("run it with --robots {} or more", k + 1),
                None => "run it with more robots (--robots) or fix the name".into(),
            };
            return Err(self.invalid_event(
                i,
                format!(
                    "names robot \"{name}\", which this run of {} robots does not have; {needs}",
                    run_robots.len()
                ),
            ));
        }
        Ok(())
    }
}
