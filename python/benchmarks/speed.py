"""The Python API's speed against issue 21's targets, one table.

    python python/benchmarks/speed.py   # about a minute; needs `rove` built (ROVE=path overrides)

(In its own folder: a script directly in `python/` would import the source package `rove/`
beside it, which has no compiled extension, instead of the installed one.)

Rows, all on one thread (`threads=1`, and `RAYON_NUM_THREADS=1` for `rove run`), each step one
25 ms tick returning every robot's 1081-beam scan, pose and odometry as NumPy arrays:

1. steps per second, 1 robot, SLAM off, driven by a velocity action every step;
2. steps per second with SLAM and exploration on (`step()` with no action, the office), against
   `rove run` ticks per second on the same scene, seed and duration, measured in this run
   (alternated, best of `--repeats` each);
3. 64 robots, SLAM off, a velocity action for each every step: simulated seconds per second,
   with the actions as one (64, 2) array and the observations stacked (`stacked=True`), and by
   robot name (dicts); and on 2 threads, for comparison;
4. the Python overhead per step: the wall time of a `step()` call (actions in, observations
   out) minus the time it spent simulating (the ticks alone, timed inside the extension).
"""

import argparse
import json
import os
import pathlib
import subprocess
import tempfile
import time

import numpy as np

import rove

REPO = pathlib.Path(__file__).resolve().parents[2]


def rove_binary():
    if os.environ.get("ROVE"):
        return pathlib.Path(os.environ["ROVE"])
    target = pathlib.Path(os.environ.get("CARGO_TARGET_DIR",
                                         pathlib.Path.home() / ".cache/rove-target"))
    subprocess.run(["cargo", "build", "--release", "--bin", "rove", "--quiet"], cwd=REPO,
                   env=dict(os.environ, CARGO_TARGET_DIR=str(target)), check=True)
    return target / "release" / "rove"


def timed_steps(sim, actions, min_secs, stacked=False):
    """Steps per second of `sim.step(actions)` over at least `min_secs` of wall time."""
    steps, started = 0, time.perf_counter()
    while True:
        for _ in range(200):
            sim.step(actions, stacked=stacked)
        steps += 200
        elapsed = time.perf_counter() - started
        if elapsed >= min_secs:
            return steps / elapsed


def slam_off(args):
    sim = rove.Sim("office", seed=1, slam=False, threads=1, duration_secs=1e6)
    sim.step((0.6, 0.4), ticks=40)
    return timed_steps(sim, (0.6, 0.4), args.min_secs)


def slam_on(args, rove_bin):
    """Ticks per second of the office run with SLAM and exploration, stepped from Python and run
    natively by `rove run`, alternated `args.repeats` times; the best of each (this machine's
    speed swings from minute to minute, and both sides see the same swings)."""
    secs = args.slam_secs
    best_python, best_native = 0.0, 0.0
    for _ in range(args.repeats):
        sim = rove.Sim("office", seed=1, threads=1, duration_secs=secs)
        started = time.perf_counter()
        while not sim.done:
            sim.step()
        best_python = max(best_python, sim.tick / (time.perf_counter() - started))
        with tempfile.TemporaryDirectory() as out:
            subprocess.run([str(rove_bin), "run", "office", "--seed", "1", "--duration",
                            str(secs), "--no-record", "--quiet", "--out", out],
                           env=dict(os.environ, RAYON_NUM_THREADS="1"), check=True)
            metrics = json.loads((pathlib.Path(out) / "metrics.json").read_text())
        best_native = max(best_native, metrics["ticks"] / metrics["wall_secs"])
    return best_python, best_native


def team_actions(sim, stacked):
    """Every robot drives in circles, half of them each way: a dict by name, or an array."""
    turns = [0.4 if k % 2 else -0.4 for k in range(len(sim.robot_names))]
    if stacked:
        return np.array([[0.6, w] for w in turns], np.float32)
    return {name: (0.6, w) for name, w in zip(sim.robot_names, turns)}


def team(args, threads, stacked=True):
    sim = rove.Sim("office", robots=64, seed=1, slam=False, threads=threads, duration_secs=1e6)
    rate = timed_steps(sim, team_actions(sim, stacked), args.min_secs, stacked)
    return rate * sim.dt_secs


def overhead(args, robots=1, stacked=False):
    """Per step: the wall time of a `step()` call from Python, and of it the time spent
    simulating (the ticks; the `wall_secs` that `metrics()` reports). The difference is the
    Python overhead: parsing actions, releasing and taking the GIL, building the observations."""
    sim = rove.Sim("office", robots=robots, seed=1, slam=False, threads=1, duration_secs=1e6)
    actions = team_actions(sim, stacked)
    sim.step(actions, ticks=40)
    best = (float("inf"), 0.0)
    for _ in range(args.repeats):
        n = 2000 if robots == 1 else 100
        simulated = sim.metrics()["wall_secs"]
        started = time.perf_counter()
        for _ in range(n):
            sim.step(actions, stacked=stacked)
        total = (time.perf_counter() - started) / n
        simulated = (sim.metrics()["wall_secs"] - simulated) / n
        if total - simulated < best[0] - best[1]:
            best = (total, simulated)
    return best


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--min-secs", type=float, default=3.0,
                        help="wall time of each steps-per-second row (default 3)")
    parser.add_argument("--slam-secs", type=float, default=30.0,
                        help="simulated seconds of the SLAM rows (default 30)")
    parser.add_argument("--repeats", type=int, default=5,
                        help="alternations of the SLAM and overhead rows, best kept (default 5)")
    args = parser.parse_args()
    rove_bin = rove_binary()
    rows = []
    rate = slam_off(args)
    rows.append(("steps/s, 1 robot, SLAM off", f"{rate:,.0f}", ">= 20,000", rate >= 20000))
    python_rate, native_rate = slam_on(args, rove_bin)
    ratio = python_rate / native_rate
    rows.append(("steps/s, 1 robot, SLAM + exploration (office, step() with no action)",
                 f"{python_rate:,.0f}", "", None))
    rows.append(("ticks/s, `rove run` on the same scene, seed, duration",
                 f"{native_rate:,.0f}", "", None))
    rows.append(("Python / native, SLAM on", f"{ratio:.1%}", ">= 90%", ratio >= 0.9))
    rtf = team(args, threads=1)
    rows.append(("real-time factor, 64 robots, SLAM off (stacked)", f"{rtf:,.1f}x", ">= 20x",
                 rtf >= 20))
    rtf = team(args, threads=1, stacked=False)
    rows.append(("real-time factor, 64 robots, SLAM off (by name)", f"{rtf:,.1f}x", "", None))
    rtf = team(args, threads=2)
    rows.append(("real-time factor, 64 robots, SLAM off (stacked), 2 threads", f"{rtf:,.1f}x",
                 "", None))
    step_secs, sim_secs = overhead(args)
    extra_us = (step_secs - sim_secs) * 1e6
    rows.append(("per step(), 1 robot, SLAM off: total / simulating",
                 f"{step_secs * 1e6:.1f} / {sim_secs * 1e6:.1f} us", "", None))
    rows.append(("Python overhead per step, 1 robot", f"{extra_us:.1f} us", "< 20 us",
                 extra_us < 20))
    for stacked, how in [(False, "by name"), (True, "stacked")]:
        step_secs, sim_secs = overhead(args, robots=64, stacked=stacked)
        rows.append((f"Python overhead per step, 64 robots ({how})",
                     f"{(step_secs - sim_secs) * 1e6:.1f} us", "", None))
    width = max(len(r[0]) for r in rows)
    print(f"| {'measure':<{width}} | {'measured':>20} | {'target':>9} | met |")
    print(f"|{'-' * (width + 2)}|{'-' * 22}|{'-' * 11}|-----|")
    for name, value, target, met in rows:
        mark = "" if met is None else ("yes" if met else "NO")
        print(f"| {name:<{width}} | {value:>20} | {target:>9} | {mark:>3} |")


if __name__ == "__main__":
    main()
