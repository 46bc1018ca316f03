//! The rhai host: compiles the scene's scripts at load (syntax errors name the file and line),
//! runs them sandboxed and deterministic, and turns the action functions they call into
//! [`ActionSpec`]s.
//!
//! Sandbox: rhai has no file, network, time or random functions of its own here (`no_time`,
//! `no_module` and no registered I/O); `eval` is disabled; every run is limited to
//! [`MAX_OPERATIONS`] operations, [`MAX_CALL_LEVELS`] nested calls, and bounded strings, arrays
//! and maps, so an endless loop ends with an error naming the script's line.

use rhai::{AST, Dynamic, Engine, EvalAltResult, Map, Position, Scope};
use rove_engine::math::Real;
use rove_engine::scene::{ActionSpec, PoseSpec, RobotSpec};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

/// Operations one script run may take before it is stopped.
pub const MAX_OPERATIONS: u64 = 1_000_000;
/// Deepest nesting of function calls.
pub const MAX_CALL_LEVELS: usize = 32;
/// Longest string, characters.
pub const MAX_STRING_SIZE: usize = 10_000;
/// Largest array or map, items.
pub const MAX_COLLECTION_SIZE: usize = 10_000;

/// A script that failed while running (or returned the wrong type).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}:{line}: script error: {message}", file.display())]
pub struct ScriptError {
    /// The file of the failing statement (the scene file for inline scripts).
    pub file: PathBuf,
    /// Its 1-based line in that file.
    pub line: usize,
    /// What went wrong.
    pub message: String,
}

/// Where a script's text lives, to turn rhai's positions into `file:line`.
#[derive(Clone, Debug, PartialEq)]
pub struct ScriptOrigin {
    /// The file the text is in (the scene, or the script file).
    pub file: PathBuf,
    /// Line of the file on which the script's first line is, 1-based.
    pub first_line: usize,
}

impl ScriptOrigin {
    /// An error at a rhai position in the script (its first line when the position is none).
    pub fn error(&self, position: Position, message: String) -> ScriptError {
        ScriptError {
            file: self.file.clone(),
            line: self.first_line + position.line().unwrap_or(1) - 1,
            message,
        }
    }

    /// The origin of a script written inline in a scene: the line its text starts on, found
    /// by its first non-empty line (write multi-line scripts as raw strings `r#"..."#` so the
    /// lines match the file's).
    pub fn inline(scene_path: &Path, scene_text: &str, script: &str, fallback_line: usize) -> Self {
        let first = script
            .lines()
            .enumerate()
            .find(|(_, l)| !l.trim().is_empty())
            .map(|(k, l)| (k, l.trim()));
        let found = first.and_then(|(k, line)| {
            let escaped = line.replace('\\', "\\\\").replace('"', "\\\"");
            rove_engine::scene::line_of(scene_text, line)
                .or_else(|| rove_engine::scene::line_of(scene_text, &escaped))
                .map(|at| at.saturating_sub(k).max(1))
        });
        Self {
            file: scene_path.to_path_buf(),
            first_line: found.unwrap_or(fallback_line),
        }
    }
}

/// What a script sees: the run's state at the start of the tick (read only).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct WorldView {
    /// Simulated time, seconds.
    pub time_secs: f64,
    /// Tick counter.
    pub tick: u64,
    /// Union coverage of the robots' maps, 0..1 (0 while nothing measures it).
    pub coverage: f64,
    /// The robots, in index order.
    pub robots: Vec<RobotView>,
    /// Doors and whether each is open.
    pub doors: Vec<(String, bool)>,
    /// Obstacles and their poses.
    pub obstacles: Vec<(String, rove_engine::math::Pose2)>,
}

/// One robot as scripts and triggers see it (ground truth: events are the experimenter's, not
/// the robot's).
#[derive(Clone, Debug, PartialEq)]
pub struct RobotView {
    /// Name.
    pub name: String,
    /// True pose.
    pub pose: rove_engine::math::Pose2,
    /// Stopped by contact on the last tick.
    pub blocked: bool,
    /// How long it has been blocked in a row, seconds.
    pub blocked_secs: f64,
}

impl WorldView {
    /// The robot named `name`.
    pub fn robot(&self, name: &str) -> Option<&RobotView> {
        self.robots.iter().find(|r| r.name == name)
    }

    fn to_scope(&self) -> Scope<'static> {
        let mut scope = Scope::new();
        scope.push_constant("time", self.time_secs);
        scope.push_constant("tick", self.tick as i64);
        scope.push_constant("coverage", self.coverage);
        let mut robots = Map::new();
        for r in &self.robots {
            let mut m = Map::new();
            m.insert("x".into(), Dynamic::from_float(r.pose.x as f64));
            m.insert("y".into(), Dynamic::from_float(r.pose.y as f64));
            m.insert(
                "theta_deg".into(),
                Dynamic::from_float((r.pose.theta as f64).to_degrees()),
            );
            m.insert("blocked".into(), Dynamic::from_bool(r.blocked));
            m.insert("blocked_secs".into(), Dynamic::from_float(r.blocked_secs));
            robots.insert(r.name.as_str().into(), Dynamic::from_map(m));
        }
        scope.push_constant("robots", robots);
        let doors: Map = self
            .doors
            .iter()
            .map(|(n, open)| (n.as_str().into(), Dynamic::from_bool(*open)))
            .collect();
        scope.push_constant("doors", doors);
        let obstacles: Map = self
            .obstacles
            .iter()
            .map(|(n, p)| {
                let mut m = Map::new();
                m.insert("x".into(), Dynamic::from_float(p.x as f64));
                m.insert("y".into(), Dynamic::from_float(p.y as f64));
                m.insert(
                    "theta_deg".into(),
                    Dynamic::from_float((p.theta as f64).to_degrees()),
                );
                (n.as_str().into(), Dynamic::from_map(m))
            })
            .collect();
        scope.push_constant("obstacles", obstacles);
        scope
    }
}

/// Handle of a compiled script in a [`ScriptHost`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ScriptId(usize);

struct Compiled {
    ast: AST,
    origin: ScriptOrigin,
    /// The script's own `state` map, kept between runs.
    state: Map,
}

/// The names scripts may refer to; robots change as robots are spawned and removed.
#[derive(Default)]
struct Known {
    robots: Vec<String>,
    doors: Vec<String>,
    obstacles: Vec<String>,
    templates: Vec<RobotSpec>,
}

/// The rhai engine and the compiled scripts of a scene.
pub struct ScriptHost {
    engine: Engine,
    scripts: Vec<Compiled>,
    queue: Arc<Mutex<Vec<ActionSpec>>>,
    known: Arc<Mutex<Known>>,
}

impl std::fmt::Debug for ScriptHost {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ScriptHost")
            .field("scripts", &self.scripts.len())
            .finish()
    }
}

fn runtime_error(message: String) -> Box<EvalAltResult> {
    EvalAltResult::ErrorRuntime(message.into(), Position::NONE).into()
}

fn number(value: &Dynamic, what: &str) -> Result<f64, Box<EvalAltResult>> {
    value
        .as_float()
        .ok()
        .or_else(|| value.as_int().ok().map(|i| i as f64))
        .filter(|v| v.is_finite())
        .ok_or_else(|| {
            runtime_error(format!(
                "{what} must be a number, found {}",
                value.type_name()
            ))
        })
}

/// A coordinate or angle a script passes: a finite number within
/// [`rove_engine::scene::MAX_COORDINATE_M`], as the scene's own coordinates (a far-away obstacle
/// would make the world's bounds, and the grids over them, huge).
fn coordinate(value: &Dynamic, what: &str) -> Result<f64, Box<EvalAltResult>> {
    let limit = rove_engine::scene::MAX_COORDINATE_M;
    let v = number(value, what)?;
    if v.abs() <= limit {
        Ok(v)
    } else {
        Err(runtime_error(format!(
            "{what} must be within {limit}, found {v}"
        )))
    }
}

/// The innermost error of a chain of function calls, and the best position for it.
fn innermost(err: &EvalAltResult) -> (String, Position) {
    match err {
        EvalAltResult::ErrorInFunctionCall(_, _, inner, pos) => {
            let (message, inner_pos) = innermost(inner);
            (message, if inner_pos.is_none() { *pos } else { inner_pos })
        }
        other => {
            let pos = other.position();
            let mut message = other.to_string();
            // Display appends " (line L, position P)"; the caller names the line itself.
            if !pos.is_none()
                && let Some(at) = message.rfind(" (line ")
            {
                message.truncate(at);
            }
            (message, pos)
        }
    }
}

impl ScriptHost {
    /// A host knowing the scene's doors, obstacles and robots (`templates`, the robots that
    /// `spawn` may copy: the scene's and the spawned ones).
    pub fn new(doors: Vec<String>, obstacles: Vec<String>, templates: Vec<RobotSpec>) -> Self {
        let queue: Arc<Mutex<Vec<ActionSpec>>> = Arc::default();
        let known = Arc::new(Mutex::new(Known {
            robots: templates.iter().map(|t| t.name.clone()).collect(),
            doors,
            obstacles,
            templates,
        }));
        let mut engine = Engine::new();
        engine
            .set_max_operations(MAX_OPERATIONS)
            .set_max_call_levels(MAX_CALL_LEVELS)
            .set_max_expr_depths(64, 32)
            .set_max_string_size(MAX_STRING_SIZE)
            .set_max_array_size(MAX_COLLECTION_SIZE)
            .set_max_map_size(MAX_COLLECTION_SIZE)
            .set_max_variables(1_000)
            .set_max_functions(1_000);
        engine.disable_symbol("eval");
        engine.on_print(|text| eprintln!("script: {text}"));
        engine.on_debug(|text, _, pos| eprintln!("script (line {pos}): {text}"));
        Self::register_actions(&mut engine, &queue, &known);
        Self {
            engine,
            scripts: Vec::new(),
            queue,
            known,
        }
    }

    fn register_actions(
        engine: &mut Engine,
        queue: &Arc<Mutex<Vec<ActionSpec>>>,
        known: &Arc<Mutex<Known>>,
    ) {
        type Res = Result<(), Box<EvalAltResult>>;
        let push = {
            let queue = queue.clone();
            move |a: ActionSpec| {
                queue
                    .lock()
                    .expect("the action queue is never poisoned: pushes cannot panic")
                    .push(a);
            }
        };
        let check = {
            let known = known.clone();
            move |kind: &str, name: &str| -> Res {
                let k = known
                    .lock()
                    .expect("the name list is never poisoned: reads cannot panic");
                let list = match kind {
                    "robot" => &k.robots,
                    "door" => &k.doors,
                    _ => &k.obstacles,
                };
                if list.iter().any(|n| n == name) {
                    Ok(())
                } else {
                    Err(runtime_error(format!(
                        "no {kind} named \"{name}\" (known: {})",
                        list.join(", ")
                    )))
                }
            }
        };
        macro_rules! with {
            ($($v:ident),*) => { ($( $v.clone() ),*) };
        }
        {
            let (push, check) = with!(push, check);
            engine.register_fn("open_door", move |name: &str| -> Res {
                check("door", name)?;
                push(ActionSpec::OpenDoor(name.into()));
                Ok(())
            });
        }
        {
            let (push, check) = with!(push, check);
            engine.register_fn("close_door", move |name: &str| -> Res {
                check("door", name)?;
                push(ActionSpec::CloseDoor(name.into()));
                Ok(())
            });
        }
        {
            let (push, check) = with!(push, check);
            engine.register_fn(
                "move_obstacle",
                move |name: &str, x: Dynamic, y: Dynamic, theta_deg: Dynamic| -> Res {
                    check("obstacle", name)?;
                    push(ActionSpec::MoveObstacle {
                        name: name.into(),
                        to: PoseSpec {
                            x: coordinate(&x, "x")? as Real,
                            y: coordinate(&y, "y")? as Real,
                            theta_deg: coordinate(&theta_deg, "theta_deg")? as Real,
                        },
                    });
                    Ok(())
                },
            );
        }
        {
            let (push, check) = with!(push, check);
            engine.register_fn("goal", move |robot: &str, x: Dynamic, y: Dynamic| -> Res {
                check("robot", robot)?;
                push(ActionSpec::Goal {
                    robot: robot.into(),
                    x: coordinate(&x, "x")? as Real,
                    y: coordinate(&y, "y")? as Real,
                });
                Ok(())
            });
        }
        {
            let (push, check) = with!(push, check);
            engine.register_fn(
                "waypoints",
                move |robot: &str, points: rhai::Array| -> Res {
                    check("robot", robot)?;
                    let mut out = Vec::with_capacity(points.len());
                    for p in &points {
                        let pair = p
                            .clone()
                            .into_array()
                            .ok()
                            .filter(|a| a.len() == 2)
                            .ok_or_else(|| {
                                runtime_error("waypoints takes an array of [x, y] pairs".into())
                            })?;
                        out.push((
                            coordinate(&pair[0], "x")? as Real,
                            coordinate(&pair[1], "y")? as Real,
                        ));
                    }
                    if out.is_empty() {
                        return Err(runtime_error("waypoints needs at least one point".into()));
                    }
                    push(ActionSpec::Waypoints {
                        robot: robot.into(),
                        points: out,
                    });
                    Ok(())
                },
            );
        }
        {
            let (push, check) = with!(push, check);
            engine.register_fn("remove_robot", move |robot: &str| -> Res {
                check("robot", robot)?;
                push(ActionSpec::Remove(robot.into()));
                Ok(())
            });
        }
        {
            let (push, check) = with!(push, check);
            engine.register_fn("set_max_speed", move |robot: &str, mps: Dynamic| -> Res {
                check("robot", robot)?;
                let mps = number(&mps, "mps")?;
                if mps <= 0.0 {
                    return Err(runtime_error(format!(
                        "set_max_speed needs mps > 0, found {mps}"
                    )));
                }
                push(ActionSpec::SetMaxSpeed {
                    robot: robot.into(),
                    mps: mps as Real,
                });
                Ok(())
            });
        }
        {
            let push = push.clone();
            engine.register_fn("set_inflation", move |m: Dynamic| -> Res {
                let m = number(&m, "metres")?;
                if m < 0.0 {
                    return Err(runtime_error(format!(
                        "set_inflation needs metres >= 0, found {m}"
                    )));
                }
                push(ActionSpec::SetInflation(m as Real));
                Ok(())
            });
        }
        {
            let push = push.clone();
            engine.register_fn("set_stop_at_coverage", move |c: Dynamic| -> Res {
                let c = number(&c, "fraction")?;
                if !(c > 0.0 && c <= 1.0) {
                    return Err(runtime_error(format!(
                        "set_stop_at_coverage takes a fraction in (0, 1], found {c}"
                    )));
                }
                push(ActionSpec::SetStopAtCoverage(Some(c)));
                Ok(())
            });
        }
        {
            let push = push.clone();
            engine.register_fn("end", move |outcome: &str| -> Res {
                if outcome.trim().is_empty() {
                    return Err(runtime_error("end needs an outcome text".into()));
                }
                push(ActionSpec::End(outcome.into()));
                Ok(())
            });
        }
        {
            let push = push.clone();
            let known = known.clone();
            engine.register_fn(
                "spawn_robot",
                move |template: &str,
                      name: &str,
                      x: Dynamic,
                      y: Dynamic,
                      theta_deg: Dynamic|
                      -> Res {
                    let k = known
                        .lock()
                        .expect("the name list is never poisoned: reads cannot panic");
                    let Some(t) = k.templates.iter().find(|t| t.name == template) else {
                        return Err(runtime_error(format!(
                            "spawn_robot: no robot named \"{template}\" to copy"
                        )));
                    };
                    if k.templates.iter().any(|t| t.name == name)
                        || name.is_empty()
                        || !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
                    {
                        return Err(runtime_error(format!(
                            "spawn_robot: \"{name}\" is in use or not a name (letters, digits, _)"
                        )));
                    }
                    let mut spec = t.clone();
                    spec.name = name.into();
                    spec.waypoints.clear();
                    spec.start = PoseSpec {
                        x: coordinate(&x, "x")? as Real,
                        y: coordinate(&y, "y")? as Real,
                        theta_deg: coordinate(&theta_deg, "theta_deg")? as Real,
                    };
                    drop(k);
                    push(ActionSpec::Spawn(spec));
                    Ok(())
                },
            );
        }
    }

    /// Compiles a script; a syntax error is a [`ScriptError`] at its `file:line`.
    pub fn compile(&mut self, source: &str, origin: ScriptOrigin) -> Result<ScriptId, ScriptError> {
        let ast = self
            .engine
            .compile(source)
            .map_err(|e| origin.error(e.1, format!("syntax: {}", e.0)))?;
        self.scripts.push(Compiled {
            ast,
            origin,
            state: Map::new(),
        });
        Ok(ScriptId(self.scripts.len() - 1))
    }

    /// Where a script is, for messages.
    pub fn origin(&self, id: ScriptId) -> &ScriptOrigin {
        &self.scripts[id.0].origin
    }

    /// Tells the host which robots exist now (the names action functions accept) and which
    /// robots `spawn` may copy.
    pub fn set_robots(&mut self, names: Vec<String>, templates: Vec<RobotSpec>) {
        let mut k = self
            .known
            .lock()
            .expect("the name list is never poisoned: reads cannot panic");
        k.robots = names;
        k.templates = templates;
    }

    fn run(&mut self, id: ScriptId, view: &WorldView) -> Result<Dynamic, ScriptError> {
        self.queue
            .lock()
            .expect("the action queue is never poisoned: pushes cannot panic")
            .clear();
        let script = &mut self.scripts[id.0];
        let mut scope = view.to_scope();
        scope.push("state", std::mem::take(&mut script.state));
        let result = self
            .engine
            .eval_ast_with_scope::<Dynamic>(&mut scope, &script.ast);
        script.state = scope.get_value::<Map>("state").unwrap_or_default();
        result.map_err(|e| {
            let (message, pos) = innermost(&e);
            let message = if matches!(*e, EvalAltResult::ErrorTooManyOperations(_))
                || message.contains("Too many operations")
            {
                format!("{message} (more than {MAX_OPERATIONS}; an endless loop?)")
            } else {
                message
            };
            script.origin.error(pos, message)
        })
    }

    fn take_actions(&self) -> Vec<ActionSpec> {
        std::mem::take(
            &mut *self
                .queue
                .lock()
                .expect("the action queue is never poisoned: pushes cannot panic"),
        )
    }

    /// Runs a condition script: it must return a bool and call no action function.
    pub fn condition(&mut self, id: ScriptId, view: &WorldView) -> Result<bool, ScriptError> {
        let value = self.run(id, view)?;
        let origin = self.scripts[id.0].origin.clone();
        if !self.take_actions().is_empty() {
            return Err(origin.error(Position::NONE, "a condition script may not call action functions; put them in the event's `then: [Script(...)]`".into()));
        }
        value.as_bool().map_err(|type_name| {
            origin.error(
                Position::NONE,
                format!("a condition script must return true or false, it returned {type_name}"),
            )
        })
    }

    /// Runs an action script; returns the actions it called, in order.
    pub fn actions(
        &mut self,
        id: ScriptId,
        view: &WorldView,
    ) -> Result<Vec<ActionSpec>, ScriptError> {
        let _value = self.run(id, view)?;
        Ok(self.take_actions())
    }
}
