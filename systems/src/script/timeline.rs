//! The timeline: the scene's events, their triggers checked once per tick against a
//! [`WorldView`], and the actions of the events that fire. Plain Rust, no ECS: the adapter in
//! [`super::system`] builds the view and applies the actions.

use super::host::{ScriptError, ScriptHost, ScriptId, ScriptOrigin, WorldView};
use rove_engine::math::{Real, Vec2};
use rove_engine::scene::{ActionSpec, LoadedScene, RobotSpec, SceneError, TriggerSpec};
use std::path::Path;

/// Slack on time comparisons, seconds (ticks are multiples of `dt_secs` in floating point).
const TIME_EPS_SECS: f64 = 1e-9;

enum Trigger {
    At(f64),
    Tick(u64),
    Every(f64),
    Coverage(f64),
    Reached {
        robot: String,
        at_m: Vec2,
        tolerance_m: Real,
    },
    Blocked {
        robot: String,
        for_secs: f64,
    },
    Script(ScriptId),
}

enum Step {
    Act(ActionSpec),
    Script(ScriptId),
}

struct EventState {
    name: String,
    line: usize,
    trigger: Trigger,
    steps: Vec<Step>,
    repeat: bool,
    fired: bool,
    was_true: bool,
    next_every_secs: f64,
}

/// An event that fired this tick, with its actions (scripts already run).
#[derive(Clone, Debug, PartialEq)]
pub struct FiredEvent {
    /// The event's name.
    pub name: String,
    /// Line of the event in the scene file.
    pub line: usize,
    /// Its actions in order.
    pub actions: Vec<ActionSpec>,
}

/// The scene's events and the scripts they use.
pub struct Timeline {
    events: Vec<EventState>,
    /// The rhai host the scripts run in.
    pub host: ScriptHost,
}

impl std::fmt::Debug for Timeline {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Timeline")
            .field("events", &self.events.len())
            .finish()
    }
}

fn script_scene_error(e: ScriptError) -> SceneError {
    SceneError::Invalid {
        path: e.file,
        line: Some(e.line),
        message: format!("script: {}", e.message),
    }
}

fn load_script(
    loaded: &LoadedScene,
    host: &mut ScriptHost,
    inline: Option<&str>,
    file: Option<&Path>,
    event_line: usize,
) -> Result<ScriptId, SceneError> {
    let (source, origin) = match (inline, file) {
        (Some(text), _) => (
            text.to_string(),
            ScriptOrigin::inline(&loaded.path, &loaded.text, text, event_line),
        ),
        (None, Some(path)) => {
            let resolved = loaded.resolve(path);
            let text = std::fs::read_to_string(&resolved).map_err(|e| SceneError::Invalid {
                path: loaded.path.clone(),
                line: Some(event_line),
                message: format!(
                    "cannot read the script {}: {e}; script paths are relative to the scene file",
                    resolved.display()
                ),
            })?;
            (
                text,
                ScriptOrigin {
                    file: resolved,
                    first_line: 1,
                },
            )
        }
        (None, None) => unreachable!("a script step has a text or a file"),
    };
    host.compile(&source, origin).map_err(script_scene_error)
}

/// Every robot a scene may have: its own and those its events spawn.
pub fn all_robot_specs(loaded: &LoadedScene) -> Vec<RobotSpec> {
    let mut specs = loaded.scene.robots.clone();
    for e in &loaded.scene.events {
        for a in &e.then {
            if let ActionSpec::Spawn(spec) = a {
                specs.push(spec.clone());
            }
        }
    }
    specs
}

impl Timeline {
    /// The timeline of a validated scene; compiles every script (a syntax error is a
    /// [`SceneError`] naming the file and line).
    pub fn from_scene(loaded: &LoadedScene) -> Result<Self, SceneError> {
        let s = &loaded.scene;
        let mut host = ScriptHost::new(
            s.doors.iter().map(|d| d.name.clone()).collect(),
            s.obstacles.iter().map(|o| o.name.clone()).collect(),
            all_robot_specs(loaded),
        );
        let mut events = Vec::with_capacity(s.events.len());
        for (i, e) in s.events.iter().enumerate() {
            let line = loaded.event_line(i).unwrap_or(1);
            let trigger = match &e.when {
                TriggerSpec::At(t) => Trigger::At(*t),
                TriggerSpec::Tick(n) => Trigger::Tick(*n),
                TriggerSpec::Every(p) => Trigger::Every(*p),
                TriggerSpec::Coverage(c) => Trigger::Coverage(*c),
                TriggerSpec::Reached {
                    robot,
                    x,
                    y,
                    tolerance_m,
                } => Trigger::Reached {
                    robot: robot.clone(),
                    at_m: Vec2::new(*x, *y),
                    tolerance_m: *tolerance_m,
                },
                TriggerSpec::Blocked { robot, for_secs } => Trigger::Blocked {
                    robot: robot.clone(),
                    for_secs: *for_secs,
                },
                TriggerSpec::Script(text) => {
                    Trigger::Script(load_script(loaded, &mut host, Some(text), None, line)?)
                }
                TriggerSpec::ScriptFile(path) => {
                    Trigger::Script(load_script(loaded, &mut host, None, Some(path), line)?)
                }
            };
            let mut steps = Vec::with_capacity(e.then.len());
            for a in &e.then {
                steps.push(match a {
                    ActionSpec::Script(text) => {
                        Step::Script(load_script(loaded, &mut host, Some(text), None, line)?)
                    }
                    ActionSpec::ScriptFile(path) => {
                        Step::Script(load_script(loaded, &mut host, None, Some(path), line)?)
                    }
                    other => Step::Act(other.clone()),
                });
            }
            let next_every_secs = match trigger {
                Trigger::Every(p) => p,
                _ => 0.0,
            };
            events.push(EventState {
                name: if e.name.is_empty() {
                    format!("event{i}")
                } else {
                    e.name.clone()
                },
                line,
                trigger,
                steps,
                repeat: e.repeat,
                fired: false,
                was_true: false,
                next_every_secs,
            });
        }
        Ok(Self { events, host })
    }

    /// True when the scene has no events.
    pub fn is_empty(&self) -> bool {
        self.events.is_empty()
    }

    /// Checks every event against `view` (in scene order) and returns those that fire now,
    /// with their actions. An event fires once, the first tick its trigger holds; with
    /// `repeat` it fires again each time its trigger turns true after being false; `Every`
    /// fires at each multiple of its period.
    pub fn step(&mut self, view: &WorldView) -> Result<Vec<FiredEvent>, ScriptError> {
        let mut fired = Vec::new();
        for k in 0..self.events.len() {
            let event = &mut self.events[k];
            if event.fired && !event.repeat && !matches!(event.trigger, Trigger::Every(_)) {
                continue;
            }
            let now = view.time_secs;
            let holds = match &event.trigger {
                Trigger::At(t) => now >= t - TIME_EPS_SECS,
                Trigger::Tick(n) => view.tick >= *n,
                Trigger::Every(period) => {
                    if now >= event.next_every_secs - TIME_EPS_SECS {
                        while event.next_every_secs <= now + TIME_EPS_SECS {
                            event.next_every_secs += period;
                        }
                        true
                    } else {
                        false
                    }
                }
                Trigger::Coverage(c) => view.coverage >= *c,
                Trigger::Reached {
                    robot,
                    at_m,
                    tolerance_m,
                } => view
                    .robot(robot)
                    .is_some_and(|r| (r.pose.translation() - *at_m).length() <= *tolerance_m),
                Trigger::Blocked { robot, for_secs } => view
                    .robot(robot)
                    .is_some_and(|r| r.blocked && r.blocked_secs >= for_secs - TIME_EPS_SECS),
                Trigger::Script(id) => self.host.condition(*id, view)?,
            };
            let event = &mut self.events[k];
            let edge = match event.trigger {
                Trigger::Every(_) => holds,
                _ => holds && (!event.fired || (event.repeat && !event.was_true)),
            };
            event.was_true = holds;
            if !edge {
                continue;
            }
            event.fired = true;
            let mut actions = Vec::new();
            let steps: Vec<Result<ActionSpec, ScriptId>> = event
                .steps
                .iter()
                .map(|s| match s {
                    Step::Act(a) => Ok(a.clone()),
                    Step::Script(id) => Err(*id),
                })
                .collect();
            let (name, line) = (event.name.clone(), event.line);
            for step in steps {
                match step {
                    Ok(a) => actions.push(a),
                    Err(id) => actions.extend(self.host.actions(id, view)?),
                }
            }
            fired.push(FiredEvent {
                name,
                line,
                actions,
            });
        }
        Ok(fired)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::script::host::RobotView;
    use rove_engine::math::Pose2;

    fn scene(events: &str) -> LoadedScene {
        let text = format!(
            r#"Scene(
    name: "t",
    world: Geometry(walls: [Polyline(points: [(-5, -5), (5, -5), (5, 5), (-5, 5)], closed: true)]),
    doors: [Door(name: "d1", walls: [Segment((0, -5), (0, 5))])],
    robots: [Robot(name: "a", start: (x: -2, y: 0))],
    events: [
{events}
    ],
)"#
        );
        match LoadedScene::from_text(Path::new("t.ron"), text) {
            Ok(l) => l,
            Err(e) => panic!("test scene: {e}"),
        }
    }

    fn view(time_secs: f64, tick: u64) -> WorldView {
        WorldView {
            time_secs,
            tick,
            coverage: 0.0,
            robots: vec![RobotView {
                name: "a".into(),
                pose: Pose2::new(-2.0, 0.0, 0.0),
                blocked: false,
                blocked_secs: 0.0,
            }],
            doors: vec![("d1".into(), false)],
            obstacles: vec![],
        }
    }

    fn timeline(events: &str) -> Timeline {
        match Timeline::from_scene(&scene(events)) {
            Ok(t) => t,
            Err(e) => panic!("timeline: {e}"),
        }
    }

    fn names(fired: &[FiredEvent]) -> Vec<&str> {
        fired.iter().map(|f| f.name.as_str()).collect()
    }

    #[test]
    fn time_and_tick_triggers_fire_once() {
        let mut t = timeline(
            r#"Event(name: "open", when: At(1.0), then: [OpenDoor("d1")]),
               Event(name: "t3", when: Tick(3), then: [End("done")]),"#,
        );
        let mut log = Vec::new();
        for tick in 0..100u64 {
            let fired = t.step(&view(tick as f64 * 0.025, tick)).expect("runs");
            for f in fired {
                log.push((tick, f.name, f.actions));
            }
        }
        assert_eq!(log.len(), 2, "{log:?}");
        assert_eq!(log[0].0, 3);
        assert_eq!(log[0].2, vec![ActionSpec::End("done".into())]);
        assert_eq!(log[1].0, 40, "t = 1.0 s is tick 40 at 0.025 s");
        assert_eq!(log[1].2, vec![ActionSpec::OpenDoor("d1".into())]);
    }

    #[test]
    fn every_repeats_and_conditions_fire_on_rising_edges_with_repeat() {
        let mut t = timeline(
            r#"Event(name: "tick", when: Every(0.5), then: [End("x")]),
               Event(name: "cov", when: Coverage(0.5), repeat: true, then: [End("y")]),
               Event(name: "once", when: Coverage(0.5), then: [End("z")]),"#,
        );
        let mut every = 0;
        let mut cov = 0;
        let mut once = 0;
        for tick in 0..200u64 {
            let mut v = view(tick as f64 * 0.025, tick);
            // Coverage goes above 0.5 twice: ticks 10..20 and 50..60.
            v.coverage = if (10..20).contains(&tick) || (50..60).contains(&tick) {
                0.6
            } else {
                0.1
            };
            for f in t.step(&v).expect("runs") {
                match f.name.as_str() {
                    "tick" => every += 1,
                    "cov" => cov += 1,
                    "once" => once += 1,
                    other => panic!("unexpected {other}"),
                }
            }
        }
        assert_eq!(every, 9, "0.5, 1.0, ..., 4.5 s within 5 s");
        assert_eq!(cov, 2, "repeat fires on each rising edge");
        assert_eq!(once, 1);
    }

    #[test]
    fn reached_and_blocked_read_the_view() {
        let mut t = timeline(
            r#"Event(name: "there", when: Reached(robot: "a", x: 1, y: 0, tolerance_m: 0.5), then: [OpenDoor("d1")]),
               Event(name: "stuck", when: Blocked(robot: "a", for_secs: 1.0), then: [End("stuck")]),"#,
        );
        let mut v = view(0.0, 0);
        assert!(t.step(&v).expect("runs").is_empty());
        v.robots[0].pose = Pose2::new(0.7, 0.1, 0.0);
        assert_eq!(names(&t.step(&v).expect("runs")), ["there"]);
        v.robots[0].blocked = true;
        v.robots[0].blocked_secs = 0.5;
        assert!(t.step(&v).expect("runs").is_empty());
        v.robots[0].blocked_secs = 1.0;
        assert_eq!(names(&t.step(&v).expect("runs")), ["stuck"]);
    }

    #[test]
    fn scripts_see_the_view_keep_state_and_return_actions() {
        let mut t = timeline(
            r##"Event(name: "s", when: Script("time >= 1.0 && !doors.d1 && robots.a.x < 0"), then: [Script(r#"
                state.n = (state.n ?? 0) + 1;
                open_door("d1");
                goal("a", 3, 0.5);
                if state.n > 0 { end("scripted " + state.n) }
            "#)]),"##,
        );
        assert!(t.step(&view(0.5, 20)).expect("runs").is_empty());
        let fired = t.step(&view(1.0, 40)).expect("runs");
        assert_eq!(
            fired[0].actions,
            vec![
                ActionSpec::OpenDoor("d1".into()),
                ActionSpec::Goal {
                    robot: "a".into(),
                    x: 3.0,
                    y: 0.5
                },
                ActionSpec::End("scripted 1".into()),
            ]
        );
    }

    #[test]
    fn an_endless_loop_is_stopped_with_its_scene_line() {
        let events = r##"Event(name: "spin", when: At(0.0), then: [Script(r#"
                let x = 0;
                loop { x += 1; }
            "#)]),"##;
        let loaded = scene(events);
        let loop_line = loaded
            .text
            .lines()
            .position(|l| l.contains("loop {"))
            .expect("the loop is in the scene")
            + 1;
        let mut t = Timeline::from_scene(&loaded).expect("compiles");
        let err = t.step(&view(0.0, 0)).expect_err("the loop is stopped");
        assert_eq!(err.file, Path::new("t.ron"));
        assert_eq!(err.line, loop_line, "{err}");
        assert!(err.message.contains("Too many operations"), "{err}");
    }

    #[test]
    fn unknown_names_in_scripts_are_errors_at_their_line() {
        let mut t = timeline(
            r#"Event(name: "bad", when: At(0.0), then: [Script("open_door(\"nope\")")]),"#,
        );
        let err = t.step(&view(0.0, 0)).expect_err("no such door");
        assert!(err.message.contains("no door named \"nope\""), "{err}");
        assert!(err.line > 5, "the scene's line, not the script's: {err}");
    }

    #[test]
    fn a_syntax_error_is_a_scene_error_at_its_line() {
        let loaded = scene(r#"Event(when: At(1), then: [Script("open_door(\"d1\"")]),"#);
        let err = Timeline::from_scene(&loaded).expect_err("does not compile");
        let line = loaded
            .text
            .lines()
            .position(|l| l.contains("open_door"))
            .expect("there")
            + 1;
        let msg = err.to_string();
        assert!(msg.starts_with(&format!("t.ron:{line}:")), "{msg}");
    }

    #[test]
    fn scripts_have_no_eval_and_no_clock() {
        for (script, what) in [("eval(\"1\")", "eval"), ("timestamp()", "timestamp")] {
            let events = format!(
                r#"Event(when: At(0), then: [Script("{}")]),"#,
                script.replace('"', "\\\"")
            );
            let outcome = Timeline::from_scene(&scene(&events))
                .map_err(|e| e.to_string())
                .and_then(|mut t| t.step(&view(0.0, 0)).map(|_| ()).map_err(|e| e.to_string()));
            assert!(outcome.is_err(), "{what} must not be available");
        }
    }
}
