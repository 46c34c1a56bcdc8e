"""Size estimates in closed form, checked before any work starts.

A full belief tree to depth T from internal state x0 has

    N(x, 0) = 1,   N(x, h) = 1 + sum_{a in A(x)} |Z| N(f_a(x), h - 1)

nodes (every action, every observation).  Memoisation and observations of
probability 0 make a real search smaller, so N is an upper bound; the exact
reference and exhaustive search refuse an instance whose N exceeds their limit.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from mabsense.reference.model import MOMDP

__all__ = ["belief_tree_size", "exact_tree_size"]


def belief_tree_size(
    x0: object, successors: Callable[[object], Sequence[object]], z: int, horizon: int
) -> int:
    """Belief nodes of a full belief tree to depth ``horizon`` from internal state x0.

    Every action leads to internal state ``successors(x)[i]`` and branches on all z
    observations; 1 + sum over actions of z * size(successor, h - 1), memoised.
    """
    memo: dict[tuple[object, int], int] = {}

    def count(x: object, h: int) -> int:
        if h == 0:
            return 1
        if (x, h) not in memo:
            memo[(x, h)] = 1 + sum(z * count(y, h - 1) for y in successors(x))
        return memo[(x, h)]

    return count(x0, horizon)


def exact_tree_size(problem: MOMDP, horizon: int) -> int:
    """Belief nodes of the three belief trees ``mabsense exact`` builds.

    An upper bound (memoisation and zero-probability observations make the
    real count smaller): the tree of P from x_0, plus twice the tree of the
    universal relaxation (P_u and P_k share beliefs but not values).
    """
    z = len(problem.observations)
    successors = lambda x: [problem.successor[(x, a)] for a in problem.actions[x]]  # noqa: E731
    branching = len(problem.action_order) * z
    relaxed = sum(branching**d for d in range(horizon + 1))
    return belief_tree_size(problem.x0, successors, z, horizon) + 2 * relaxed
