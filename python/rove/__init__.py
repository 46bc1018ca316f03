"""rove from Python: step the simulation, read scans, poses and SLAM maps as NumPy arrays,
command robots with velocities or goals.

    import rove
    sim = rove.Sim("office", seed=1)
    obs = sim.step()                      # every robot does its own thing (explores)
    obs = sim.step({"husky": (0.5, 0.2)}) # or drive one: (v m/s, omega rad/s) for this step
    obs = sim.step({"husky": rove.Goal(2.0, 3.0)})  # or send it to a point
    obs["husky"]["scan"]                  # float32 ranges, inf for no return
    sim.slam_map("husky")["data"]         # int8, ROS values (-1, 0, 100)
    sim.pose("husky", truth=True)         # ground truth only when asked for
    sim.metrics()                         # the dict rove run writes into metrics.json

`rove.gym.ExploreEnv` and `rove.gym.ExploreParallelEnv` wrap it for Gymnasium and PettingZoo.
"""

from ._rove import Goal, SceneError, Sim

__all__ = ["Goal", "SceneError", "Sim"]
