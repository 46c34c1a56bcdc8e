"""What the benchmarks share: the paper's grids started at the centre, random beliefs.

Every benchmark and the scaling report (fast/experiments/reports/scaling.py) draw their
instances and beliefs here, so that two benchmarks with one seed time the same
decisions.
"""

from __future__ import annotations

import numpy as np

from mabsense.fast.model.belief import Belief
from mabsense.fast.model.problem import FactoredProblem
from mabsense.reference.paper import centre_cell, paper_instance

__all__ = ["grid_problem", "random_beliefs"]


def grid_problem(seed: int, case: str = "1", size: int = 6) -> FactoredProblem:
    """A size x size instance of Section VI (``paper_instance(default_rng(seed), case)``)
    started at its centre cell (21 on the 6 x 6 grid)."""
    spec = paper_instance(np.random.default_rng(seed), case, width=size, height=size)
    return FactoredProblem.from_monitoring(spec.with_x0(centre_cell(size, size)))


def random_beliefs(problem: FactoredProblem, n: int, rng: np.random.Generator) -> list[Belief]:
    """n beliefs with x uniform over the cells and P(Y_i = 1) ~ U[0, 1]."""
    m = problem.cells
    return [Belief(int(rng.integers(m)), rng.uniform(0.0, 1.0, m)) for _ in range(n)]
