"""The one list of small named cases shared by the planner x case tests.

Each case is an exact Monitoring instance; ids are readable in pytest output.
"""

from fractions import Fraction as F

import networkx as nx

from mabsense.reference.domains import Monitoring, grid_graph

__all__ = ["CASES", "case_ids"]


def _grid(w: int, h: int, unsensed: object = "stationary", x0: int = 0) -> Monitoring:
    m = w * h
    return Monitoring.from_graph(
        grid_graph(w, h),
        x0=x0,
        prior=[F(1 + (3 * i) % 17, 20) for i in range(m)],
        sensed=[(F(i % 5, 20), F(16 + i % 5, 20)) for i in range(m)],
        unsensed=unsensed,
        grid=(w, h),
    )


CASES: dict[str, Monitoring] = {
    "one-cell": _grid(1, 1),
    "2x1-case1": _grid(2, 1),
    "3x1-case1-middle": _grid(3, 1, x0=1),
    "2x2-case1": _grid(2, 2),
    "2x2-case2": _grid(2, 2, "same"),
    "3x1-own-chains": _grid(3, 1, [(F(1, 10), F(9, 10))] * 3),
    "triangle-case2": Monitoring.from_graph(
        nx.cycle_graph(3),
        x0=2,
        prior=[F(1, 2), F(1, 3), F(4, 5)],
        sensed=[(F(1, 4), F(3, 4)), (F(0), F(1)), (F(1, 2), F(1, 2))],
        unsensed="same",
    ),
    "3x2-case1": _grid(3, 2, x0=4),
}


def case_ids() -> list[str]:
    """The case names, for ``pytest.mark.parametrize(..., ids=...)``."""
    return list(CASES)
