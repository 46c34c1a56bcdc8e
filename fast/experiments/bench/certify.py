"""Seconds per certified decision: ``mabsense bench --fast certify`` (issue 11).

The certification of reference/certify (``mabsense certify``) beside the float
exhaustive search on the paper's 6 x 6 grid; the numba warm-up is reported apart.
"""

from __future__ import annotations

import time

import numpy as np

from mabsense.fast.experiments.certify.run import CERTIFIED_BOUNDS

__all__ = ["bench_certify"]


def bench_certify(seed: int = 0, beliefs: int = 20) -> list[dict]:
    """Seconds per certified decision on the 6 x 6 grid at T = 4 and T = 6.

    For Case 1 and Case 2 (medium), ``beliefs`` random beliefs (x0 uniform, P(Y_i = 1)
    ~ U[0, 1], as ``benchmark.random_beliefs``) of one paper instance; at each belief the
    float exhaustive search, the certification of V* and the Q* and the certification
    with the four root bounds run in turn (interleaved).  Targets (issue 11): a decision
    at T = 4 in at most 2 s, at T = 6 in at most 60 s.  The numba warm-up is reported
    apart.
    """
    import dataclasses
    import statistics

    from mabsense.fast.model.belief import Belief
    from mabsense.fast.model.problem import FactoredProblem
    from mabsense.fast.search.planners import Exhaustive, plan
    from mabsense.reference.certify.certificate import certify, warm_up
    from mabsense.reference.exact import as_fraction
    from mabsense.reference.paper import paper_instance

    rows: list[dict] = [{"measure": "certify warm-up (compile or cache load)", "s": warm_up()}]
    targets = {4: 2.0, 6: 60.0}
    for case in ("1", "2-medium"):
        spec = paper_instance(np.random.default_rng(seed), case)
        rng = np.random.default_rng(seed + 1)
        points = []
        for _ in range(beliefs):
            x0 = int(rng.integers(spec.cells))
            prior = tuple(as_fraction(float(p)) for p in rng.uniform(0.0, 1.0, spec.cells))
            points.append(dataclasses.replace(spec, x0=x0, prior=prior))
        for horizon, target in targets.items():
            times: dict[str, list[float]] = {"float": [], "certify": [], "certify+bounds": []}
            widths = []
            for point in points:
                problem = FactoredProblem.from_monitoring(point)
                belief = Belief(point.x0, np.array([float(p) for p in point.prior]))
                times["float"].append(plan(Exhaustive(), problem, belief, horizon).seconds)
                start = time.perf_counter()
                cert = certify(point, horizon)
                times["certify"].append(time.perf_counter() - start)
                start = time.perf_counter()
                certify(point, horizon, CERTIFIED_BOUNDS)
                times["certify+bounds"].append(time.perf_counter() - start)
                widths.append(cert.width)
            for name, ts in times.items():
                row = {
                    "measure": f"Case {case} T={horizon}: {name}",
                    "median s": statistics.median(ts),
                    "max s": max(ts),
                    "x float (medians)": statistics.median(ts) / statistics.median(times["float"]),
                }
                if name != "float":
                    met = max(ts) <= target
                    row["target"] = f"{target:g} s " + ("met" if met else "MISSED")
                    row["widest enclosure"] = max(widths)
                rows.append(row)
    return rows
