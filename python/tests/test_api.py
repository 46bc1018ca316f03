"""rove.Sim: observations, actions, errors, maps, metrics, the GIL."""

import math
import threading
import time

import numpy as np
import pytest

import rove


@pytest.fixture
def explored():
    """The office, explored for 20 s."""
    sim = rove.Sim("office", seed=1)
    sim.run(until_secs=20.0)
    return sim


def test_observations_are_numpy_and_hold_no_ground_truth():
    sim = rove.Sim("office", seed=1)
    obs = sim.step()
    assert list(obs) == sim.robot_names == ["husky"]
    o = obs["husky"]
    assert set(o) == {"scan", "pose", "odometry"}
    assert o["scan"].dtype == np.float32 and o["scan"].shape == (1081,)
    assert o["pose"].dtype == np.float32 and o["pose"].shape == (3,)
    assert np.array_equal(o["scan"], sim.scan("husky"))
    assert sim.lidar("husky")["beams"] == 1081
    for _ in range(200):
        sim.step()
    est, truth = sim.pose("husky"), sim.pose("husky", truth=True)
    assert not np.array_equal(est, truth), "the estimate is not the ground truth"
    assert np.linalg.norm(est[:2] - truth[:2]) < 0.5
    assert np.array_equal(sim.pose(0), est), "robots by index too"


def test_a_velocity_action_drives_the_robot_for_its_step_only():
    sim = rove.Sim("office", slam=False)
    start = sim.pose(0, truth=True)
    sim.step({"husky": (0.0, 1.0)}, ticks=40)
    turned = sim.pose(0, truth=True)
    assert abs(math.remainder(float(turned[2] - start[2]), math.tau)) > 0.5
    sim.step((0.8, 0.0), ticks=40)  # one robot: a bare action
    moved = sim.pose(0, truth=True)
    assert np.linalg.norm(moved[:2] - turned[:2]) > 0.5
    sim.step(ticks=80)  # no action and no exploration: it brakes and stands
    stopped = sim.pose(0, truth=True)
    sim.step(ticks=20)
    assert np.array_equal(stopped, sim.pose(0, truth=True))
    sim.step([np.array([0.5, 0.0], np.float32)])  # a list, one per robot; NumPy works


def test_a_goal_is_reached_by_the_built_in_planner():
    sim = rove.Sim("office", seed=1)
    sim.run(until_secs=5.0)
    goal = rove.Goal(0.0, 3.0)
    assert repr(goal) == "Goal(0.0, 3.0)"
    for _ in range(30 * 40):
        sim.step({"husky": goal})
        if np.linalg.norm(sim.pose(0, truth=True)[:2] - [0.0, 3.0]) < 0.5:
            break
    assert np.linalg.norm(sim.pose(0, truth=True)[:2] - [0.0, 3.0]) < 0.5


@pytest.mark.parametrize("actions,message", [
    ((float("nan"), 0.0), "finite"),
    ({"husky": (0.0, float("inf"))}, "finite"),
    ({"husky": rove.Goal(float("nan"), 1.0)}, "finite"),
    ({"nobody": None}, "no robot named"),
    ({"husky": (1.0, 2.0, 3.0)}, "an action is None, (v, omega) or rove.Goal"),
    ({"husky": "fast"}, "an action is None"),
    ([None, None], "2 actions for 1 robots"),
    (42, "actions: None, a dict"),
])
def test_bad_actions_are_value_errors(actions, message):
    sim = rove.Sim("office", slam=False)
    with pytest.raises(ValueError, match=None) as err:
        sim.step(actions)
    assert message in str(err.value)
    assert sim.tick == 0, "nothing ran"
    sim.step()


def test_bad_arguments_are_value_errors():
    with pytest.raises(ValueError, match="spiral"):
        rove.Sim("office", strategy="spiral")
    with pytest.raises(ValueError, match="ticks=0"):
        rove.Sim("office", slam=False).step(ticks=0)
    with pytest.raises(ValueError, match="give a robot's name"):
        rove.Sim("office", slam=False).scan(3)


def test_scene_errors_carry_the_file_and_line(tmp_path):
    bad = tmp_path / "bad.ron"
    bad.write_text('Scene(\n    name: "bad",\n    colour: "red",\n    world: Geometry(walls: []),\n'
                   '    robots: [],\n)\n')
    with pytest.raises(rove.SceneError) as err:
        rove.Sim(bad)
    assert f"{bad}:3:" in str(err.value)
    assert isinstance(err.value, ValueError)
    with pytest.raises(rove.SceneError, match="no such scene file"):
        rove.Sim("no_such_scene")


def test_maps_are_ros_int8_with_their_origin(explored):
    m = explored.slam_map("husky")
    data = m["data"]
    assert data.dtype == np.int8 and data.ndim == 2
    assert set(np.unique(data)) <= {-1, 0, 100}
    merged = explored.merged_map()
    assert merged["data"].dtype == np.int8
    # Row 0 is at the origin (bottom): the cell under the robot's true position is free, and
    # the office's outer wall at y = -5 m (seen from the start) is occupied near x = 0.
    res, (ox, oy) = m["resolution"], m["origin"]
    x, y = explored.pose(0, truth=True)[:2]
    assert data[int((y - oy) / res), int((x - ox) / res)] == 0
    row = int((-5.0 - oy) / res)
    cols = slice(int((-1.0 - ox) / res), int((1.0 - ox) / res))
    assert (data[row - 2:row + 3, cols] == 100).any()
    f = explored.frontiers()
    assert f["goals"].shape[1] == 2 and f["goals"].dtype == np.float32
    assert len(f["sizes"]) == len(f["goals"])
    assert 0.0 < explored.coverage() <= 1.0
    assert explored.known_area("husky") > 10.0


def test_metrics_are_metrics_json(explored):
    m = explored.metrics()
    assert m["scene"] == "office" and m["robots"] == 1 and m["ticks"] == 800
    assert m["outcome"] == "time limit"
    assert m["coverage"] == pytest.approx(explored.coverage())
    assert "slam_error" in m and "per_robot" in m


def test_run_stops_at_a_time_or_a_coverage():
    sim = rove.Sim("office", seed=1)
    sim.run(until_secs=2.0)
    assert sim.tick == 80 and sim.time_secs == pytest.approx(2.0)
    sim.run(until_coverage=0.3)
    assert sim.coverage() >= 0.3
    assert not sim.done


def test_the_gil_is_released_while_stepping():
    sim = rove.Sim("office", seed=1)
    ticks = []
    worker = threading.Thread(target=lambda: ticks.append(sim.run(until_secs=15.0)))
    counted = 0
    worker.start()
    started = time.perf_counter()
    while worker.is_alive():
        counted += 1
    elapsed = time.perf_counter() - started
    worker.join()
    assert sim.tick == 600
    assert elapsed > 0.05 and counted > 1000, (elapsed, counted)


def test_record_writes_the_run_folder_or_says_how_to_get_it(tmp_path):
    sim = rove.Sim("office", seed=1, duration_secs=3.0)
    if not rove.Sim.can_record():
        with pytest.raises(RuntimeError, match="--features record"):
            sim.record(tmp_path)
        return
    sim.record(tmp_path)
    sim.run()
    assert sim.close() == tmp_path
    for name in ["run.mcap", "run.rrd", "metrics.json", "traj.csv", "record_stats.json"]:
        assert (tmp_path / name).stat().st_size > 0, name
    assert (tmp_path / "run.mcap").read_bytes()[:8] == b"\x89MCAP0\r\n"
    with pytest.raises(ValueError, match="reset"):
        sim.record(tmp_path / "again")


def test_stacked_observations_and_array_actions_for_a_team():
    sim = rove.Sim("office_team", robots=3, slam=False)
    actions = np.array([[0.5, 0.0], [0.0, 1.0], [0.3, -0.5]], np.float32)
    obs = sim.step(actions, ticks=10, stacked=True)
    assert obs["scan"].shape == (3, 1081) and obs["scan"].dtype == np.float32
    assert obs["pose"].shape == (3, 3) and obs["odometry"].shape == (3, 3)
    by_name = sim.observe()
    for k, name in enumerate(sim.robot_names):
        assert np.array_equal(obs["scan"][k], by_name[name]["scan"])
        assert np.array_equal(obs["pose"][k], by_name[name]["pose"])
    sim.step(actions.astype(np.float64))
    with pytest.raises(ValueError, match=r"shape \(robots, 2\) = \(3, 2\)"):
        sim.step(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="finite"):
        sim.step(np.array([[0.5, 0.0], [np.nan, 0.0], [0.0, 0.0]]))
