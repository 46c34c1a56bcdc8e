"""The exact values that decide what enclosures cannot: the exact factored mode.

Certification (module ``certificate``) needs the exact reference only where two
enclosures overlap at every precision tried: an exact tie between two root actions,
or a bound exactly equal to V*.  It asks for exactly two things, through this module:

* :func:`exact_root` — V*_T(b0), Q*_T(b0, a) for a in A(x0) and the exact optimal set;
* :func:`exact_root_bound` — the exact RTBSS root bound max_a U(b0, a) of one bound
  code (``pu``, ``pk``, ``whittle``, ``whittle-k``; fast/search/rtbss.py).

Both answer from the exact factored mode (reference/factored/: per-cell Fractions,
values in Q + span{ln p}), for any number of cells, any n_i and |Z|.  Every monitoring
problem is factored (Corollary 1, eqs. 9-10: the belief stays a product of per-cell
marginals), so the factored mode applies wherever the joint reference
(``spec.to_momdp()``, at most 4096 joint values) did, with the same exact numbers
(proofs_check/test_factored_equivalence.py), and beyond it: a 6 x 6 grid at T = 4
(issue 23 item 5).  The joint mode is therefore not used here.  The factored mode
refuses, with :class:`ExactModeUnavailable` and its reason, an instance whose tree of
V* is estimated (closed form, reference/factored/limits.py) above
:data:`MAX_EXACT_NODES` belief nodes or whose exact integers may exceed
``limits.MAX_DIGITS_FACTORED`` digits; certification then reports the comparison as
undecided, with that reason, rather than guess.
"""

from __future__ import annotations

from collections.abc import Hashable
from dataclasses import dataclass
from fractions import Fraction

from mabsense.core import check_horizon
from mabsense.reference.domains import Monitoring
from mabsense.reference.exact import InfoNumber, fresh_basis, max_with_ties

__all__ = [
    "BOUND_NAMES",
    "MAX_EXACT_NODES",
    "ExactModeUnavailable",
    "ExactRoot",
    "exact_root",
    "exact_root_bound",
]

#: The RTBSS root bounds certification knows (fast/search/bounds.py codes).
BOUND_NAMES = ("pu", "pk", "whittle", "whittle-k")
#: The exact factored mode is not asked for trees of V* estimated above this (the
#: default --max-nodes of ``mabsense exact``; 6 x 6 at T = 4 is about 1.2e4).
MAX_EXACT_NODES = 200_000


class ExactModeUnavailable(RuntimeError):
    """The exact reference cannot solve this instance (its size estimates are too large)."""


@dataclass(frozen=True)
class ExactRoot:
    """Exact V*_T(b0), Q*_T(b0, a) and the exact optimal set (ties included).

    Attributes:
        value: V*_T(b0), nats.
        q_values: {a: Q*_T(b0, a)} for a in A(x0).
        optimal_actions: every a with Q*_T(b0, a) = V*_T(b0), in index order.
    """

    value: InfoNumber
    q_values: dict[Hashable, InfoNumber]
    optimal_actions: tuple[Hashable, ...]


def _factored(spec: Monitoring, horizon: int):
    """The factored model of ``spec``, or ExactModeUnavailable when its estimates are
    above the limits (module docstring)."""
    from mabsense.reference.factored.limits import tree_size
    from mabsense.reference.factored.model import FactoredModel
    from mabsense.reference.limits import MAX_DIGITS_FACTORED, exact_digits

    model = FactoredModel.from_monitoring(spec)
    size = tree_size(model, model.x0, horizon)
    if size > MAX_EXACT_NODES:
        raise ExactModeUnavailable(
            f"the exact factored mode estimates about {size} belief nodes for V* at "
            f"T = {horizon}, above its limit of {MAX_EXACT_NODES}"
        )
    digits = exact_digits(spec, horizon).digits
    if digits > MAX_DIGITS_FACTORED:
        raise ExactModeUnavailable(
            f"the exact factored mode would meet integers of up to {digits} digits at "
            f"T = {horizon}, above its limit of {MAX_DIGITS_FACTORED}"
        )
    return model


def exact_root(spec: Monitoring, horizon: int) -> ExactRoot:
    """V*_T(b0), every Q*_T(b0, a) and the optimal set, exactly (module docstring).

    Raises ExactModeUnavailable when the instance is above the exact mode's limits.
    """
    from mabsense.reference.factored.value_iteration import FactoredSolver

    horizon = check_horizon(horizon)
    model = _factored(spec, horizon)
    with fresh_basis():
        solver = FactoredSolver(model)
        q = solver.q_values(solver.key(model.initial_belief()), horizon)
    value, best = max_with_ties(q.items())
    return ExactRoot(value, q, tuple(best))


def exact_root_bound(spec: Monitoring, horizon: int, bound: str) -> InfoNumber:
    """The exact RTBSS root bound max_a U(b0, a) of ``bound`` (module docstring).

        U(b0, a) = R(b0, a) + gamma sum_z p(z | b0, a) U_{T-1}(tau(b0, a, z)),

    U_0 = 0 (so the root bound is V*_1 at T = 1), U_h = V_u^{pi_G}_h (pu),
    V_k^{pi_G}_h with the action set A-hat_{h-1}(a) of the child's cell a (pk), or the
    exact grid minimum of the Lagrangian bound, plain or k-step from the child's cell
    (whittle, whittle-k).  Raises ExactModeUnavailable like :func:`exact_root`.
    """
    from mabsense.reference.factored.relaxations import lagrangian_minimum
    from mabsense.reference.factored.value_iteration import FactoredSolver, Tables

    horizon = check_horizon(horizon)
    if bound not in BOUND_NAMES:
        raise ValueError(f"bound: expected one of {list(BOUND_NAMES)}, got {bound!r}")
    model = _factored(spec, horizon)
    with fresh_basis():
        tables = Tables()
        solver = FactoredSolver(model, tables)
        key = solver.key(model.initial_belief())

        def greedy(child: object, actions: tuple, h: int) -> InfoNumber:
            sub = model.relaxation(actions)
            relaxed = FactoredSolver(sub, tables)
            return relaxed.greedy_value(relaxed.key(model.relaxed_belief(child, sub)), h)

        best: InfoNumber | None = None
        for a in model.actions[model.x0]:
            arm, successor = model.arm_index[a], model.successor[(model.x0, a)]
            value = solver.reward(key, arm)
            if horizon > 1:
                h = horizon - 1
                future = InfoNumber(0)
                for eta, child_key in solver.children(key, arm, successor):
                    child = solver.belief(child_key)
                    if bound == "pu":
                        u = greedy(child, model.relaxed_actions(), h)
                    elif bound == "pk":
                        u = greedy(child, model.relaxed_actions(child.x, h - 1), h)
                    else:
                        variant = "plain" if bound == "whittle" else "k"
                        u = lagrangian_minimum(model, child, h, variant, refine=False).grid_value
                    future = future + u * Fraction(eta)
                value = value + future * model.discount
            if best is None or value > best:
                best = value
    return best
