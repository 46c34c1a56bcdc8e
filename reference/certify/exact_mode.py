"""The exact values that decide what enclosures cannot: the plug of the exact factored mode.

Certification (module ``certificate``) needs the exact reference only where two
enclosures overlap at every precision tried: an exact tie between two root actions,
or a bound exactly equal to V*.  It asks for exactly two things, through this module:

* :func:`exact_root` — V*_T(b0), Q*_T(b0, a) for a in A(x0) and the exact optimal set;
* :func:`exact_root_bound` — the exact RTBSS root bound max_a U(b0, a) of one bound
  code (``pu``, ``pk``, ``whittle``, ``whittle-k``; fast/search/rtbss.py).

THE PLUG.  Today both run on the joint exact reference (value_iteration.py,
relaxations.py, whittle.py on ``spec.to_momdp()``), which stops at
:data:`~mabsense.reference.model.MAX_JOINT_STATES` joint values (12 cells) and at
:data:`MAX_EXACT_NODES` belief nodes.  The exact factored mode of issue 11 item 1
plugs in here: these two functions keep their signatures and answer from the factored
mode for any factored problem.  Beyond the joint reference's reach they raise
:class:`ExactModeUnavailable`, and certification reports the comparison as undecided
rather than guess.
"""

from __future__ import annotations

from collections.abc import Hashable
from dataclasses import dataclass
from fractions import Fraction

from mabsense.reference.domains import Monitoring
from mabsense.reference.exact import InfoNumber, max_with_ties
from mabsense.reference.model import MAX_JOINT_STATES, ProblemError
from mabsense.reference.value_iteration import check_horizon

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
#: The joint exact reference is not asked for belief trees estimated above this.
MAX_EXACT_NODES = 200_000


class ExactModeUnavailable(RuntimeError):
    """The exact reference cannot solve this instance (too large for the joint mode)."""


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


def _joint(spec: Monitoring, horizon: int):
    """The joint MOMDP of ``spec``, or ExactModeUnavailable when it is too large."""
    from mabsense.reference.limits import exact_tree_size

    if 2**spec.cells > MAX_JOINT_STATES:
        raise ExactModeUnavailable(
            f"{spec.cells} cells: the joint exact reference handles at most 12 "
            "(the exact factored mode plugs in here)"
        )
    try:
        problem = spec.to_momdp()
    except ProblemError as error:
        raise ExactModeUnavailable(str(error)) from None
    size = exact_tree_size(problem, horizon)
    if size > MAX_EXACT_NODES:
        raise ExactModeUnavailable(
            f"about {size} belief nodes at T = {horizon} (limit {MAX_EXACT_NODES})"
        )
    return problem


def exact_root(spec: Monitoring, horizon: int) -> ExactRoot:
    """V*_T(b0), every Q*_T(b0, a) and the optimal set, exactly (module docstring).

    Raises ExactModeUnavailable when no exact mode can solve the instance.
    """
    from mabsense.reference.belief import initial_belief
    from mabsense.reference.value_iteration import ValueIteration

    horizon = check_horizon(horizon)
    problem = _joint(spec, horizon)
    vi = ValueIteration(problem)
    b0 = initial_belief(problem)
    q = {a: vi.q_value(b0, a, horizon) for a in problem.actions[b0.x]}
    value, best = max_with_ties(q.items())
    return ExactRoot(value, q, tuple(best))


def exact_root_bound(spec: Monitoring, horizon: int, bound: str) -> InfoNumber:
    """The exact RTBSS root bound max_a U(b0, a) of ``bound`` (module docstring).

        U(b0, a) = R(b0, a) + gamma sum_z p(z | b0, a) U_{T-1}(tau(b0, a, z)),

    U_0 = 0 (so the root bound is V*_1 at T = 1), U_h = V_u^{pi_G}_h (pu),
    V_k^{pi_G}_h with the action set F^h({a}) of the child's cell a (pk), or the exact
    grid minimum of the Lagrangian bound, plain or k-step from the child's cell
    (whittle, whittle-k).  Raises ExactModeUnavailable like :func:`exact_root`.
    """
    from mabsense.reference.belief import initial_belief
    from mabsense.reference.relaxations import (
        k_step_relaxation,
        relaxed_belief,
        universal_relaxation,
    )
    from mabsense.reference.value_iteration import ValueIteration
    from mabsense.reference.whittle import lagrangian_minimum

    horizon = check_horizon(horizon)
    if bound not in BOUND_NAMES:
        raise ValueError(f"bound: expected one of {list(BOUND_NAMES)}, got {bound!r}")
    problem = _joint(spec, horizon)
    vi = ValueIteration(problem)
    b0 = initial_belief(problem)
    rewards: dict = {}
    universal = ValueIteration(universal_relaxation(problem), rewards) if bound == "pu" else None
    best: InfoNumber | None = None
    for a in problem.actions[b0.x]:
        value = vi.reward(b0, a)
        if horizon > 1:
            future = InfoNumber(0)
            for eta, child in vi.children(b0, a):
                h = horizon - 1
                if bound == "pu":
                    u = universal.greedy_value(relaxed_belief(child), h)
                elif bound == "pk":
                    pk = ValueIteration(k_step_relaxation(problem, a, h - 1), rewards)
                    u = pk.greedy_value(relaxed_belief(child), h)
                else:
                    variant = "plain" if bound == "whittle" else "k"
                    u = lagrangian_minimum(problem, child, h, variant, refine=False).grid_value
                future = future + u * Fraction(eta)
            value = value + future * problem.discount
        if best is None or value > best:
            best = value
    return best
