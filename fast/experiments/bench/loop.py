"""The closed loop's own cost per step, planning excluded (``mabsense bench --fast loop``).

On a 6 x 6 instance of Section VI (Case 1 and Case 2 medium), episodes of 50 and
of 1000 steps with the random policy, whose decisions are cheap and do not depend
on the belief.  The loop's cost per step (drawing the truth and the observations,
the transition, the exact update, handing the planner its Belief, recording, and
the episode's set-up spread over its steps) is measured two ways:

* wall: ``Trajectory.loop_seconds / steps`` (simulate's wall time minus the wall
  time inside the planner calls), min and median over the episodes; on a shared
  machine a preempted episode inflates it, which the min avoids;
* CPU: (process CPU time of the episode - process CPU time of the same decisions
  replayed alone, on the recorded beliefs and from the same planner stream) / steps,
  median over the episodes; CPU time does not count the time other processes
  hold the cores.

Python's garbage collector is off while timing (as ``timeit``).  Target: at most
20 us per step (issue 14).  The kernels called are compiled before timing.
"""

from __future__ import annotations

import gc
import statistics
import time

import numpy as np

from mabsense.fast.model.problem import FactoredProblem
from mabsense.fast.search.baselines import Random
from mabsense.fast.search.planners import plan
from mabsense.fast.simulate.loop import Trajectory, _belief, simulate, streams
from mabsense.reference.paper import paper_instance

__all__ = ["TARGET_US", "bench_loop"]

#: The issue's target for the loop's own cost per step, in microseconds.
TARGET_US = 20.0


def _replay_cpu(problem: FactoredProblem, trajectory: Trajectory, seed: int) -> float:
    """CPU seconds of the trajectory's decisions made again alone, same beliefs and stream."""
    planner_rng = streams(seed)[2]
    beliefs = [trajectory.prior, *trajectory.belief[:-1]]
    points = [_belief(int(x), b) for x, b in zip(trajectory.x, beliefs, strict=True)]
    start = time.process_time()
    for b in points:
        plan(trajectory.settings, problem, b, trajectory.horizon, rng=planner_rng)
    return time.process_time() - start


def bench_loop(seed: int = 0, episodes: int = 100) -> list[dict[str, object]]:
    """Rows of the loop's cost per step (module docstring)."""
    rows = []
    settings = Random()
    for case in ("1", "2-medium"):
        problem = FactoredProblem.from_monitoring(paper_instance(np.random.default_rng(seed), case))
        simulate(settings, problem, steps=2, horizon=1, rng=0)  # compile / load the kernels
        for steps, n in ((50, episodes), (1000, max(episodes // 10, 3))):
            wall, cpu = [], []
            enabled = gc.isenabled()
            gc.disable()
            try:
                for i in range(n):
                    start = time.process_time()
                    trajectory = simulate(settings, problem, steps=steps, horizon=1, rng=seed + i)
                    total = time.process_time() - start
                    replay = _replay_cpu(problem, trajectory, seed + i)
                    wall.append(1e6 * trajectory.loop_seconds / steps)
                    cpu.append(1e6 * (total - replay) / steps)
            finally:
                if enabled:
                    gc.enable()
            median = statistics.median(cpu)
            rows.append(
                {
                    "measure": f"Case {case}, random policy, {steps} steps",
                    "episodes": n,
                    "CPU us/step median": median,
                    "wall us/step min": min(wall),
                    "wall us/step median": statistics.median(wall),
                    "target": f"{TARGET_US:g} us " + ("met" if median <= TARGET_US else "MISSED"),
                }
            )
    return rows
