"""The six values of eq. (6) and of the paper's greedy bounds, on factored beliefs.

The same values as ``reference.relaxations.bounds`` (same k reading:
k = T - 1 at the root, A-hat_k = union of A(i) over F^k({x})), computed by
:class:`~mabsense.reference.factored.value_iteration.FactoredSolver` on P and
on the relaxations P_k and P_u (``FactoredModel.relaxation``), which share the
arms' tables.  A value whose estimated tree (module ``limits``) exceeds
``max_nodes`` is not computed: it is None and ``skipped`` says why.  V_u* of
a 6x6 grid at T = 4 is such a value (about 1.4e6 beliefs in Case 1).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Hashable
from dataclasses import dataclass, field

from mabsense.core import check_horizon
from mabsense.reference.exact import InfoNumber, compare, fresh_basis
from mabsense.reference.factored.limits import tree_sizes
from mabsense.reference.factored.model import FactoredBelief, FactoredModel
from mabsense.reference.factored.value_iteration import FactoredSolver, Tables
from mabsense.reference.whittle import VARIANTS, LagrangianMinimum, LagrangianRelaxation

__all__ = ["NAMES", "FactoredBounds", "bounds", "lagrangian_minimum", "lagrangian_relaxation"]

#: The values in the order of ``mabsense exact``.
NAMES = ("V_star", "V_greedy", "V_k_star", "V_u_star", "V_k_greedy", "V_u_greedy")


@dataclass(frozen=True)
class FactoredBounds:
    """The values of eq. (6) at one belief (``relaxations.Bounds``, with skips).

    A value is None when its estimated tree was above the limit; ``skipped``
    maps its name to the reason and ``estimated_nodes`` holds every estimate.
    """

    horizon: int
    k: int
    V_star: InfoNumber
    V_greedy: InfoNumber
    V_k_star: InfoNumber | None
    V_u_star: InfoNumber | None
    V_k_greedy: InfoNumber
    V_u_greedy: InfoNumber
    q_values: dict[Hashable, InfoNumber]
    optimal_actions: tuple[Hashable, ...]
    greedy_action: Hashable
    estimated_nodes: dict[str, int] = field(default_factory=dict)
    skipped: dict[str, str] = field(default_factory=dict)

    def values(self) -> dict[str, InfoNumber | None]:
        """The six values by name, in the order of ``mabsense exact`` (None: skipped)."""
        return {name: getattr(self, name) for name in NAMES}

    def inequalities(self) -> dict[str, bool | None]:
        """Which of the paper's (in)equalities hold, decided exactly (None: a value skipped)."""
        v = self

        def le(a: InfoNumber | None, b: InfoNumber | None) -> bool | None:
            return None if a is None or b is None else compare(a, b) <= 0

        def eq(a: InfoNumber | None, b: InfoNumber | None) -> bool | None:
            return None if a is None or b is None else a == b

        return {
            "V_greedy <= V_star": le(v.V_greedy, v.V_star),
            "V_star <= V_k_star": le(v.V_star, v.V_k_star),
            "V_k_star <= V_u_star": le(v.V_k_star, v.V_u_star),
            "V_k_star == V_k_greedy": eq(v.V_k_star, v.V_k_greedy),
            "V_u_star == V_u_greedy": eq(v.V_u_star, v.V_u_greedy),
            "V_star <= V_k_greedy": le(v.V_star, v.V_k_greedy),
            "V_star <= V_u_greedy": le(v.V_star, v.V_u_greedy),
        }


def bounds(
    problem: FactoredModel | object,
    belief: FactoredBelief | None = None,
    horizon: int = 1,
    k: int | None = None,
    max_nodes: int | None = None,
) -> FactoredBounds:
    """V*, V^{pi_G}, V_k*, V_u*, V_k^{pi_G}, V_u^{pi_G} at ``belief`` (default b_0), exactly.

    ``problem``: a FactoredModel, Monitoring or factored MOMDP.  ``k``
    defaults to horizon - 1.  With ``max_nodes``, a relaxation's V* whose
    estimated tree is larger is skipped (None, reason in ``skipped``); V*
    itself is never skipped here (the caller refuses the instance first, see
    ``factored.command``).  Runs over a fresh coprime basis (``exact.fresh_basis``).
    """
    check_horizon(horizon)
    model = FactoredModel.of(problem)
    with fresh_basis():
        belief = model.initial_belief() if belief is None else belief
        k = horizon - 1 if k is None else check_horizon(k, minimum=0)
        sizes = tree_sizes(model, belief.x, horizon, k)
        tables = Tables()
        original = FactoredSolver(model, tables)
        key = original.key(belief)
        relaxed = {}
        for name, actions in (
            ("k", model.relaxed_actions(belief.x, k)),
            ("u", model.relaxed_actions()),
        ):
            sub = model.relaxation(actions)
            solver = FactoredSolver(sub, tables)
            relaxed[name] = (solver, solver.key(model.relaxed_belief(belief, sub)))
        skipped = {}
        values: dict[str, InfoNumber | None] = {}
        for name, letter in (("V_k_star", "k"), ("V_u_star", "u")):
            if max_nodes is not None and sizes[name] > max_nodes:
                skipped[name] = (
                    f"not computed: its memoised belief tree is estimated at {sizes[name]} nodes "
                    f"(closed form, an upper bound), above the limit of {max_nodes}"
                )
                values[name] = None
            else:
                solver, rkey = relaxed[letter]
                values[name] = solver.value(rkey, horizon)
        ksolver, kkey = relaxed["k"]
        usolver, ukey = relaxed["u"]
        return FactoredBounds(
            horizon=horizon,
            k=k,
            V_star=original.value(key, horizon),
            V_greedy=original.greedy_value(key, horizon),
            V_k_star=values["V_k_star"],
            V_u_star=values["V_u_star"],
            V_k_greedy=ksolver.greedy_value(kkey, horizon),
            V_u_greedy=usolver.greedy_value(ukey, horizon),
            q_values=original.q_values(key, horizon),
            optimal_actions=original.optimal_actions(key, horizon),
            greedy_action=original.greedy_action(key),
            estimated_nodes=sizes,
            skipped=skipped,
        )


def lagrangian_relaxation(
    problem: FactoredModel | object,
    belief: FactoredBelief | None = None,
    horizon: int = 1,
    variant: str = "plain",
) -> LagrangianRelaxation:
    """The Lagrangian relaxation (reference/whittle.py, (L1)-(L2)) at any factored belief.

    ``whittle.relaxation`` takes a Monitoring at its prior or a joint belief; this takes
    the factors directly (any number of cells).  The "k" variant's earliest(a) is
    min{s >= 0 : a in A-hat_s(x)} (whittle note (iv)), from the model's internal dynamics.
    """
    horizon = check_horizon(horizon)
    if variant not in VARIANTS:
        raise ValueError(f"variant: expected one of {VARIANTS}, got {variant!r}")
    model = FactoredModel.of(problem)
    belief = model.initial_belief() if belief is None else belief
    if len(belief.marginals) != len(model.arms):
        raise ValueError(f"belief: expected {len(model.arms)} marginals")
    arms = tuple(
        dataclasses.replace(arm, belief=p)
        for arm, p in zip(model.arms, belief.marginals, strict=True)
    )
    earliest = dict.fromkeys(model.action_order, horizon)
    if variant == "k":
        for s in reversed(range(horizon)):
            for a in model.relaxed_actions(belief.x, s):
                earliest[a] = s
    else:
        earliest = dict.fromkeys(model.action_order, 0)
    steps = tuple(earliest[a] for a in model.action_order)
    return LagrangianRelaxation(arms, model.discount, horizon, steps, variant)


def lagrangian_minimum(
    problem: FactoredModel | object,
    belief: FactoredBelief | None = None,
    horizon: int = 1,
    variant: str = "plain",
    refine: bool = True,
) -> LagrangianMinimum:
    """min over lambda of B(lambda) at a factored belief, certified.

    As ``whittle.lagrangian_minimum``; a valid upper bound on V*_t(b) for either
    variant (whittle notes (ii)-(iv)).
    """
    return lagrangian_relaxation(problem, belief, horizon, variant).minimum(refine)
