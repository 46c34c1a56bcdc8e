"""The settings of the built-in search planners and their registry entries.

    decision = plan(RTBSS(bound="whittle-k"), problem, belief, horizon=6)

* :class:`Exhaustive` — eq. (3) over the full belief tree (fast/search/exhaustive.py).
* :class:`RTBSS` — branch and bound with V^{pi_G} and an upper bound of
  fast/search/bound_registry.py (fast/search/rtbss.py, fast/search/bounds.py).
* :class:`POMCP` — UCT over the belief MDP with the exact reward (fast/search/pomcp.py).
* :class:`Anytime` — best-first search with L <= V* <= U and a gap (fast/search/anytime.py).
* :class:`Index` — the Lagrangian index policy with a certified gap (fast/search/index.py).

The greedy and random policies are in fast/search/baselines.py.  Each class is frozen
settings with the planner protocol's ``search`` (fast/search/registry.py), each field
documented with its default; a field declared with ``option`` is a command-line flag of
``mabsense plan`` and ``mabsense simulate``.  :data:`ENTRIES` registers them.

This module imports no numba, numpy or exact-side code, so the command line builds its
parser and refuses bad options without loading a kernel: each ``search`` imports its
planner's module when it first runs, and the size checks import fast/search/limits.py
when they first run.  The kernel modules never import this one (they take the fields as
arguments), so no edit here invalidates numba's cache (fast/numba_cache.py).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from typing import TYPE_CHECKING

from mabsense.fast.search.bound_registry import (
    BOUNDS,
    DEFAULT_BOUND,
    VALID_BOUNDS,
    bound_code,
    valid_bound_code,
)
from mabsense.fast.search.registry import Option, PlannerEntry, SearchSize, option
from mabsense.options import nonnegative_float, positive_float, positive_int

if TYPE_CHECKING:
    import numpy as np

    from mabsense.fast.model.belief import Belief
    from mabsense.fast.model.problem import FactoredProblem
    from mabsense.fast.search.decision import Decision

__all__ = [
    "ENTRIES",
    "LOWER_BOUNDS",
    "POLICIES",
    "POMCP",
    "ROLLOUTS",
    "RTBSS",
    "Anytime",
    "Exhaustive",
    "Index",
]

LOWER_BOUNDS = ("greedy", "none")
ROLLOUTS = ("random", "greedy")
#: Default policies of the anytime planner's lower bound.
POLICIES = ("greedy", "index")


@dataclass(frozen=True)
class Exhaustive:
    """Exhaustive search of eq. (3) to depth T (fast/search/exhaustive.py): V* exactly
    up to float64 rounding, and an optimal action (ties to the lowest cell).  No settings;
    its cost is the full belief tree, about (2 |A(x)|)^T nodes."""

    def search(
        self,
        problem: FactoredProblem,
        belief: Belief,
        horizon: int,
        *,
        rng: np.random.Generator | None,
        tree: bool,
    ) -> Decision:
        """The planner protocol (fast/search/registry.py)."""
        from mabsense.fast.search import exhaustive

        return exhaustive.decision(problem, belief, horizon, tree=tree)


@dataclass(frozen=True)
class RTBSS:
    """RTBSS branch and bound (Ross et al. 2008, Algorithm 3.2; fast/search/rtbss.py).

    Attributes:
        bound: the upper bound U, default ``"whittle-k"`` (valid): ``"none"`` (+inf, then RTBSS is
            exhaustive search), ``"pu"`` (V_u^{pi_G}, all cells sensable),
            ``"pk"`` (V_k^{pi_G}, k = h - 1: the cells within distance h of x; the
            paper's greedy bounds, not valid in general), ``"whittle"`` or
            ``"whittle-k"`` (the Lagrangian bound of reference/whittle.py, plain or
            k-step: valid, so RTBSS returns V* and an optimal action; fast/search/whittle.py).
            The names and what each needs:
            fast/search/bound_registry.py.
        lower: the lower bound L, default ``"greedy"`` (V^{pi_G}, with the greedy
            action as the incumbent) or ``"none"`` (-inf).
    """

    bound: str = option(
        DEFAULT_BOUND,
        flag="--bound",
        choices=[b.name for b in BOUNDS],
        help=f"upper bound U (default {DEFAULT_BOUND}, valid; pu/pk: the paper's greedy "
        "bounds, not valid)",
    )
    lower: str = "greedy"

    def __post_init__(self) -> None:
        bound_code(self.bound)
        if self.lower not in LOWER_BOUNDS:
            raise ValueError(f"lower: expected one of {list(LOWER_BOUNDS)}, got {self.lower!r}")

    def search(
        self,
        problem: FactoredProblem,
        belief: Belief,
        horizon: int,
        *,
        rng: np.random.Generator | None,
        tree: bool,
    ) -> Decision:
        """The planner protocol (fast/search/registry.py)."""
        from mabsense.fast.search import rtbss

        return rtbss.decision(
            problem, belief, horizon, bound=self.bound, lower=self.lower, tree=tree
        )


@dataclass(frozen=True)
class POMCP:
    """UCT over the belief MDP with the exact factored belief (fast/search/pomcp.py).

    Attributes:
        simulations: simulations from the root, default 1000 (>= 1; the tree
            takes about 48 (D + 1) bytes per simulation, D = max |A(x)|).
        exploration: the UCB1 constant c in nats, default 1.0 (>= 0; the return
            over T steps is at most ln 2 (1 - gamma^T) / (1 - gamma)).
        rollout: the rollout policy, default ``"random"`` (uniform over A(x)) or
            ``"greedy"`` (pi_G).
    """

    simulations: int = option(
        1000, flag="--sims", type=positive_int, help="simulations (default 1000)"
    )
    exploration: float = 1.0
    rollout: str = option(
        "random", flag="--rollout", choices=ROLLOUTS, help="rollout policy (default random)"
    )

    def __post_init__(self) -> None:
        n = self.simulations
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ValueError(f"simulations: expected an integer >= 1, got {n!r}")
        c = self.exploration
        if isinstance(c, bool) or not isinstance(c, int | float) or not math.isfinite(c) or c < 0:
            raise ValueError(f"exploration: expected a finite number >= 0, got {c!r}")
        if self.rollout not in ROLLOUTS:
            raise ValueError(f"rollout: expected one of {list(ROLLOUTS)}, got {self.rollout!r}")

    def search(
        self,
        problem: FactoredProblem,
        belief: Belief,
        horizon: int,
        *,
        rng: np.random.Generator | None,
        tree: bool,
    ) -> Decision:
        """The planner protocol (fast/search/registry.py); ``rng`` is required."""
        from mabsense.fast.search import pomcp

        return pomcp.decision(problem, belief, horizon, rng=rng, tree=tree, **asdict(self))


#: The lookahead's help, shared by the anytime planner and the index policy (one flag).
_LOOKAHEAD_HELP = "steps of each cell's index (default 4, 1..12)"
_VALID_HELP = f"a valid upper bound (default {DEFAULT_BOUND})"


@dataclass(frozen=True)
class Anytime:
    """Best-first search with a certified gap (fast/search/anytime.py, module docstring).

    Attributes:
        bound: the valid upper bound U, default ``"whittle-k"`` (a name of
            ``bound_registry.VALID_BOUNDS``).
        policy: the default policy of the lower bound below the frontier, default
            ``"greedy"`` (pi_G) or ``"index"`` (fast/search/index.py).
        lookahead: the index policy's lookahead H, default 4 (1..12; unused by greedy).
        gap: stop when U(root) - L(root) <= gap, default 0.0 (nats, >= 0).
        relative_gap: stop when U(root) - L(root) <= relative_gap * U(root), default 0.0
            (>= 0; 0.01 is 1%).
        time_limit: stop after this many seconds, default None (no limit; > 0).
        max_nodes: stop before the tree could exceed this many belief nodes, default
            500000 (>= 1; about 330 bytes each).
        trees: where ``whittle-k`` is computed, default ``"auto"`` (fast/search/arms.py's
            compact trees when fast/search/whittle.py's would exceed 1e6 nodes), or
            ``"whittle"``, ``"compact"`` (the same values either way).
    """

    bound: str = option(DEFAULT_BOUND, flag="--bound", choices=VALID_BOUNDS, help=_VALID_HELP)
    policy: str = option(
        "greedy", flag="--policy", choices=POLICIES, help="default policy of L (default greedy)"
    )
    lookahead: int = option(
        4,
        flag="--lookahead",
        type=positive_int,
        help=_LOOKAHEAD_HELP,
        condition=("policy", "index", "the index policy (--policy index)"),
    )
    gap: float = option(
        0.0,
        flag="--gap",
        type=nonnegative_float,
        metavar="EPS",
        help="stop at U - L <= EPS nats (default 0)",
    )
    relative_gap: float = option(
        0.0,
        flag="--relative-gap",
        type=nonnegative_float,
        metavar="R",
        help="stop at U - L <= R * U (0.01: 1%)",
    )
    time_limit: float | None = option(
        None, flag="--time-limit", type=positive_float, metavar="S", help="stop after S seconds"
    )
    max_nodes: int = option(
        500_000,
        flag="--max-nodes",
        type=positive_int,
        metavar="N",
        help="stop before N belief nodes (default 500000)",
    )
    trees: str = "auto"

    def __post_init__(self) -> None:
        from mabsense.fast.search.arms import check_trees  # the kernels' module: on use
        from mabsense.fast.search.index import check_lookahead

        valid_bound_code(self.bound)
        check_trees(self.trees, self.bound)
        if self.policy not in POLICIES:
            raise ValueError(f"policy: expected one of {list(POLICIES)}, got {self.policy!r}")
        check_lookahead(self.lookahead)
        for name in ("gap", "relative_gap"):
            g = getattr(self, name)
            number = isinstance(g, int | float) and not isinstance(g, bool)
            if not number or not math.isfinite(g) or g < 0:
                raise ValueError(f"{name}: expected a finite number >= 0, got {g!r}")
        t = self.time_limit
        if t is not None and (
            isinstance(t, bool) or not isinstance(t, int | float) or not math.isfinite(t) or t <= 0
        ):
            raise ValueError(f"time_limit: expected None or a finite number > 0 (s), got {t!r}")
        n = self.max_nodes
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ValueError(f"max_nodes: expected an integer >= 1, got {n!r}")

    def search(
        self,
        problem: FactoredProblem,
        belief: Belief,
        horizon: int,
        *,
        rng: np.random.Generator | None,
        tree: bool,
    ) -> Decision:
        """The planner protocol (fast/search/registry.py)."""
        from mabsense.fast.search import anytime

        return anytime.search(problem, belief, horizon, tree=tree, **asdict(self))


@dataclass(frozen=True)
class Index:
    """The Lagrangian index policy with a certified gap (fast/search/index.py, module
    docstring).

    Attributes:
        lookahead: H, default 4 (1..12): a cell's index is computed over min(t, H) steps of
            its single-cell problem; 1 is the greedy policy.
        bound: the valid upper bound of the certificate, default ``"whittle-k"`` (a name of
            ``bound_registry.VALID_BOUNDS``).
        trees: where ``whittle-k`` is computed, default ``"auto"`` (as ``Anytime.trees``).
    """

    lookahead: int = option(4, flag="--lookahead", type=positive_int, help=_LOOKAHEAD_HELP)
    bound: str = option(DEFAULT_BOUND, flag="--bound", choices=VALID_BOUNDS, help=_VALID_HELP)
    trees: str = "auto"

    def __post_init__(self) -> None:
        from mabsense.fast.search.arms import check_trees  # the kernels' module: on use
        from mabsense.fast.search.index import check_lookahead

        check_lookahead(self.lookahead)
        valid_bound_code(self.bound)
        check_trees(self.trees, self.bound)

    def search(
        self,
        problem: FactoredProblem,
        belief: Belief,
        horizon: int,
        *,
        rng: np.random.Generator | None,
        tree: bool,
    ) -> Decision:
        """The planner protocol (fast/search/registry.py)."""
        from mabsense.fast.search import index

        return index.search(problem, belief, horizon, tree=tree, **asdict(self))


# -- the registry entries -----------------------------------------------------------------

#: The tree searches' size limit (``mabsense plan``'s --max-nodes; fast/search/limits.py).
TREE_LIMIT = Option(
    "--max-nodes",
    "refuse full belief trees above N nodes (rtbss: its worst case; default 1e9)",
    type=positive_int,
    metavar="N",
)
#: The anytime planner's plot of L and U (``mabsense plan --trace``).
TRACE = Option("--trace", "plot L and U against time", metavar="FILE.png")


def _sized(name: str) -> Callable[..., SearchSize]:
    """The size check ``name`` of fast/search/limits.py, imported when it first runs
    (it uses the exact side's size helpers, which import sympy)."""

    def check(
        problem: FactoredProblem,
        settings: object,
        horizon: int,
        *,
        max_nodes: int | None,
        tree: bool,
        tree_nodes: int = 0,
    ) -> SearchSize:
        from mabsense.fast.search import limits

        sized = getattr(limits, name)
        return sized(
            problem, settings, horizon, max_nodes=max_nodes, tree=tree, tree_nodes=tree_nodes
        )

    check.__name__ = check.__qualname__ = name
    return check


def _rtbss_variants(settings: RTBSS | None) -> tuple[RTBSS, ...]:
    if settings is not None:
        return (settings,)
    return (*(RTBSS(b.name) for b in BOUNDS), RTBSS("pk", "none"))


def _pomcp_variants(settings: POMCP | None) -> tuple[POMCP, ...]:
    if settings is not None:
        return (settings,)
    return (POMCP(8), POMCP(8, rollout="greedy"))


def _with_compact(chosen: tuple, **compact: object) -> tuple:
    """``chosen`` and, for each with ``whittle-k`` on ``"auto"`` trees, its settings on the
    compact trees of fast/search/arms.py, which the warm-up's small problem would not reach."""
    extra = [
        replace(s, trees="compact", **compact)
        for s in chosen
        if s.bound == "whittle-k" and s.trees == "auto"
    ]
    return (*chosen, *extra)


def _anytime_variants(settings: Anytime | None) -> tuple[Anytime, ...]:
    chosen = (Anytime(), Anytime(policy="index")) if settings is None else (settings,)
    return _with_compact(chosen, time_limit=None, max_nodes=50)


def _index_variants(settings: Index | None) -> tuple[Index, ...]:
    return _with_compact((Index(),) if settings is None else (settings,))


#: The built-in search planners, in the order of the command line and the reports.
ENTRIES = (
    PlannerEntry(
        "exhaustive",
        Exhaustive,
        "eq. (3) over the full belief tree: V* and an optimal action",
        command_options=(TREE_LIMIT,),
        size_check=_sized("exhaustive_size"),
    ),
    PlannerEntry(
        "rtbss",
        RTBSS,
        "branch and bound with an upper bound U and the greedy lower bound",
        command_options=(TREE_LIMIT,),
        size_check=_sized("rtbss_size"),
        warm=_rtbss_variants,
    ),
    PlannerEntry(
        "pomcp",
        POMCP,
        "UCT over the belief MDP with the exact reward",
        needs_rng=True,
        size_check=_sized("pomcp_size"),
        warm=_pomcp_variants,
    ),
    PlannerEntry(
        "anytime",
        Anytime,
        "best-first search with a certified gap L <= V* <= U",
        command_options=(TRACE,),
        size_check=_sized("anytime_size"),
        warm=_anytime_variants,
    ),
    PlannerEntry(
        "index",
        Index,
        "the Lagrangian index policy with a certified gap",
        size_check=_sized("index_size"),
        warm=_index_variants,
    ),
)
