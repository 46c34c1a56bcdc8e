"""The bound's per-search state as one bundle: what the search kernels receive about U and L.

Assumptions: a bound of fast/search/bound_registry.py; the state its record says it needs.

A search (RTBSS, the anytime planner, the index policy's certificate) builds one
:class:`SearchBounds` with :func:`search_bounds` and passes it down its recursion as one
argument; ``node_bounds`` (fast/search/bounds.py) and the search read its fields where
they use them:

* ``code``: the bound's kernel code (``Bound.code``), ``lower``: whether L(b) is the
  greedy value V^{pi_G}_h(b) (else -inf);
* ``whittle``: the Lagrangian state (fast/search/whittle.py ``search_state``), its arm
  trees built for a bound with ``Bound.whittle`` (and only the two-step scratch
  ``step_r`` otherwise, which ``node_bounds`` uses at h = 2 for every bound).

A new bound with per-search state adds a field here and its construction in
:func:`search_bounds`; no kernel signature changes (docs/developer/extending.md).

Performance (fast/model/belief.py, performance notes): the bundle is one structref, so a
kernel call pays one reference-count pair for it, as it did for each of the separate
states it replaces; a field read where it is used costs nothing more unless the value is
held across a call.  ``mabsense bench --fast rtbss`` and ``--fast bounds`` measure RTBSS
with every bound (the README's Performance section).
"""

from __future__ import annotations

import weakref
from typing import TYPE_CHECKING

from numba import njit, types
from numba.experimental import structref

from mabsense.fast.search.bound_registry import bound_by_code, bound_named
from mabsense.fast.search.whittle import WhittleState, search_state

if TYPE_CHECKING:
    from mabsense.fast.model.belief import Belief
    from mabsense.fast.model.problem import FactoredProblem

__all__ = ["SEARCH_BOUNDS_FIELDS", "SearchBounds", "search_bounds"]

#: Fields of a SearchBounds, in constructor order (module docstring).
SEARCH_BOUNDS_FIELDS = ("code", "lower", "whittle")


@structref.register
class SearchBoundsType(types.StructRef):
    """The numba type of :class:`SearchBounds`."""

    def preprocess_fields(self, fields: tuple) -> tuple:
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class SearchBounds(structref.StructRefProxy):
    """The bound's code, the lower-bound flag and the bound's per-search state (module
    docstring).  Built by :func:`search_bounds`; the fields read from Python too."""

    @property
    def code(self) -> int:
        """The bound's kernel code."""
        return int(_code(self))

    @property
    def lower(self) -> bool:
        """Whether L(b) is the greedy value (else -inf)."""
        return bool(_lower(self))

    @property
    def whittle(self) -> WhittleState:
        """The Lagrangian state (fast/search/whittle.py)."""
        return _whittle(self)


structref.define_proxy(SearchBounds, SearchBoundsType, list(SEARCH_BOUNDS_FIELDS))


@njit(cache=True)
def _code(sb: SearchBounds) -> int:
    return sb.code


@njit(cache=True)
def _lower(sb: SearchBounds) -> bool:
    return sb.lower


@njit(cache=True)
def _whittle(sb: SearchBounds) -> WhittleState:
    return sb.whittle


@njit(cache=True)
def _bundle(code: int, lower: bool, ws: WhittleState) -> SearchBounds:
    """Built in a cached kernel, so no process compiles the constructor."""
    return SearchBounds(code, lower, ws)


#: Bundles kept per problem (weakly) and (horizon, code, lower), like the states they hold.
_BUNDLES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def search_bounds(
    problem: FactoredProblem, belief: Belief, horizon: int, bound: str | int, lower: bool
) -> SearchBounds:
    """The bundle of one search at ``belief`` (depth 0) with ``horizon`` decisions.

    ``bound`` is a bound name or kernel code (fast/search/bound_registry.py); its
    Lagrangian arm trees are rebuilt for this belief (``search_state``, the search's own
    work).  That state is allocated once per problem and horizon and reused in place, so
    the bundle that holds it is too (built once per problem, horizon, bound and
    ``lower``).
    """
    record = bound_by_code(bound) if isinstance(bound, int) else bound_named(bound)
    ws = search_state(problem, belief, horizon, record.whittle)
    bundles = _BUNDLES.setdefault(problem, {})
    key = (horizon, record.code, bool(lower))
    sb = bundles.get(key)
    if sb is None:
        sb = bundles[key] = _bundle(record.code, bool(lower), ws)
    return sb
