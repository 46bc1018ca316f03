"""A Python-driven run with no actions is `rove run`: the same traj.csv, byte for byte, and
the same metrics (but for the wall time)."""

import json
import subprocess

import pytest

import rove

WALL_KEYS = {"wall_secs", "real_time_factor"}


def rove_run(rove_bin, repo, scene, seed, duration, out, robots=None):
    cmd = [str(rove_bin), "run", scene, "--seed", str(seed), "--duration", str(duration),
           "--no-record", "--quiet", "--out", str(out)]
    if robots is not None:
        cmd += ["--robots", str(robots)]
    subprocess.run(cmd, cwd=repo, check=True)
    return (out / "traj.csv").read_text(), json.loads((out / "metrics.json").read_text())


@pytest.mark.parametrize("scene,seed,duration,robots,threads", [
    ("office", 2, 30.0, None, 1),
    ("office_team", 1, 20.0, 2, 2),
])
def test_stepping_without_actions_is_rove_run(tmp_path, rove_bin, repo, scene, seed, duration,
                                              robots, threads):
    cli_csv, cli_metrics = rove_run(rove_bin, repo, scene, seed, duration, tmp_path / "cli",
                                    robots)
    sim = rove.Sim(scene, robots=robots, seed=seed, threads=threads, duration_secs=duration)
    while not sim.done:
        sim.step(None)
    assert sim.trajectory_csv() == cli_csv
    sim.save(tmp_path / "py")
    assert (tmp_path / "py" / "traj.csv").read_text() == cli_csv
    metrics = sim.metrics()
    assert metrics.keys() == cli_metrics.keys()
    for key in cli_metrics.keys() - WALL_KEYS:
        assert metrics[key] == cli_metrics[key], key


def test_run_and_step_agree_and_reset_repeats(tmp_path):
    a = rove.Sim("office", seed=4, duration_secs=10.0)
    a.run()
    b = rove.Sim("office", seed=4, duration_secs=10.0)
    while not b.done:
        b.step(ticks=7)
    # step(ticks=7) may overshoot the end by up to 6 ticks; compare the common rows.
    rows_a = a.trajectory_csv().splitlines()
    assert b.trajectory_csv().splitlines()[: len(rows_a)] == rows_a
    a.reset()
    a.run()
    assert a.trajectory_csv().splitlines() == rows_a
    a.reset(seed=5)
    a.run()
    assert a.trajectory_csv().splitlines() != rows_a
