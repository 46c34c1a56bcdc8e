"""Timing of the exact factored mode (issue 11): ``mabsense bench --fast factored``.

Targets: exact V* with the optimal set on a 6x6 instance in at most 2 s at T = 3 and
30 s at T = 4.  Instances follow Section VI (6x6 grid, q = 0.05, gamma = 0.95,
P(Y_i = 1) ~ U[0, 1], Case 1: p01 ~ U[0, 0.2], p11 ~ U[0.8, 1]; Case 2 medium: r = w
with p01 ~ U[0.2, 0.4], p11 ~ U[0.6, 0.8]), drawn from a seeded generator in the order
of ``mabsense.reference.paper.paper_instance`` and read exactly through each float's
shortest decimal (16-17 significant digits, as the experiments store them).

Rows:

* ``centre cell``: ``factored.solve`` (V*, every root Q*, the optimal set, the greedy action and
  V^piG) from the centre cell, each run on a new model (no cached arm tables), median and
  max of ``repeats`` runs;
* ``random beliefs``: the same at T = 4 from ``beliefs`` random beliefs (x uniform, marginals
  ~ U[0, 1]), median and max;
* ``two cells, 7 digits``: all six values of ``mabsense exact`` on
  tests/problems/two_cells_7digit.json's instance at T = 3 in the joint and the factored
  mode (the exact-number benchmark of item 2).

Every run is over a fresh coprime basis and a new model; the process-wide cache of the
integers' logarithm brackets warms up during the first run, which is in the max column.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from functools import partial

import numpy as np

from mabsense.reference.domains import Monitoring, grid_graph
from mabsense.reference.exact import as_fraction, fresh_basis
from mabsense.reference.factored.model import FactoredModel
from mabsense.reference.factored.relaxations import bounds
from mabsense.reference.factored.value_iteration import solve
from mabsense.reference.relaxations import bounds as joint_bounds

__all__ = ["CASES", "TARGETS", "instance", "run", "seven_digits"]

#: (p01 range, p11 range, unsensed) of the timed cases (Section VI).
CASES = {
    "Case 1": ((0.0, 0.2), (0.8, 1.0), "stationary"),
    "Case 2 medium": ((0.2, 0.4), (0.6, 0.8), "same"),
}
#: Seconds allowed for V* with the optimal set, by horizon (issue 11).
TARGETS = {3: 2.0, 4: 30.0}


def instance(case: str, seed: int = 0, width: int = 6, height: int = 6) -> Monitoring:
    """A Section VI instance (module docstring) started from the centre cell."""
    (lo01, hi01), (lo11, hi11), unsensed = CASES[case]
    rng = np.random.default_rng(seed)
    m = width * height
    rng.integers(m)  # x0 of paper_instance; the benchmark starts from the centre instead
    prior = rng.uniform(0.0, 1.0, m)
    p01 = rng.uniform(lo01, hi01, m)
    p11 = rng.uniform(lo11, hi11, m)
    return Monitoring.from_graph(
        grid_graph(width, height),
        x0=(height // 2) * width + width // 2,
        prior=[float(v) for v in prior],
        sensed=[(float(a), float(b)) for a, b in zip(p01, p11, strict=True)],
        unsensed=unsensed,
        q_minus=0.05,
        q_plus=0.05,
        gamma=0.95,
        grid=(width, height),
    )


def seven_digits() -> Monitoring:
    """The two-cell instance with 7-digit decimal inputs (tests/problems/two_cells_7digit.json)."""
    return Monitoring.from_graph(
        grid_graph(2, 1),
        x0=0,
        prior=["0.1234567", "0.7654321"],
        sensed=[("0.1111111", "0.9876543"), ("0.2222223", "0.8765431")],
        unsensed="stationary",
        q_minus="0.0512345",
        q_plus="0.0498765",
        gamma="0.95",
        grid=(2, 1),
    )


def _seconds(work: Callable[[], object]) -> float:
    """Wall-clock seconds of ``work()`` over a fresh coprime basis."""
    with fresh_basis():
        start = time.perf_counter()
        work()
        return time.perf_counter() - start


def _row(label: str, horizon: int, times: list[float], target: float | None) -> dict:
    return {
        "instance": label,
        "T": horizon,
        "runs": len(times),
        "median s": statistics.median(times),
        "max s": max(times),
        "target s": "-" if target is None else target,
    }


def _solve_seconds(spec: Monitoring, horizon: int, x: int | None = None, ones=None) -> float:
    model = FactoredModel.from_monitoring(spec)  # new arm tables for every run
    belief = None if x is None else model.belief(x, ones)
    return _seconds(partial(solve, model, belief, horizon))


def run(seed: int = 0, repeats: int = 3, beliefs: int = 10) -> list[dict]:
    """The rows of the benchmark (module docstring)."""
    rows = []
    for case in CASES:
        spec = instance(case, seed)
        for horizon in (3, 4):
            times = [_solve_seconds(spec, horizon) for _ in range(repeats)]
            rows.append(_row(f"6x6 {case}, centre cell", horizon, times, TARGETS[horizon]))
        rng = np.random.default_rng([seed, 1])
        times = []
        for _ in range(beliefs):
            x = int(rng.integers(spec.cells))
            ones = [as_fraction(float(p)) for p in rng.uniform(0.0, 1.0, spec.cells)]
            times.append(_solve_seconds(spec, 4, x, ones))
        rows.append(_row(f"6x6 {case}, random beliefs", 4, times, TARGETS[4]))
    spec = seven_digits()
    joint = spec.to_momdp()
    times = [_seconds(partial(joint_bounds, joint, horizon=3)) for _ in range(repeats)]
    rows.append(_row("two cells, 7 digits, six values, joint", 3, times, None))
    times = [_seconds(partial(bounds, spec, None, 3)) for _ in range(repeats)]
    rows.append(_row("two cells, 7 digits, six values, factored", 3, times, None))
    return [
        {k: (round(v, 3) if isinstance(v, float) else v) for k, v in row.items()} for row in rows
    ]
