//! The PyO3 layer over [`Driver`]: argument and action conversion, NumPy observations, errors
//! as Python exceptions. The simulation steps with the GIL released.
//!
//! Observations are fresh NumPy arrays that own their memory: a scan is one `memcpy` of the
//! engine's `f32` ranges, a map is converted once to ROS `int8` values and the resulting buffer
//! is handed to NumPy as is (no second copy). Views into the engine's own buffers would need
//! `unsafe` and would change under the caller at the next step; a 1081-beam scan copies in
//! well under a microsecond.

use crate::driver::{Action, Driver, DriverConfig, DriverError, RosMap};
use numpy::{IntoPyArray, PyArray1, PyArrayMethods, PyReadonlyArray2};
use pyo3::exceptions::{PyOSError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};
use rove_engine::math::{Pose2, Real, Vec2};
use std::path::PathBuf;

pyo3::create_exception!(
    _rove,
    SceneError,
    PyValueError,
    "A scene that does not load or build; the message names its file and line, as `rove run`'s."
);

fn to_py_err(err: DriverError) -> PyErr {
    match err {
        DriverError::Scene(e) => SceneError::new_err(e.to_string()),
        DriverError::Invalid(message) => PyValueError::new_err(message),
        DriverError::Output(message) => PyOSError::new_err(message),
    }
}

/// A goal for the built-in planner and follower: the robot keeps it over the next steps
/// until it is reached (or no path is found), then resumes its own behaviour.
#[pyclass(module = "rove._rove", frozen, eq)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Goal {
    /// x, world metres.
    #[pyo3(get)]
    x: f64,
    /// y, world metres.
    #[pyo3(get)]
    y: f64,
}

#[pymethods]
impl Goal {
    #[new]
    fn new(x: f64, y: f64) -> Self {
        Self { x, y }
    }

    fn __repr__(&self) -> String {
        format!("Goal({:?}, {:?})", self.x, self.y)
    }
}

/// One robot's action from Python: `None`, `(v, omega)` (any sequence of two numbers) or a
/// `Goal`.
fn parse_action(obj: &Bound<'_, PyAny>, robot: &str) -> PyResult<Action> {
    if obj.is_none() {
        return Ok(Action::Own);
    }
    if let Ok(goal) = obj.cast::<Goal>() {
        let g = goal.get();
        return Action::Goal(Vec2::new(g.x as Real, g.y as Real))
            .checked()
            .map_err(|e| PyValueError::new_err(format!("robot {robot:?}: {e}")));
    }
    match obj.extract::<[f64; 2]>() {
        Ok([v, omega]) => Action::Velocity {
            v_mps: v as Real,
            omega_rps: omega as Real,
        }
        .checked()
        .map_err(|e| PyValueError::new_err(format!("robot {robot:?}: {e}"))),
        Err(_) => Err(PyValueError::new_err(format!(
            "robot {robot:?}: an action is None, (v, omega) or rove.Goal(x, y); got {}",
            obj.repr().map(|r| r.to_string()).unwrap_or_default()
        ))),
    }
}

/// True for something that reads as one action rather than one per robot.
fn is_single_action(obj: &Bound<'_, PyAny>) -> bool {
    obj.cast::<Goal>().is_ok() || obj.extract::<[f64; 2]>().is_ok()
}

/// A robot named by its name or its position in `robot_names`.
fn robot_position(driver: &Driver, robot: &Bound<'_, PyAny>) -> PyResult<usize> {
    if let Ok(name) = robot.extract::<String>() {
        return driver.robot_position(&name).map_err(to_py_err);
    }
    match robot.extract::<usize>() {
        Ok(k) if k < driver.robots().len() => Ok(k),
        _ => Err(PyValueError::new_err(format!(
            "robot {}: give a robot's name or its index below {}",
            robot.repr().map(|r| r.to_string()).unwrap_or_default(),
            driver.robots().len()
        ))),
    }
}

fn array_shape_error(robots: usize, shape: (usize, usize)) -> PyErr {
    PyValueError::new_err(format!(
        "an array of actions has shape (robots, 2) = ({robots}, 2), one (v, omega) per robot; got {shape:?}"
    ))
}

fn pose_array<'py>(py: Python<'py>, pose: Pose2) -> Bound<'py, PyArray1<f32>> {
    PyArray1::from_slice(py, &[pose.x, pose.y, pose.theta])
}

fn map_dict<'py>(py: Python<'py>, map: RosMap) -> PyResult<Bound<'py, PyDict>> {
    let dict = PyDict::new(py);
    let (h, w) = (map.height as usize, map.width as usize);
    dict.set_item("data", map.cells.into_pyarray(py).reshape([h, w])?)?;
    dict.set_item("origin", (map.origin_m.x as f64, map.origin_m.y as f64))?;
    dict.set_item("resolution", map.resolution_m as f64)?;
    Ok(dict)
}

/// A rove simulation driven from Python (see the package's docstring and README).
#[pyclass(module = "rove._rove")]
pub struct Sim {
    driver: Driver,
}

impl Sim {
    fn observations<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let out = PyDict::new(py);
        for (k, robot) in self.driver.robots().iter().enumerate() {
            let obs = PyDict::new(py);
            obs.set_item(
                "scan",
                PyArray1::from_slice(py, &self.driver.scan(k).ranges_m),
            )?;
            obs.set_item("pose", pose_array(py, self.driver.estimated_pose(k)))?;
            obs.set_item("odometry", pose_array(py, self.driver.odometry(k)))?;
            out.set_item(&robot.name, obs)?;
        }
        Ok(out)
    }

    /// The observations stacked across robots (in `robot_names` order): `scan` float32
    /// (robots, beams), `pose` and `odometry` float32 (robots, 3).
    fn stacked_observations<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let n = self.driver.robots().len();
        let beams = if n == 0 {
            0
        } else {
            self.driver.scan(0).ranges_m.len()
        };
        let mut scans: Vec<f32> = Vec::with_capacity(n * beams);
        let mut poses: Vec<f32> = Vec::with_capacity(n * 3);
        let mut odometry: Vec<f32> = Vec::with_capacity(n * 3);
        for k in 0..n {
            let ranges = &self.driver.scan(k).ranges_m;
            if ranges.len() != beams {
                return Err(PyValueError::new_err(format!(
                    "stacked observations need scans of one length; robot {:?} has {} beams, robot {:?} {beams} (before the first tick scans are empty)",
                    self.driver.robots()[k].name,
                    ranges.len(),
                    self.driver.robots()[0].name
                )));
            }
            scans.extend_from_slice(ranges);
            let p = self.driver.estimated_pose(k);
            poses.extend_from_slice(&[p.x, p.y, p.theta]);
            let o = self.driver.odometry(k);
            odometry.extend_from_slice(&[o.x, o.y, o.theta]);
        }
        let dict = PyDict::new(py);
        dict.set_item("scan", scans.into_pyarray(py).reshape([n, beams])?)?;
        dict.set_item("pose", poses.into_pyarray(py).reshape([n, 3])?)?;
        dict.set_item("odometry", odometry.into_pyarray(py).reshape([n, 3])?)?;
        Ok(dict)
    }

    /// Velocities for every robot from a float NumPy array of shape (robots, 2), if `actions`
    /// is a 2-D float array.
    fn array_actions(&self, actions: &Bound<'_, PyAny>) -> Option<PyResult<Vec<Action>>> {
        let rows: Vec<[f64; 2]> = if let Ok(a) = actions.extract::<PyReadonlyArray2<'_, f64>>() {
            let a = a.as_array();
            let n = self.driver.robots().len();
            if a.dim() != (n, 2) {
                return Some(Err(array_shape_error(n, a.dim())));
            }
            a.rows().into_iter().map(|r| [r[0], r[1]]).collect()
        } else if let Ok(a) = actions.extract::<PyReadonlyArray2<'_, f32>>() {
            let a = a.as_array();
            let n = self.driver.robots().len();
            if a.dim() != (n, 2) {
                return Some(Err(array_shape_error(n, a.dim())));
            }
            a.rows()
                .into_iter()
                .map(|r| [r[0] as f64, r[1] as f64])
                .collect()
        } else {
            return None;
        };
        Some(Ok(rows
            .into_iter()
            .map(|[v, omega]| Action::Velocity {
                v_mps: v as Real,
                omega_rps: omega as Real,
            })
            .collect()))
    }

    fn apply_actions(&mut self, actions: &Bound<'_, PyAny>) -> PyResult<()> {
        if actions.is_none() {
            return Ok(());
        }
        if let Some(parsed) = self.array_actions(actions) {
            return self.driver.set_actions(&parsed?).map_err(to_py_err);
        }
        let robots = self.driver.robots().to_vec();
        let mut parsed = vec![Action::Own; robots.len()];
        if let Ok(dict) = actions.cast::<PyDict>() {
            for (name, action) in dict.iter() {
                let name: String = name.extract().map_err(|_| {
                    PyValueError::new_err("actions: a dict's keys are robot names (str)")
                })?;
                let k = self.driver.robot_position(&name).map_err(to_py_err)?;
                parsed[k] = parse_action(&action, &name)?;
            }
        } else if robots.len() == 1 && is_single_action(actions) {
            parsed[0] = parse_action(actions, &robots[0].name)?;
        } else if actions.cast::<PyList>().is_ok() || actions.cast::<PyTuple>().is_ok() {
            let items: Vec<Bound<'_, PyAny>> = actions.try_iter()?.collect::<PyResult<_>>()?;
            if items.len() != robots.len() {
                return Err(PyValueError::new_err(format!(
                    "{} actions for {} robots {:?}; give one per robot (None for its own behaviour), or a dict by name",
                    items.len(),
                    robots.len(),
                    robots.iter().map(|r| &r.name).collect::<Vec<_>>()
                )));
            }
            for (k, item) in items.iter().enumerate() {
                parsed[k] = parse_action(item, &robots[k].name)?;
            }
        } else {
            return Err(PyValueError::new_err(format!(
                "actions: None, a dict by robot name, a list with one action per robot, or (with one robot) a single action; got {}",
                actions.repr().map(|r| r.to_string()).unwrap_or_default()
            )));
        }
        self.driver.set_actions(&parsed).map_err(to_py_err)
    }
}

#[pymethods]
impl Sim {
    #[new]
    #[pyo3(signature = (scene=None, robots=None, seed=1, strategy=None, threads=None, *, slam=true, duration_secs=None))]
    #[expect(clippy::too_many_arguments, reason = "the Python signature")]
    fn new(
        py: Python<'_>,
        scene: Option<PathBuf>,
        robots: Option<usize>,
        seed: Option<u64>,
        strategy: Option<String>,
        threads: Option<usize>,
        slam: bool,
        duration_secs: Option<f64>,
    ) -> PyResult<Self> {
        let driver = py
            .detach(|| {
                let config = DriverConfig::new(
                    scene.as_deref(),
                    robots,
                    seed,
                    strategy.as_deref(),
                    threads,
                    slam,
                    duration_secs,
                )?;
                Driver::new(config)
            })
            .map_err(to_py_err)?;
        Ok(Self { driver })
    }

    /// Builds the run again from the scene (with `seed` if given); returns the observations.
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<u64>) -> PyResult<Bound<'py, PyDict>> {
        let driver = &mut self.driver;
        py.detach(|| driver.reset(seed)).map_err(to_py_err)?;
        self.observations(py)
    }

    /// Applies `actions`, runs `ticks` ticks, returns the observations (by robot name, or
    /// stacked across robots with `stacked=True`, see `observe`).
    #[pyo3(signature = (actions=None, ticks=1, *, stacked=false))]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: Option<Bound<'py, PyAny>>,
        ticks: u64,
        stacked: bool,
    ) -> PyResult<Bound<'py, PyDict>> {
        if ticks == 0 {
            return Err(PyValueError::new_err(
                "ticks=0: a step runs at least one tick",
            ));
        }
        if let Some(actions) = actions {
            self.apply_actions(&actions)?;
        }
        let driver = &mut self.driver;
        py.detach(|| driver.step(ticks));
        if stacked {
            self.stacked_observations(py)
        } else {
            self.observations(py)
        }
    }

    /// Runs the robots' own behaviour until the run ends, `until_secs` or `until_coverage`.
    #[pyo3(signature = (until_secs=None, until_coverage=None))]
    fn run<'py>(
        &mut self,
        py: Python<'py>,
        until_secs: Option<f64>,
        until_coverage: Option<f64>,
    ) -> PyResult<Bound<'py, PyDict>> {
        for (name, value) in [
            ("until_secs", until_secs),
            ("until_coverage", until_coverage),
        ] {
            if value.is_some_and(|v| v.is_nan()) {
                return Err(PyValueError::new_err(format!("{name} is NaN")));
            }
        }
        let driver = &mut self.driver;
        py.detach(|| driver.run_until(until_secs, until_coverage));
        self.observations(py)
    }

    /// The observations: per robot name, `scan` (float32 ranges, inf for no return), `pose`
    /// (the robot's own estimate, float32 x, y, theta) and `odometry` (float32 x, y, theta).
    /// With `stacked=True`, one array each across robots in `robot_names` order: `scan`
    /// (robots, beams), `pose` and `odometry` (robots, 3).
    #[pyo3(signature = (*, stacked=false))]
    fn observe<'py>(&self, py: Python<'py>, stacked: bool) -> PyResult<Bound<'py, PyDict>> {
        if stacked {
            self.stacked_observations(py)
        } else {
            self.observations(py)
        }
    }

    /// The robot's latest scan ranges (float32, metres; inf for no return).
    fn scan<'py>(
        &self,
        py: Python<'py>,
        robot: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let k = robot_position(&self.driver, robot)?;
        Ok(PyArray1::from_slice(py, &self.driver.scan(k).ranges_m))
    }

    /// The robot's LiDAR: `{"beams", "angle_min_rad", "angle_max_rad", "range_min_m",
    /// "range_max_m", "rate_hz", "noise_std_m"}` (its scans are empty before it first fires,
    /// in the first tick).
    fn lidar<'py>(
        &self,
        py: Python<'py>,
        robot: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let k = robot_position(&self.driver, robot)?;
        let spec = self.driver.lidar(k);
        let dict = PyDict::new(py);
        dict.set_item("beams", spec.beams)?;
        dict.set_item("angle_min_rad", (spec.angle_min_deg as f64).to_radians())?;
        dict.set_item("angle_max_rad", (spec.angle_max_deg as f64).to_radians())?;
        dict.set_item("range_min_m", spec.range_min_m as f64)?;
        dict.set_item("range_max_m", spec.range_max_m as f64)?;
        dict.set_item("rate_hz", spec.rate_hz as f64)?;
        dict.set_item("noise_std_m", spec.noise_std_m as f64)?;
        Ok(dict)
    }

    /// The robot's pose (float32 x, y, theta): its own estimate, or the ground truth only
    /// with `truth=True` (for scoring, not for a policy).
    #[pyo3(signature = (robot, truth=false))]
    fn pose<'py>(
        &self,
        py: Python<'py>,
        robot: &Bound<'py, PyAny>,
        truth: bool,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let k = robot_position(&self.driver, robot)?;
        let pose = if truth {
            self.driver.true_pose(k)
        } else {
            self.driver.estimated_pose(k)
        };
        Ok(pose_array(py, pose))
    }

    /// The robot's wheel odometry pose (float32 x, y, theta).
    fn odometry<'py>(
        &self,
        py: Python<'py>,
        robot: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let k = robot_position(&self.driver, robot)?;
        Ok(pose_array(py, self.driver.odometry(k)))
    }

    /// The robot's own SLAM map: `{"data": int8 (rows, cols), "origin": (x, y), "resolution":
    /// m}` with ROS values (-1 unknown, 0 free, 100 occupied), row 0 at the bottom (the
    /// origin's side); `None` with SLAM off or before the first scan.
    fn slam_map<'py>(
        &self,
        py: Python<'py>,
        robot: &Bound<'py, PyAny>,
    ) -> PyResult<Option<Bound<'py, PyDict>>> {
        let k = robot_position(&self.driver, robot)?;
        self.driver
            .slam_map(k)
            .map(|g| map_dict(py, RosMap::from_grid(g)))
            .transpose()
    }

    /// The team's merged map, as `slam_map`; `None` when the run does not explore.
    fn merged_map<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        self.driver
            .merged_map()
            .map(|g| map_dict(py, RosMap::from_grid(g)))
            .transpose()
    }

    /// The merged map's frontiers: `{"goals": float32 (n, 2), "centroids": float32 (n, 2),
    /// "sizes": int32 (n,) cells}`.
    fn frontiers<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let frontiers = self.driver.frontiers();
        let n = frontiers.len();
        let goals: Vec<f32> = frontiers
            .iter()
            .flat_map(|f| [f.goal_m.x, f.goal_m.y])
            .collect();
        let centroids: Vec<f32> = frontiers
            .iter()
            .flat_map(|f| [f.centroid_m.x, f.centroid_m.y])
            .collect();
        let sizes: Vec<i32> = frontiers.iter().map(|f| f.size_cells as i32).collect();
        let dict = PyDict::new(py);
        dict.set_item("goals", goals.into_pyarray(py).reshape([n, 2])?)?;
        dict.set_item("centroids", centroids.into_pyarray(py).reshape([n, 2])?)?;
        dict.set_item("sizes", sizes.into_pyarray(py))?;
        Ok(dict)
    }

    /// The union coverage of the reachable free area (0..1, as last measured every 0.5 s);
    /// `None` when the run does not explore. A score against the ground truth.
    fn coverage(&self) -> Option<f64> {
        self.driver.coverage()
    }

    /// Known (free or occupied) area of the robot's SLAM map, or of the merged map without a
    /// robot, square metres.
    #[pyo3(signature = (robot=None))]
    fn known_area(&self, robot: Option<&Bound<'_, PyAny>>) -> PyResult<f64> {
        let k = robot.map(|r| robot_position(&self.driver, r)).transpose()?;
        Ok(self.driver.known_area_m2(k))
    }

    /// Times the robot was stopped by a wall or a robot so far.
    fn contacts(&self, robot: &Bound<'_, PyAny>) -> PyResult<u32> {
        let k = robot_position(&self.driver, robot)?;
        Ok(self.driver.contacts(k))
    }

    /// The robot's limits: (max speed m/s, max turn rate rad/s).
    fn limits(&self, robot: &Bound<'_, PyAny>) -> PyResult<(f64, f64)> {
        let k = robot_position(&self.driver, robot)?;
        let (v, w) = self.driver.limits(k);
        Ok((v as f64, w as f64))
    }

    /// The metrics so far: the dictionary `rove run` writes into `metrics.json`.
    fn metrics<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let text = serde_json::to_string(&self.driver.metrics())
            .map_err(|e| PyRuntimeError::new_err(format!("metrics: {e}")))?;
        py.import("json")?.call_method1("loads", (text,))
    }

    /// The trajectory log as `rove run`'s `traj.csv` text (ground truth included).
    fn trajectory_csv(&self) -> String {
        self.driver.trajectory_csv()
    }

    /// Writes `metrics.json` and `traj.csv` into `dir` (created if missing).
    fn save(&mut self, py: Python<'_>, dir: PathBuf) -> PyResult<()> {
        let driver = &mut self.driver;
        py.detach(|| driver.save(&dir)).map_err(to_py_err)
    }

    /// Records the run into `dir` like `rove run`: `run.mcap` and `run.rrd` from the first
    /// tick; when the recording finishes (`close()`, `reset()`, or the Sim's end) also
    /// `record_stats.json`, `metrics.json`, `traj.csv`, `slam_map.pgm/.yaml`, `coverage.png`.
    /// Only before the first step.
    fn record(&mut self, dir: PathBuf) -> PyResult<()> {
        #[cfg(feature = "record")]
        {
            self.driver.record(&dir).map_err(to_py_err)
        }
        #[cfg(not(feature = "record"))]
        {
            Err(PyRuntimeError::new_err(format!(
                "record({}): this build of rove has no recorders; reinstall with them: MATURIN_PEP517_ARGS=\"--features record\" pip install ./python",
                dir.display()
            )))
        }
    }

    /// True when this build can `record()`.
    #[staticmethod]
    fn can_record() -> bool {
        cfg!(feature = "record")
    }

    /// Finishes a recording in progress (see `record`); returns its folder or None.
    fn close(&mut self, py: Python<'_>) -> PyResult<Option<PathBuf>> {
        let driver = &mut self.driver;
        py.detach(|| driver.finish()).map_err(to_py_err)
    }

    fn __enter__(slf: Py<Self>) -> Py<Self> {
        slf
    }

    fn __exit__(
        &mut self,
        py: Python<'_>,
        _exc_type: Option<Bound<'_, PyAny>>,
        _exc: Option<Bound<'_, PyAny>>,
        _tb: Option<Bound<'_, PyAny>>,
    ) -> PyResult<bool> {
        self.close(py)?;
        Ok(false)
    }

    /// The live robots' names, in index order.
    #[getter]
    fn robot_names(&self) -> Vec<String> {
        self.driver
            .robots()
            .iter()
            .map(|r| r.name.clone())
            .collect()
    }

    /// Ticks run since the last reset.
    #[getter]
    fn tick(&self) -> u64 {
        self.driver.clock().tick
    }

    /// Simulated seconds since the last reset.
    #[getter]
    fn time_secs(&self) -> f64 {
        self.driver.clock().time_secs()
    }

    /// The fixed tick, seconds.
    #[getter]
    fn dt_secs(&self) -> f64 {
        self.driver.clock().dt_secs
    }

    /// The number of ticks the run's duration allows.
    #[getter]
    fn max_ticks(&self) -> u64 {
        self.driver.run().max_ticks
    }

    /// The seed in effect.
    #[getter]
    fn seed(&self) -> u64 {
        self.driver.run().seed
    }

    /// The scene's name.
    #[getter]
    fn scene_name(&self) -> String {
        self.driver.loaded().scene.name.clone()
    }

    /// The exploration strategy (`none` without exploration).
    #[getter]
    fn strategy(&self) -> &'static str {
        self.driver.strategy_name()
    }

    /// True once the duration is used up or the run ended (coverage target, explored, wedged).
    #[getter]
    fn done(&self) -> bool {
        self.driver.is_finished()
    }

    /// Why the run ended, once a system ended it (None at the time limit).
    #[getter]
    fn outcome(&self) -> Option<String> {
        self.driver.outcome()
    }

    fn __repr__(&self) -> String {
        format!(
            "rove.Sim(scene={:?}, robots={}, seed={}, strategy={:?}, tick={})",
            self.driver.loaded().scene.name,
            self.driver.robots().len(),
            self.driver.run().seed,
            self.driver.strategy_name(),
            self.driver.clock().tick
        )
    }
}

/// The extension module.
#[pymodule]
fn _rove(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Sim>()?;
    m.add_class::<Goal>()?;
    m.add("SceneError", m.py().get_type::<SceneError>())?;
    Ok(())
}
