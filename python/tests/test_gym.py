"""The Gymnasium and PettingZoo environments pass their libraries' own checkers."""

import gymnasium
import numpy as np
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test

import rove.gym


def test_explore_env_passes_check_env():
    check_env(rove.gym.ExploreEnv("office"), skip_render_check=True)


def test_explore_env_rewards_new_area_and_is_deterministic():
    env = gymnasium.make("rove/Explore-v0", scene="office")
    obs, info = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    total = 0.0
    for _ in range(20):
        obs, reward, terminated, truncated, info = env.step(np.array([0.5, 0.0], np.float32))
        total += reward
    assert total > 1.0, "driving ahead maps new area"
    again, _ = env.reset(seed=3)
    first, _ = env.reset(seed=3)
    assert all(np.array_equal(again[k], first[k]) for k in again)


def test_explore_env_truncates_at_its_time_limit():
    env = rove.gym.ExploreEnv("office", max_secs=1.0, ticks_per_step=8)
    env.reset(seed=1)
    done = [env.step(env.action_space.sample())[3] for _ in range(5)]
    assert done[-1] and not done[0]


def test_parallel_env_passes_parallel_api_test():
    parallel_api_test(rove.gym.ExploreParallelEnv("office_team", robots=2), num_cycles=60)


def test_the_example_plots_coverage(tmp_path):
    import runpy
    import sys

    example = __import__("pathlib").Path(__file__).parents[1] / "examples/coverage_by_strategy.py"
    out = tmp_path / "coverage.png"
    argv = sys.argv
    sys.argv = [str(example), "--secs", "5", "--seeds", "1", "--out", str(out)]
    try:
        runpy.run_path(str(example), run_name="__main__")
    finally:
        sys.argv = argv
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
