"""Two exploration strategies, three seeds each: coverage over time, one plot.

    python python/examples/coverage_by_strategy.py [--out coverage_by_strategy.png]

Notebook-style: build a `rove.Sim` per (strategy, seed), step it one simulated second at a
time with the robots' own behaviour, read the team's coverage after each step, and plot the
curves with matplotlib (the Agg backend: no display needed). About a minute on two cores.
"""

import argparse

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import rove  # noqa: E402


def coverage_curve(scene, robots, strategy, seed, secs):
    """(times, coverages) of one run, sampled every simulated second."""
    sim = rove.Sim(scene, robots=robots, seed=seed, strategy=strategy, duration_secs=secs)
    ticks_per_sec = round(1.0 / sim.dt_secs)
    times, coverages = [0.0], [0.0]
    while not sim.done:
        sim.step(ticks=ticks_per_sec)
        times.append(sim.time_secs)
        coverages.append(sim.coverage() or 0.0)
    m = sim.metrics()
    t90 = f"{m['t90_secs']:.0f} s" if m["t90_secs"] is not None else "never"
    print(f"{strategy:<10} seed {seed}: coverage {m['coverage']:.1%} after {m['sim_secs']:.0f} s "
          f"(T_90 {t90}, {m['wall_secs']:.1f} s wall, {m['outcome']})")
    return times, coverages


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scene", default="office_team")
    parser.add_argument("--robots", type=int, default=2)
    parser.add_argument("--strategies", default="hungarian,nearest")
    parser.add_argument("--seeds", default="1,2,3")
    parser.add_argument("--secs", type=float, default=120.0, help="simulated seconds per run")
    parser.add_argument("--out", default="coverage_by_strategy.png")
    args = parser.parse_args()
    strategies = args.strategies.split(",")
    seeds = [int(s) for s in args.seeds.split(",")]
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for colour, strategy in zip(["tab:blue", "tab:orange", "tab:green", "tab:red"], strategies):
        for k, seed in enumerate(seeds):
            times, coverages = coverage_curve(args.scene, args.robots, strategy, seed, args.secs)
            ax.plot(times, [100 * c for c in coverages], color=colour, alpha=0.8,
                    label=strategy if k == 0 else None)
    ax.set_xlabel("simulated time (s)")
    ax.set_ylabel("coverage of the reachable free area (%)")
    ax.set_title(f"{args.scene}, {args.robots} robots: {len(seeds)} seeds per strategy")
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
