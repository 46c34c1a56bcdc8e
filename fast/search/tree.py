"""Search trees as networkx graphs, and what to measure on them.

Every planner can hand back the tree it searched (``plan(..., tree=True)``) as a
``networkx.DiGraph`` with integer node ids (0 is the root) and these attributes:

* belief nodes: ``kind="belief"``, ``depth``, ``x`` (the agent's cell), and below
  the root ``action`` and ``observation`` (the (a, z) that led here) and
  ``probability`` = p(z | b, a); ``value`` = the node's value in the search (0 at
  depth T); ``lower``/``upper`` = V^{pi_G} and U_h(b) where RTBSS computed them;
* action nodes: ``kind="action"``, ``depth`` (that of its belief node),
  ``action``, ``value`` = the Q computed (absent if pruned), ``upper`` = U(b, a)
  for RTBSS, ``pruned`` (RTBSS: the action was cut by U(b, a) <= L_T(b));
* POMCP also sets ``visits`` and ``value`` = the mean return (module ``pomcp``).

Exhaustive search and RTBSS record their trees inside the numba search itself
(the flat arrays of a :class:`Trace`, filled only when ``on``), so the graph is
the tree that search visited; the recording run is sized by the counts of a
first plain run, and tests/test_fast_tree.py checks the two runs' counts agree.
"""

from __future__ import annotations

import math
from pathlib import Path

import networkx as nx
import numpy as np
from numba import njit, types
from numba.experimental import structref

__all__ = [
    "ACTION",
    "BELIEF",
    "Trace",
    "effective_branching_factor",
    "new_trace",
    "nodes_per_depth",
    "pruned_fraction",
    "record_graph",
    "write_graphml",
]

#: Node kinds in a Trace record.
BELIEF = 0
ACTION = 1
#: Slots of the counter array the kernels share: belief nodes, action nodes,
#: pruned action nodes, next free record row, and bounds that were not numbers
#: (NaN, or an infinite U from a finite bound: RTBSS then refuses its answer).
BELIEF_NODES = 0
ACTION_NODES = 1
PRUNED_NODES = 2
NEXT_ROW = 3
BAD_BOUNDS = 4
N_COUNTERS = 5


#: Fields of a Trace: counters, per-depth scratch, then the record (one row per node).
TRACE_FIELDS = (
    "on",
    "counts",
    "rows",
    "order",
    "best",
    "kind",
    "parent",
    "depth",
    "label",
    "observation",
    "probability",
    "value",
    "lower",
    "upper",
    "pruned",
)


@structref.register
class TraceType(types.StructRef):
    """The numba type of :class:`Trace`."""

    def preprocess_fields(self, fields: tuple) -> tuple:
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class Trace(structref.StructRefProxy):
    """What a tree search writes: counters, per-depth scratch rows and the record.

    ``counts`` = [belief nodes, action nodes, pruned action nodes, next record
    row].  ``rows[d, k, j]`` is scratch for the node being searched at depth d and
    its j-th action: k = 0 s, 1 R, 2 U(b, a), 3 the searched Q (NaN if not
    expanded), and rows[d, 4, 0] = L(b); ``order[d]`` the action order and
    ``best[d]`` the chosen index (so rows[0] and best[0] describe the root after
    the search).  When ``on``, every node gets one row of the record arrays:
    kind (BELIEF/ACTION), parent row, depth, label (x for a belief node, a for an
    action node), observation, probability, value, lower, upper, pruned.
    """

    @property
    def on(self) -> bool:
        """Whether the search records its nodes."""
        return _on(self)

    @property
    def counts(self) -> np.ndarray:
        """[belief nodes, action nodes, pruned action nodes, record rows used]."""
        return _counts(self)

    @property
    def rows(self) -> np.ndarray:
        """The per-depth scratch rows (see the class docstring)."""
        return _rows(self)

    @property
    def best(self) -> np.ndarray:
        """The chosen action index at each depth (best[0]: the root's)."""
        return _best(self)

    def record(self) -> dict[str, np.ndarray]:
        """The used rows of the record arrays, by field name."""
        rows = int(self.counts[NEXT_ROW])
        return {
            name: column[:rows]
            for name, column in zip(TRACE_FIELDS[5:], _record(self), strict=True)
        }


structref.define_proxy(Trace, TraceType, list(TRACE_FIELDS))


@njit(cache=True)
def _on(tr: Trace) -> bool:
    return tr.on


@njit(cache=True)
def _counts(tr: Trace) -> np.ndarray:
    return tr.counts


@njit(cache=True)
def _rows(tr: Trace) -> np.ndarray:
    return tr.rows


@njit(cache=True)
def _best(tr: Trace) -> np.ndarray:
    return tr.best


@njit(cache=True)
def _record(tr: Trace) -> tuple:
    return (
        tr.kind,
        tr.parent,
        tr.depth,
        tr.label,
        tr.observation,
        tr.probability,
        tr.value,
        tr.lower,
        tr.upper,
        tr.pruned,
    )


def new_trace(horizon: int, width: int, capacity: int = 0) -> Trace:
    """A Trace for ``horizon`` depths and ``width`` actions per node, recording
    ``capacity`` nodes (``on`` iff capacity > 0)."""
    return _make_trace(horizon, width, capacity)


@njit(cache=True)
def _make_trace(horizon: int, width: int, capacity: int) -> Trace:
    return Trace(
        capacity > 0,
        np.zeros(N_COUNTERS, dtype=np.int64),
        np.full((horizon, 5, width), np.nan),
        np.zeros((horizon, width), dtype=np.int64),
        np.full(horizon, -1, dtype=np.int64),
        np.zeros(capacity, dtype=np.int8),
        np.full(capacity, -1, dtype=np.int64),
        np.full(capacity, -1, dtype=np.int64),
        np.full(capacity, -1, dtype=np.int64),
        np.full(capacity, -1, dtype=np.int64),
        np.full(capacity, np.nan),
        np.full(capacity, np.nan),
        np.full(capacity, np.nan),
        np.full(capacity, np.nan),
        np.zeros(capacity, dtype=np.bool_),
    )


@njit(cache=True)
def add_node(
    tr: Trace,
    kind: int,
    parent: int,
    depth: int,
    label: int,
    observation: int,
    probability: float,
) -> int:
    """Append a node to the record of ``tr``; returns its row."""
    i = tr.counts[NEXT_ROW]
    tr.counts[NEXT_ROW] += 1
    tr.kind[i] = kind
    tr.parent[i] = parent
    tr.depth[i] = depth
    tr.label[i] = label
    tr.observation[i] = observation
    tr.probability[i] = probability
    return i


def record_graph(tr: Trace) -> nx.DiGraph:
    """The DiGraph of the record of a Trace (attributes as in the module docstring)."""
    col = {name: column.tolist() for name, column in tr.record().items()}
    g = nx.DiGraph()
    for i in range(len(col["kind"])):
        attrs: dict[str, object] = {"depth": col["depth"][i]}
        parent = col["parent"][i]
        if col["kind"][i] == BELIEF:
            attrs.update(kind="belief", x=col["label"][i])
            if parent >= 0:
                attrs.update(
                    action=col["label"][i],
                    observation=col["observation"][i],
                    probability=col["probability"][i],
                )
        else:
            attrs.update(kind="action", action=col["label"][i], pruned=col["pruned"][i])
        for name in ("value", "lower", "upper"):
            if not math.isnan(col[name][i]):
                attrs[name] = col[name][i]
        g.add_node(i, **attrs)
        if parent >= 0:
            g.add_edge(parent, i)
    return g


def nodes_per_depth(g: nx.DiGraph, kind: str = "belief") -> dict[int, int]:
    """Number of (not pruned) nodes of ``kind`` at each depth, depth-sorted."""
    out: dict[int, int] = {}
    for _, a in g.nodes(data=True):
        if a["kind"] == kind and not a.get("pruned", False):
            out[a["depth"]] = out.get(a["depth"], 0) + 1
    return dict(sorted(out.items()))


def effective_branching_factor(g: nx.DiGraph) -> float:
    """b* with 1 + b* + b*^2 + ... + b*^D = the number of belief nodes.

    D is the deepest belief node's depth (the classic definition over the belief
    tree; a full tree with Z observations and A actions per node has b* = A Z).
    Returns 0 for a tree of the root alone.
    """
    levels = nodes_per_depth(g, "belief")
    total, depth = sum(levels.values()), max(levels)
    if depth == 0:
        return 0.0
    size = lambda b: sum(b**k for k in range(depth + 1))  # noqa: E731
    lo, hi = 0.0, float(total)
    for _ in range(200):
        mid = (lo + hi) / 2
        if size(mid) < total:
            lo = mid
        else:
            hi = mid
    return (lo + hi) / 2


def pruned_fraction(g: nx.DiGraph) -> float:
    """Pruned action nodes / all action nodes considered (0 when none)."""
    kinds = [a.get("pruned", False) for _, a in g.nodes(data=True) if a["kind"] == "action"]
    return sum(kinds) / len(kinds) if kinds else 0.0


def write_graphml(g: nx.DiGraph, path: str | Path) -> None:
    """Write the tree as GraphML (attributes keep their int/float/bool/str types)."""
    nx.write_graphml(g, str(path))
