"""mabsense.reference.factored: the exact reference on factored beliefs (issue 11).

For MOMDPs whose belief stays a product of per-arm marginals (the monitoring
domain in Case 1 and Case 2, and every MOMDP ``whittle.arms_from_momdp``
accepts), exact beliefs are per-arm Fractions and every value an exact
information number: the same numbers as the joint reference, without its
2^12 limit on the joint state space.

Modules: ``model`` (FactoredModel, FactoredBelief), ``value_iteration``
(eq. 3: FactoredSolver, solve), ``relaxations`` (eq. 6: bounds; the Lagrangian
bound of reference/whittle.py at any factored belief), ``limits``
(closed-form tree sizes), ``command`` (``mabsense exact`` in factored mode).  Its
benchmark is ``mabsense bench --fast factored`` (fast/experiments/bench/factored.py).

    from mabsense.reference.factored import FactoredModel, solve
    model = FactoredModel.from_monitoring(spec)          # or .from_momdp(momdp)
    b = model.belief(x, [Fraction(1, 3)] * spec.cells)   # P(Y_i = 1) per cell
    s = solve(model, b, horizon=3)  # s.value, s.q_values, s.optimal_actions, ...
"""

from mabsense.reference.factored.limits import tree_size, tree_sizes
from mabsense.reference.factored.model import (
    FactoredBelief,
    FactoredModel,
    NotFactored,
    joint_factors,
)
from mabsense.reference.factored.relaxations import (
    FactoredBounds,
    bounds,
    lagrangian_minimum,
    lagrangian_relaxation,
)
from mabsense.reference.factored.value_iteration import FactoredSolver, Tables, solve

__all__ = [
    "FactoredBelief",
    "FactoredBounds",
    "FactoredModel",
    "FactoredSolver",
    "NotFactored",
    "Tables",
    "bounds",
    "joint_factors",
    "lagrangian_minimum",
    "lagrangian_relaxation",
    "solve",
    "tree_size",
    "tree_sizes",
]
