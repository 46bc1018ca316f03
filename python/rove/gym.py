"""Gymnasium and PettingZoo environments over `rove.Sim`: learn to explore.

`ExploreEnv` (Gymnasium, one robot) and `ExploreParallelEnv` (PettingZoo parallel API, a team)
share one definition:

- **Observation** per robot: a `Dict` of `scan` (float32 ranges, metres, no-return beams set to
  the LiDAR's `range_max`), `pose` (the robot's own SLAM estimate: float32 x, y, theta) and
  `odometry` (float32 x, y, theta). No ground truth.
- **Action** per robot: a `Box` `(v, omega)` within the robot's limits (m/s, rad/s), held for
  `ticks_per_step` ticks (default 4: 0.1 s at the default 25 ms tick, the LiDAR's 40 Hz scans
  seen at 10 Hz).
- **Reward** per robot and step: the area its own SLAM map newly knows (free or occupied, square
  metres) minus `contact_cost` for each new contact (the robot stopped by a wall or a robot).
- **Termination** when the team's coverage of the reachable free area reaches
  `coverage_target` (default 0.95) or the run ends by itself (nothing left to explore);
  **truncation** at `max_secs` of simulated time (default: the scene's duration).

`info` holds `coverage` (a score against the ground truth, not an observation), `contacts` and
`known_area_m2`.
"""

from __future__ import annotations

import functools

import gymnasium
import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from ._rove import Sim


class _Team:
    """The shared core of both environments: one `Sim` and the bookkeeping of rewards."""

    def __init__(self, scene, robots, strategy, max_secs, coverage_target, ticks_per_step,
                 contact_cost, threads):
        if ticks_per_step < 1:
            raise ValueError(f"ticks_per_step={ticks_per_step}: at least 1")
        self.sim = Sim(scene, robots=robots, seed=1, strategy=strategy, threads=threads)
        self.max_secs = max_secs if max_secs is not None else self.sim.max_ticks * self.sim.dt_secs
        self.coverage_target = coverage_target
        self.ticks_per_step = ticks_per_step
        self.contact_cost = contact_cost
        self.names = list(self.sim.robot_names)
        lidars = {n: self.sim.lidar(n) for n in self.names}
        self.range_max = {n: lidars[n]["range_max_m"] for n in self.names}
        self.beams = {n: lidars[n]["beams"] for n in self.names}
        self.limits = {n: self.sim.limits(n) for n in self.names}
        self._known = {}
        self._contacts = {}

    def observation_space(self, name):
        return spaces.Dict({
            "scan": spaces.Box(0.0, self.range_max[name], (self.beams[name],), np.float32),
            "pose": spaces.Box(-np.inf, np.inf, (3,), np.float32),
            "odometry": spaces.Box(-np.inf, np.inf, (3,), np.float32),
        })

    def action_space(self, name):
        v, w = self.limits[name]
        return spaces.Box(np.array([-v, -w], np.float32), np.array([v, w], np.float32),
                          dtype=np.float32)

    def _observe(self, raw):
        out = {}
        for name, o in raw.items():
            scan = o["scan"]
            np.minimum(scan, np.float32(self.range_max[name]), out=scan)
            out[name] = {"scan": scan, "pose": o["pose"], "odometry": o["odometry"]}
        return out

    def reset(self, seed):
        self.sim.reset(seed)
        # One tick standing still, so that the first observation has a scan (the LiDAR fires
        # in the first tick).
        raw = self.sim.step({n: (0.0, 0.0) for n in self.names})
        self._known = {n: self.sim.known_area(n) for n in self.names}
        self._contacts = {n: self.sim.contacts(n) for n in self.names}
        return self._observe(raw), {n: self._info(n) for n in self.names}

    def _info(self, name):
        return {
            "coverage": self.sim.coverage() or 0.0,
            "contacts": self._contacts.get(name, 0),
            "known_area_m2": self._known.get(name, 0.0),
        }

    def step(self, actions):
        commands = {}
        for name, a in actions.items():
            a = np.asarray(a, dtype=np.float64).reshape(-1)
            if a.shape != (2,):
                raise ValueError(f"robot {name!r}: an action is (v, omega); got shape {a.shape}")
            commands[name] = (float(a[0]), float(a[1]))
        raw = self.sim.step(commands, ticks=self.ticks_per_step)
        rewards = {}
        for name in self.names:
            known, contacts = self.sim.known_area(name), self.sim.contacts(name)
            rewards[name] = float((known - self._known[name])
                                  - self.contact_cost * (contacts - self._contacts[name]))
            self._known[name], self._contacts[name] = known, contacts
        coverage = self.sim.coverage() or 0.0
        terminated = coverage >= self.coverage_target or self.sim.outcome is not None
        truncated = not terminated and (self.sim.time_secs >= self.max_secs - 1e-9
                                        or self.sim.done)
        infos = {n: self._info(n) for n in self.names}
        return self._observe(raw), rewards, terminated, truncated, infos


class ExploreEnv(gymnasium.Env):
    """One robot explores a scene (see the module's docstring for spaces and reward).

    `scene` is a scene file or a shipped scene's name; a scene with several robots is run with
    the first alone. Seeds: `reset(seed=s)` runs the scene with seed `s`; `reset()` draws one
    from the environment's generator.
    """

    metadata = {"render_modes": []}

    def __init__(self, scene="office", *, strategy=None, max_secs=None, coverage_target=0.95,
                 ticks_per_step=4, contact_cost=1.0, threads=None):
        self._team = _Team(scene, 1, strategy, max_secs, coverage_target, ticks_per_step,
                           contact_cost, threads)
        self._name = self._team.names[0]
        self.observation_space = self._team.observation_space(self._name)
        self.action_space = self._team.action_space(self._name)

    @property
    def sim(self):
        """The underlying `rove.Sim` (maps, frontiers, metrics, ground truth for scoring)."""
        return self._team.sim

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        sim_seed = seed if seed is not None else int(self.np_random.integers(2**31))
        obs, infos = self._team.reset(sim_seed)
        return obs[self._name], infos[self._name]

    def step(self, action):
        obs, rewards, terminated, truncated, infos = self._team.step({self._name: action})
        return (obs[self._name], rewards[self._name], terminated, truncated, infos[self._name])


class ExploreParallelEnv(ParallelEnv):
    """A team explores a scene, one agent per robot (PettingZoo's parallel API; see the module's
    docstring for spaces and reward). Every agent terminates or is truncated at once (the
    coverage is the team's). Scenes whose scripts add or remove robots are not supported.
    """

    metadata = {"render_modes": [], "name": "rove_explore_v0"}

    def __init__(self, scene="office_team", *, robots=None, strategy=None, max_secs=None,
                 coverage_target=0.95, ticks_per_step=4, contact_cost=1.0, threads=None):
        self._team = _Team(scene, robots, strategy, max_secs, coverage_target, ticks_per_step,
                           contact_cost, threads)
        self.possible_agents = list(self._team.names)
        self.agents = []
        self._seed_rng = np.random.default_rng()

    @property
    def sim(self):
        """The underlying `rove.Sim`."""
        return self._team.sim

    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent):
        return self._team.observation_space(agent)

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent):
        return self._team.action_space(agent)

    def reset(self, seed=None, options=None):
        if seed is not None:
            self._seed_rng = np.random.default_rng(seed)
            sim_seed = seed
        else:
            sim_seed = int(self._seed_rng.integers(2**31))
        self.agents = list(self.possible_agents)
        return self._team.reset(sim_seed)

    def step(self, actions):
        actions = {a: act for a, act in actions.items() if a in self.agents}
        obs, rewards, terminated, truncated, infos = self._team.step(actions)
        terminations = {a: terminated for a in self.agents}
        truncations = {a: truncated for a in self.agents}
        obs = {a: obs[a] for a in self.agents}
        rewards = {a: rewards[a] for a in self.agents}
        infos = {a: infos[a] for a in self.agents}
        if terminated or truncated:
            self.agents = []
        return obs, rewards, terminations, truncations, infos


gymnasium.register(id="rove/Explore-v0", entry_point="rove.gym:ExploreEnv")
