"""Size limits of a fast search, in closed form, checked before anything is allocated.

The same name as ``mabsense.reference.limits`` (whose tree count and memory
helpers this module uses).  Every estimate is a formula in M (cells), D (the
largest |A(x)|), T (horizon) and the planner's settings; nothing here allocates,
searches or recurses, so ``--horizon 1000000000`` is refused in microseconds.

Assumptions (the arrays a search allocates, in bytes; fast/model/problem.py,
fast/model/information.py, fast/search/*.py):

* the search model of one horizon: the reach masks and sorted lists of
  ``_reach_table``, (M + 1)(T + 1) M (1 + 8) + 8 (M + 1)(T + 1), the rest-chain
  powers 16 M (T + 1), the distance table 8 M^2, and the action table, its counts and
  the chains, 8 M D + 24 M;
* the lazy belief: five M x T arrays and the order table, 48 M (T + 1), and its
  stacks, 80 (T + 1);
* RTBSS: the Whittle state, always allocated (its two-step scratch serves every
  bound): 64 M (T + 1); with ``whittle``/``whittle-k``
  also the arm trees, M (3^T - 1) / 2 + 1 nodes of 112 bytes (at most
  MAX_TREE_NODES, fast/search/whittle.py) and the caches, 2048 (M T + (M + 1)(T + 1)
  + T (T + 1));
* the anytime planner and the index policy: the Lagrangian bound's arm trees as RTBSS,
  or, where ``whittle-k`` comes from the compact trees of fast/search/arms.py
  (``uses_compact_trees``), those: for the worst cell x of the agent, the sum over the
  cells c within T moves of the nodes of a tree of T - max(dist(x, c) - 1, 0) steps
  (above DISTANCE_CELLS cells every c is taken at distance 1)
  (2^s - 1 in Case 1, (3^s - 1) / 2 otherwise; ``arm_tree_nodes``) at
  8 (4 + 2 |Z|) bytes each, the backward pass's scratch of T steps (2^T (T + 1) x 16
  bytes in Case 1, (3^T - 1) / 2 x 16 otherwise) and the caches, 2^CACHE_BITS x 48;
* POMCP: the tree of n + 1 belief nodes, (n + 1)(48 + 48 D) + 64, and one batch of
  uniforms, min(n, BATCH) x 2T x 8;
* ``--tree``: the recorded nodes at TREE_NODE_BYTES each, the networkx graph and its
  GraphML text included: at most twice the belief nodes of the full tree for
  exhaustive search, (n + 1)(D + 1) for POMCP; RTBSS's tree is usually far smaller
  than its worst case, so it is sized by a first search (:func:`check_tree`).

Exhaustive search and RTBSS recurse once per depth in numba (fast/search/exhaustive.py,
rtbss.py); with the 8 MiB stack of a Linux main thread a path-shaped tree crashed
the process at depth 3e4 (exhaustive) and 2e4 (RTBSS), so MAX_DEPTH = 1000 keeps a
margin of 20 (measured with a one-cell problem whose observations are certain).
RTBSS can search the whole tree in the worst case, so it is refused, like
exhaustive search, when the full tree exceeds ``max_nodes``.  Checked by
tests/test_faults_limits.py.

Each planner's check is its registry entry's ``size_check`` (fast/search/registry.py):
:func:`exhaustive_size`, :func:`rtbss_size`, :func:`pomcp_size`, :func:`anytime_size`,
:func:`index_size` here, a plugin's own elsewhere; :func:`check_search` and
:func:`search_memory` call it, so no planner is named outside its own check.  RTBSS's
bound-specific part (the Lagrangian arm trees) follows the bound's record
(fast/search/bound_registry.py, ``Bound.whittle``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from mabsense.core import LimitError, format_bytes, format_count, memory_limit
from mabsense.fast.search.arms import CACHE_BITS as ARMS_CACHE_BITS
from mabsense.fast.search.arms import uses_compact_trees
from mabsense.fast.search.bound_registry import bound_named
from mabsense.fast.search.registry import SearchSize, entry_for
from mabsense.fast.search.whittle import MAX_TREE_NODES
from mabsense.reference.limits import belief_tree_size, describe_tree

if TYPE_CHECKING:
    from mabsense.fast.model.problem import FactoredProblem
    from mabsense.fast.search.registry import Planner
    from mabsense.fast.search.settings import POMCP, RTBSS, Anytime, Exhaustive, Index

__all__ = [
    "MAX_DEPTH",
    "TREE_NODE_BYTES",
    "SearchMemory",
    "anytime_size",
    "check_search",
    "check_tree",
    "exhaustive_size",
    "index_size",
    "pomcp_size",
    "rtbss_size",
    "search_memory",
]

#: Deepest recursion of exhaustive search and RTBSS (module docstring).
MAX_DEPTH = 1000
#: Bytes per node of a ``--tree`` export (trace, networkx graph, GraphML text).
TREE_NODE_BYTES = 3000
#: fast/search/pomcp.py: simulations per numba call.
POMCP_BATCH = 4096
#: fast/search/whittle.py: bytes per arm-tree node, and the cache slots.
WHITTLE_NODE_BYTES = 112
WHITTLE_CACHE_SLOTS = 64
#: The field a memory refusal names: the input that sets the largest part.
PART_FIELDS = {
    "reach tables": "grid",
    "belief": "horizon",
    "Whittle state": "grid",
    "Whittle arm trees": "horizon",
    "compact arm trees": "horizon",
    "POMCP tree": "sims",
    "random numbers": "horizon",
    "--tree": "tree",
}


@dataclass(frozen=True)
class SearchMemory:
    """Estimated bytes of one decision, by part (module docstring), and their total."""

    parts: dict[str, int]

    @property
    def total(self) -> int:
        """The sum of the parts."""
        return sum(self.parts.values())

    def largest(self) -> str:
        """The largest part, for a message."""
        name = max(self.parts, key=self.parts.__getitem__)
        return f"{name} {format_bytes(self.parts[name])}"


def _whittle_nodes_log10(m: int, horizon: int) -> float:
    """log10 of M (3^T - 1) / 2 + 1 without forming 3^T."""
    return math.log10(m / 2) + horizon * math.log10(3)


def _whittle_tree_parts(problem: FactoredProblem, horizon: int, max_nodes: int | None) -> int:
    """Bytes of fast/search/whittle.py's arm trees and caches, refused above
    MAX_TREE_NODES (``max_nodes`` None: the estimate alone)."""
    m, n = problem.cells, horizon + 1
    log_nodes = _whittle_nodes_log10(m, horizon)
    if max_nodes is not None and log_nodes > math.log10(MAX_TREE_NODES):
        raise LimitError(
            "horizon",
            f"the Lagrangian bound's arm trees of {m} cells at T={horizon} "
            f"have about 10^{log_nodes:.3g} nodes (at most {MAX_TREE_NODES}, growing as "
            "3^T per cell); use --bound pu, pk or none",
        )
    if log_nodes > 15:
        return 10**18  # far above any machine; refused
    trees = m * (3**horizon - 1) // 2 + 1
    caches = 32 * WHITTLE_CACHE_SLOTS * (m * horizon + (m + 1) * n + horizon * n)
    return WHITTLE_NODE_BYTES * trees + caches


#: Above this horizon the compact trees' estimate is not formed (far above any machine).
COMPACT_HORIZON = 60
#: Up to this many cells the compact trees are sized from every cell's graph distances (M x M
#: boolean tables, M^2 (D + 2) bytes, T passes: about 0.1 s for a 20 x 20 grid at T = 20);
#: above it every cell is taken within one move of the agent, an over-estimate (a run it
#: refuses can still be asked for with --max-memory).
DISTANCE_CELLS = 512


def _compact_tree_bytes(problem: FactoredProblem, horizon: int) -> int:
    """Bytes of the compact arm trees of fast/search/arms.py at the agent's worst cell
    (module docstring), from the graph distances of A(x) (no search model is built)."""
    if horizon > COMPACT_HORIZON:
        return 10**18  # far above any machine; refused
    m, obs = problem.cells, 2
    stationary = bool(problem.stationary)
    steps = np.arange(horizon + 1, dtype=object)
    per_tree = (2**steps - 1) if stationary else (3**steps - 1) // 2
    if m > DISTANCE_CELLS:
        nodes = m * int(per_tree[horizon])
    else:
        nodes = max(int(per_tree[left].sum()) for left in _steps_left(problem, horizon))
    scratch = (2**horizon * (horizon + 1)) if stationary else (3**horizon - 1) // 2
    return 8 * (4 + 2 * obs) * nodes + 16 * scratch + 48 * 2**ARMS_CACHE_BITS


def _steps_left(problem: FactoredProblem, horizon: int) -> np.ndarray:
    """left[x, c] = T - max(dist(x, c) - 1, 0) for the cells c within T moves of x, else 0:
    the steps of c's compact tree when the agent is at x (``arm_tree_nodes``)."""
    m = problem.cells
    before: list[list[int]] = [[] for _ in range(m)]  # the cells y with c in A(y)
    for y in range(m):
        for c in problem.action_set(y):
            before[c].append(y)
    width = max(len(ys) for ys in before)
    table = np.full((m, width), m, dtype=np.int64)  # column m: never reached
    for c, ys in enumerate(before):
        table[c, : len(ys)] = ys
    reach = np.zeros((m, m + 1), dtype=bool)  # reach[x, c]: c within n moves of x, n = 0..T
    reach[np.arange(m), np.arange(m)] = True
    left = np.zeros((m, m), dtype=np.int16)
    left[reach[:, :m]] = horizon
    for n in range(1, horizon + 1):
        grown = reach[:, :m] | reach[:, table].any(axis=2)
        left[grown & ~reach[:, :m]] = horizon - (n - 1)
        reach[:, :m] = grown
    return left


def _bound_parts(
    problem: FactoredProblem, horizon: int, bound: str, trees: str, max_nodes: int | None
) -> dict[str, int]:
    """The arm trees the anytime planner or the index policy builds for ``bound``."""
    record = bound_named(bound)
    if record.whittle is None:
        return {}
    if uses_compact_trees(problem, horizon, record.code, trees):
        return {"compact arm trees": _compact_tree_bytes(problem, horizon)}
    return {"Whittle arm trees": _whittle_tree_parts(problem, horizon, max_nodes)}


def _model_parts(problem: FactoredProblem, horizon: int) -> dict[str, int]:
    """The search model of one horizon and the lazy belief (module docstring)."""
    m, width, n = problem.cells, problem.actions.shape[1], horizon + 1
    return {
        "reach tables": (m + 1) * n * (9 * m + 8) + 16 * m * n + 8 * m * (m + width) + 24 * m,
        "belief": 48 * m * n + 80 * n,
    }


def _check_depth(name: str, horizon: int) -> None:
    if horizon > MAX_DEPTH:
        raise LimitError(
            "horizon",
            f"{name} recurses once per step and is limited to T <= {MAX_DEPTH} (the "
            f"stack of the process), got T={format_count(horizon)}; use --planner pomcp",
        )


def _full_tree(
    problem: FactoredProblem, horizon: int, max_nodes: int | None, name: str, worst: str
) -> int | None:
    """The full belief tree's nodes (saturated above ``max_nodes``), refused above it."""
    if max_nodes is None:
        return None
    _check_depth(name, horizon)
    nodes = belief_tree_size(problem.x0, problem.action_set, 2, horizon, cap=max_nodes)
    if nodes > max_nodes:
        estimate = describe_tree(problem.x0, problem.action_set, 2, horizon, nodes, max_nodes)
        raise LimitError(
            "horizon",
            f"{estimate} belief nodes for {name}{worst} at T={horizon} (limit "
            f"{format_count(max_nodes)}; raise it with --max-nodes, or use pomcp)",
        )
    return nodes


def exhaustive_size(
    problem: FactoredProblem,
    settings: Exhaustive,
    horizon: int,
    *,
    max_nodes: int | None,
    tree: bool,
    tree_nodes: int = 0,
) -> SearchSize:
    """Exhaustive search: the recursion's depth, the full tree against ``max_nodes`` (None:
    the estimate alone), the model, and a ``--tree`` export of twice its belief nodes."""
    nodes = _full_tree(problem, horizon, max_nodes, "exhaustive search", "")
    parts = _model_parts(problem, horizon)
    if tree:
        parts["--tree"] = 2 * (tree_nodes or nodes or 0) * TREE_NODE_BYTES
    return SearchSize(nodes, parts)


def rtbss_size(
    problem: FactoredProblem,
    settings: RTBSS,
    horizon: int,
    *,
    max_nodes: int | None,
    tree: bool,
    tree_nodes: int = 0,
) -> SearchSize:
    """RTBSS: as exhaustive search (its worst case), the Whittle state, and the bound's
    per-search state (fast/search/bound_registry.py: the arm trees of a Lagrangian
    bound, at most MAX_TREE_NODES); its ``--tree`` export is sized by a first search."""
    nodes = _full_tree(problem, horizon, max_nodes, "RTBSS", " in the worst case")
    parts = _model_parts(problem, horizon)
    parts["Whittle state"] = 64 * problem.cells * (horizon + 1)
    if bound_named(settings.bound).whittle is not None:
        parts["Whittle arm trees"] = _whittle_tree_parts(problem, horizon, max_nodes)
    return SearchSize(nodes, parts, tree_sized=not tree)


def pomcp_size(
    problem: FactoredProblem,
    settings: POMCP,
    horizon: int,
    *,
    max_nodes: int | None,
    tree: bool,
    tree_nodes: int = 0,
) -> SearchSize:
    """POMCP: the model, its tree of n + 1 belief nodes and one batch of uniforms."""
    width, sims = problem.actions.shape[1], settings.simulations
    parts = _model_parts(problem, horizon)
    parts["POMCP tree"] = (sims + 1) * (48 + 48 * width) + 64
    parts["random numbers"] = min(sims, POMCP_BATCH) * 2 * horizon * 8
    if tree:
        parts["--tree"] = (sims + 1) * (width + 1) * TREE_NODE_BYTES
    return SearchSize(None, parts)


#: The anytime planner's lower bound and the index policy evaluate a policy's exact
#: value over its observation tree, 2^h - 1 belief nodes for h decisions left: this is
#: the largest such tree they may walk (about a second at the default).
MAX_POLICY_NODES = 10**8


def _check_policy_tree(name: str, horizon: int) -> None:
    """Refuse the anytime planner and the index policy where one policy evaluation
    (its observation tree: 2^T - 1 nodes at the root) or the recursion is too deep."""
    if horizon > MAX_DEPTH:
        raise LimitError(
            "horizon",
            f"{name} evaluates its policy by a recursion of depth T, limited to "
            f"T <= {MAX_DEPTH}; got T={format_count(horizon)}; use --planner pomcp",
        )
    if horizon >= math.log2(MAX_POLICY_NODES + 1):
        raise LimitError(
            "horizon",
            f"{name} evaluates its policy exactly over the observation tree, 2^{horizon} - 1 "
            f"belief nodes at T={horizon} (at most {format_count(MAX_POLICY_NODES)}); "
            "use a shorter horizon or --planner pomcp",
        )


def anytime_size(
    problem: FactoredProblem,
    settings: Anytime,
    horizon: int,
    *,
    max_nodes: int | None,
    tree: bool,
    tree_nodes: int = 0,
) -> SearchSize:
    """The anytime planner: its policy evaluation, its tree of at most
    ``settings.max_nodes`` and at most the full tree's belief nodes, and its bound's arm
    trees (whittle.py's or the compact ones, module docstring)."""
    nodes = None
    if max_nodes is not None:
        _check_policy_tree("anytime", horizon)
        full = belief_tree_size(problem.x0, problem.action_set, 2, horizon, cap=max_nodes)
        nodes = min(settings.max_nodes, full)
    size = tree_nodes or nodes or 0
    width = problem.actions.shape[1]
    parts = _model_parts(problem, horizon)
    # AnytimeTree (fast/search/anytime.py): 11 scalars and 6 values per action per
    # node, for tree_nodes <= settings.max_nodes nodes; doubling keeps the old copy.
    parts["anytime tree"] = 2 * size * (88 + 48 * width)
    from mabsense.fast.search.anytime import EXACT_H

    if horizon > EXACT_H:  # at h <= EXACT_H the root is solved without a bound
        parts.update(_bound_parts(problem, horizon, settings.bound, settings.trees, max_nodes))
    if tree:
        parts["--tree"] = size * (width + 1) * TREE_NODE_BYTES
    return SearchSize(nodes, parts)


def index_size(
    problem: FactoredProblem,
    settings: Index,
    horizon: int,
    *,
    max_nodes: int | None,
    tree: bool,
    tree_nodes: int = 0,
) -> SearchSize:
    """The index policy: its policy evaluation, the model and its bound's arm trees."""
    if max_nodes is not None:
        _check_policy_tree("index", horizon)
    parts = _model_parts(problem, horizon)
    parts.update(_bound_parts(problem, horizon, settings.bound, settings.trees, max_nodes))
    return SearchSize(None, parts)


def search_memory(
    problem: FactoredProblem,
    settings: Planner,
    horizon: int,
    *,
    tree: bool = False,
    tree_nodes: int = 0,
) -> SearchMemory:
    """The estimated bytes of ``plan(settings, problem, ..., horizon)`` by part (the
    planner's size check, fast/search/registry.py; none: no estimate).

    ``tree_nodes``: belief nodes of the full tree (for ``--tree`` with exhaustive
    search or RTBSS).  Arithmetic on Python ints or floats only (no allocation).
    """
    check = entry_for(settings).size_check
    if check is None:
        return SearchMemory({})
    size = check(problem, settings, horizon, max_nodes=None, tree=tree, tree_nodes=tree_nodes)
    return SearchMemory(dict(size.parts))


def check_tree(nodes: int, max_memory: int | None = None) -> None:
    """Refuse a ``--tree`` export of ``nodes`` nodes above the memory limit (RTBSS: the
    nodes counted by a first search, before the recording one)."""
    need = nodes * TREE_NODE_BYTES
    limit, stated = memory_limit(max_memory)
    if need > limit:
        raise LimitError(
            "tree",
            f"the tree has {format_count(nodes)} nodes, about {format_bytes(need)} as a graph "
            f"and GraphML; {stated}",
        )


def check_search(
    problem: FactoredProblem,
    settings: Planner,
    horizon: int,
    *,
    max_nodes: int,
    max_memory: int | None = None,
    tree: bool = False,
) -> SearchSize:
    """Refuse, before any allocation, a search too large for this machine or the limits.

    The planner's size check (its registry entry's ``size_check``) refuses what its
    search cannot do (the built-ins: the depth of the recursive searches, MAX_DEPTH; the
    full tree of exhaustive search and RTBSS against ``max_nodes``, RTBSS's worst case;
    the Whittle arm trees, MAX_TREE_NODES; the anytime planner's and the index policy's
    policy evaluation) and estimates its memory, checked here against ``max_memory``
    (default: ``reference.limits.memory_limit``).  Raises
    :class:`~mabsense.reference.limits.LimitError`; returns the :class:`SearchSize` (its
    ``nodes``: the full tree's count, saturated above ``max_nodes``, for exhaustive search
    and RTBSS, the anytime tree's largest size, else None).
    """
    check = entry_for(settings).size_check
    if check is None:
        return SearchSize()
    size = check(problem, settings, horizon, max_nodes=max_nodes, tree=tree)
    memory = SearchMemory(dict(size.parts))
    limit, stated = memory_limit(max_memory)
    if memory.parts and memory.total > limit:
        raise LimitError(
            PART_FIELDS.get(max(memory.parts, key=memory.parts.__getitem__), "horizon"),
            f"about {format_bytes(memory.total)} for {problem.cells} cells at T={horizon} "
            f"(largest: {memory.largest()}); {stated}",
        )
    return size
