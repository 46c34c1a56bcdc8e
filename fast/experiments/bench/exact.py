"""Timing of the exact reference: all six values of ``mabsense exact``.

The issue's targets: a 2x2 grid at T = 4 in under 5 s and a 3x2 grid at T = 3
in under 10 s.  Instances follow Section VI's parameters (q = 1/20,
gamma = 19/20, p01 in [0, 1/5], p11 in [4/5, 1], prior uniform in [0, 1],
start at cell 0), drawn from a seeded generator and read exactly; each is
timed ``repeats`` times with fresh value-iteration caches and the median is
reported (the process-wide factorisation cache of ``reference.exact`` is warm
after the first run, whose time is the ``max`` column).  Run with
``mabsense bench --exact``.
"""

from __future__ import annotations

import statistics
import time
from fractions import Fraction

import numpy as np

from mabsense.reference.domains import Monitoring, grid_graph
from mabsense.reference.exact import as_fraction
from mabsense.reference.relaxations import bounds

__all__ = ["CASES", "instance", "run"]

#: (width, height, horizon, unsensed) of the timed instances.
CASES = (
    (2, 2, 4, "stationary"),
    (2, 2, 4, "same"),
    (3, 2, 3, "stationary"),
    (3, 2, 3, "same"),
)


def instance(width: int, height: int, unsensed: str, seed: int = 0) -> Monitoring:
    """A Section VI-style instance on a width x height grid, read exactly."""
    rng = np.random.default_rng([seed, width, height])
    m = width * height
    exact = lambda x: as_fraction(round(float(x), 3))  # noqa: E731 - 3 decimals, exact
    return Monitoring.from_graph(
        grid_graph(width, height),
        x0=0,
        prior=[exact(p) for p in rng.uniform(0, 1, m)],
        sensed=[(exact(rng.uniform(0, 0.2)), exact(rng.uniform(0.8, 1))) for _ in range(m)],
        unsensed=unsensed,
        q_minus=Fraction(1, 20),
        q_plus=Fraction(1, 20),
        gamma=Fraction(19, 20),
        grid=(width, height),
    )


def run(repeats: int = 3) -> list[dict]:
    """Time ``bounds`` (the six values) on every case; one row per case."""
    rows = []
    for width, height, horizon, unsensed in CASES:
        problem = instance(width, height, unsensed).to_momdp()
        times = []
        for _ in range(repeats):
            start = time.perf_counter()
            bounds(problem, horizon=horizon)
            times.append(time.perf_counter() - start)
        case = "Case 1" if unsensed == "stationary" else "Case 2"
        rows.append(
            {
                "instance": f"{width}x{height} {case}",
                "T": horizon,
                "median s": statistics.median(times),
                "min s": min(times),
                "max s": max(times),
                "target s": 5 if (width, height) == (2, 2) else 10,
            }
        )
    return rows
