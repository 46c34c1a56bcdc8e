"""The exact occupancy bracket of one instance of a run: lower <= LP <= upper against V*.

The occupancy LP (reference/occupancy.py, issue 12) is an upper bound on V* that keeps
the agent's movement; the exact reference certifies a bracket of its optimum,
``lower`` <= LP <= ``upper`` (``occupancy_bound``: the exact objective of a repaired
primal and the exact dual value of rounded multipliers, note (iii) there), the bound
``mabsense exact --occupancy`` prints.  A run computes it at the root belief of its
first instances (fast/experiments/runs/plan.py ``Plan.occupancy``, horizons up to
``OCCUPANCY_UP_TO``) beside V* from the exact factored reference
(reference/factored/value_iteration.py), and stores per (instance, T):

* ``v_star``, ``lower``, ``upper``: float views of the exact numbers, and their exact
  texts ``*_exact`` (``InfoNumber.parse`` reads them back);
* ``upper_gap`` and ``lower_gap``: float views of the exact differences upper - V* and
  lower - V* (formed exactly, then rounded once);
* ``exceeds``: ``lower > V*``, a certified comparison (reference/exact.py): the LP is
  then certainly looser than V*; ``valid``: ``upper >= V*``, certified (a theorem,
  note (i) of reference/occupancy.py: False would be a bug);
* ``seconds``: the wall time of the LP and its certificate (a wall clock).

The case reports' occupancy table (fast/experiments/reports/occupancy.py) reads
these records only.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from mabsense.reference.domains import Monitoring

__all__ = ["brackets"]


def brackets(spec: Monitoring, config: str, instance: int, horizons: Sequence[int]) -> list[dict]:
    """The records of the module docstring for one instance at ``horizons``."""
    from mabsense.reference.exact import compare
    from mabsense.reference.factored.model import FactoredModel
    from mabsense.reference.factored.value_iteration import solve
    from mabsense.reference.occupancy import occupancy_bound

    model = FactoredModel.from_monitoring(spec)
    out = []
    for horizon in horizons:
        v_star = solve(model, None, horizon).value
        start = time.perf_counter()
        bound = occupancy_bound(spec, None, horizon)
        seconds = time.perf_counter() - start
        out.append(
            {
                "config": config,
                "instance": instance,
                "horizon": horizon,
                "v_star": float(v_star),
                "lower": float(bound.lower),
                "upper": float(bound.upper),
                "v_star_exact": str(v_star),
                "lower_exact": str(bound.lower),
                "upper_exact": str(bound.upper),
                "upper_gap": float(bound.upper - v_star),
                "lower_gap": float(bound.lower - v_star),
                "exceeds": compare(bound.lower, v_star) > 0,
                "valid": compare(bound.upper, v_star) >= 0,
                "seconds": seconds,
            }
        )
    return out
