"""check_planner: does a planner keep the planner protocol?  (In the spirit of Gymnasium's
``check_env``; tests/test_registry.py runs it on every registered planner.)

It checks what fast/search/registry.py promises about a planner, on one problem and belief:

* the settings are a registered planner's, and its label reads back as the same
  settings (``settings_for_label(planner_label(s)) == s``: the stores key records by it);
* ``plan`` returns a :class:`~mabsense.fast.search.decision.Decision` whose action is in
  A(x), whose ``value`` and ``q_values`` are finite (or ``value`` NaN with no
  ``q_values``: a planner that evaluates nothing), whose ``q_values`` are keyed by actions
  of A(x), whose node counts are integers >= 0, whose ``seconds`` is finite and >= 0, and
  whose ``tree`` is None or a networkx graph (None unless ``tree=True``);
* the same ``rng`` seed gives the same action, value and counts (randomness is explicit),
  with and without ``tree``.

A failure raises :class:`PlannerCheckError` naming the planner and what failed.
"""

from __future__ import annotations

import math
from numbers import Integral, Real
from typing import TYPE_CHECKING

import networkx as nx
import numpy as np

from mabsense.fast.search.decision import Decision
from mabsense.fast.search.planners import plan
from mabsense.fast.search.registry import entry_for, planner_label, settings_for_label

if TYPE_CHECKING:
    from mabsense.fast.model.belief import Belief
    from mabsense.fast.model.problem import FactoredProblem
    from mabsense.fast.search.registry import Planner

__all__ = ["PlannerCheckError", "check_planner"]


class PlannerCheckError(AssertionError):
    """A planner broke the planner protocol (the message says how)."""


def _require(ok: bool, label: str, what: str) -> None:
    if not ok:
        raise PlannerCheckError(f"planner {label}: {what}")


def _check_decision(
    d: object, problem: FactoredProblem, belief: Belief, label: str, tree: bool
) -> Decision:
    _require(isinstance(d, Decision), label, f"returned {type(d).__name__}, not a Decision")
    actions = problem.action_set(belief.x)
    _require(
        isinstance(d.action, Integral) and d.action in actions,
        label,
        f"action {d.action!r} is not in A(x) = {actions} for x={belief.x}",
    )
    _require(isinstance(d.value, Real), label, f"value {d.value!r} is not a number")
    nothing = math.isnan(d.value) and not d.q_values
    _require(
        math.isfinite(d.value) or nothing,
        label,
        f"value {d.value!r} is not finite (NaN only for a planner that evaluates nothing)",
    )
    _require(isinstance(d.q_values, dict), label, "q_values is not a dict")
    for a, q in d.q_values.items():
        _require(a in actions, label, f"q_values has action {a!r}, not in A(x) = {actions}")
        _require(isinstance(q, Real) and math.isfinite(q), label, f"Q({a}) = {q!r} is not finite")
    for name in ("belief_nodes", "action_nodes"):
        n = getattr(d, name)
        _require(isinstance(n, Integral) and n >= 0, label, f"{name} = {n!r}, not an int >= 0")
    _require(
        isinstance(d.seconds, Real) and math.isfinite(d.seconds) and d.seconds >= 0,
        label,
        f"seconds = {d.seconds!r}, not a finite number >= 0",
    )
    _require(isinstance(d.stats, dict), label, "stats is not a dict")
    if tree:
        _require(d.tree is None or isinstance(d.tree, nx.DiGraph), label, "tree is not a DiGraph")
    else:
        _require(d.tree is None, label, "returned a tree without tree=True")
    return d


def _same(a: Decision, b: Decision) -> bool:
    value = a.value == b.value or (math.isnan(a.value) and math.isnan(b.value))
    counts = (a.belief_nodes, a.action_nodes) == (b.belief_nodes, b.action_nodes)
    return a.action == b.action and value and counts


def check_planner(
    settings: Planner,
    problem: FactoredProblem,
    belief: Belief | None = None,
    horizon: int = 2,
    *,
    seed: int = 0,
) -> Decision:
    """Check ``settings`` against the planner protocol at ``belief`` (None: b_0) with
    ``horizon`` decisions (module docstring); returns its Decision.  Raises
    :class:`PlannerCheckError` (an AssertionError) on the first failure."""
    entry = entry_for(settings)
    label = planner_label(settings)
    _require(isinstance(label, str) and label.split("-")[0] == entry.name, label, "bad label")
    _require(settings_for_label(label) == settings, label, "its label reads back differently")
    belief = problem.initial_belief() if belief is None else belief
    runs = []
    for tree in (False, False, True):
        d = plan(settings, problem, belief, horizon, rng=np.random.default_rng(seed), tree=tree)
        runs.append(_check_decision(d, problem, belief, label, tree))
    _require(_same(runs[0], runs[1]), label, "the same seed gave a different decision")
    _require(_same(runs[0], runs[2]), label, "tree=True changed the decision")
    return runs[0]
