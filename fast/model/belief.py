"""Factored beliefs b = (x, p) with p_i = P(Y_i = 1), and the Bayes filter of eq. (1).

The same names as reference/belief.py, on per-cell marginals (exact by the
Corollary, eqs. 9-10; see fast/model/problem.py):

    predict:  p(y'_i = 1 | a, b) = (1 - p_i) K01 + p_i K11,  K = w_a for i = a, r_i else;
    observation_probabilities: p(z' = 1 | a, b) = s (1 - q_plus) + (1 - s) q_minus,
        s = p(y'_a = 1 | a, b);
    update:   only cell a changes: p'_a = s p(z' | y'_a = 1) / p(z' | a, b).

An observation of probability 0 is not a branch: :func:`successors` omits it and
:func:`update` raises :class:`ZeroProbabilityObservation` naming b, a and z.

Lazy cells (the search kernels).  Inside a search a cell i is stored as (p_i, t_i),
its marginal at the depth t_i where it was last sensed (0 at the root).  At depth d
its marginal is r_i^{d - t_i}(p_i) = (1 - p_i) R0 + p_i R1 with (R0, R1) the
(d - t_i)-step table ``SearchModel.rest_power``, so a node changes one cell and
costs O(1) in Case 1 and Case 2 alike (:func:`predicted_sensed`); tests in
tests/test_fast_belief.py check the table against step-by-step prediction.  A
search keeps one :class:`LazyBelief` (a numba structref: the model arrays and
this state, passed to recursive kernels at the cost of one reference count) and
:func:`touch`/:func:`untouch` one cell on the way down and up.

Start-up.  numba jits a structref proxy's Python constructor (``StructRefProxy.__new__``)
without caching, in every process, for every structref type it builds: seconds per
process.  So every structref the package builds from Python is built by an
``@njit(cache=True)`` factory instead (the LazyBelief by ``root_belief``, the search
states by the ``_make_*`` factories beside their proxies in fast/search), which load from
the cache: a process whose kernels are cached compiles nothing
(tests/test_fast_startup.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numba import njit, types
from numba.experimental import structref

if TYPE_CHECKING:
    from mabsense.fast.model.problem import FactoredProblem
    from mabsense.reference.belief import Belief as ExactBelief

__all__ = [
    "LAZY_FIELDS",
    "Belief",
    "LazyBelief",
    "ZeroProbabilityObservation",
    "check_belief",
    "from_reference",
    "initial_belief",
    "observation_probabilities",
    "predict",
    "successors",
    "update",
]


@dataclass(frozen=True, eq=False)
class Belief:
    """b = (x, p): the agent's cell and the marginals P(Y_i = 1), a read-only copy.

    Raises ValueError for a negative or non-integer cell, or marginals that are not a
    non-empty vector of numbers in [0, 1] (NaN included).  Whether it fits a problem
    is checked where it is used (``check_belief``).
    """

    x: int
    p: np.ndarray

    def __post_init__(self) -> None:
        if isinstance(self.x, bool) or not isinstance(self.x, int | np.integer) or self.x < 0:
            raise ValueError(f"belief x: expected a cell index >= 0, got {self.x!r}")
        p = np.array(self.p, dtype=np.float64)
        if p.ndim != 1 or p.size == 0:
            raise ValueError(f"belief p: expected a vector of marginals, got shape {p.shape}")
        if not np.all((p >= 0.0) & (p <= 1.0)):
            raise ValueError("belief p: marginals must be finite and in [0, 1]")
        p.flags.writeable = False
        object.__setattr__(self, "x", int(self.x))
        object.__setattr__(self, "p", p)

    def __repr__(self) -> str:
        return f"Belief(x={self.x}, p={np.array2string(self.p, precision=6)})"


class ZeroProbabilityObservation(ValueError):
    """p(z' | a, b) = 0: the observation cannot follow (b, a)."""

    def __init__(self, belief: Belief, action: int, z: int) -> None:
        super().__init__(
            f"observation z={z} has probability 0 after action a={action} in belief b={belief!r}"
        )


def check_belief(problem: FactoredProblem, belief: Belief) -> None:
    """A belief must have one marginal per cell and a cell of the problem."""
    if not isinstance(belief, Belief):
        raise ValueError(f"belief: expected a fast.belief.Belief, got {type(belief).__name__}")
    if belief.p.shape != (problem.cells,):
        raise ValueError(
            f"belief p: has {belief.p.shape[0]} marginals, the problem has {problem.cells} cells"
        )
    if belief.x >= problem.cells:
        raise ValueError(f"belief x: cell {belief.x} is not in 0..{problem.cells - 1}")


def _check_action(problem: FactoredProblem, belief: Belief, action: int) -> None:
    check_belief(problem, belief)
    if action not in problem.action_set(belief.x):
        raise ValueError(
            f"action {action!r} is not in A(x) = {problem.action_set(belief.x)} for x={belief.x}"
        )


def initial_belief(problem: FactoredProblem) -> Belief:
    """b_0 = (x_0, prior)."""
    return problem.initial_belief()


def from_reference(belief: ExactBelief) -> Belief:
    """The marginals of an exact joint belief (index = sum y_i 2^(M-1-i)), as floats.

    The joint must be a product for the result to be the same belief (Corollary);
    this only reads its marginals.
    """
    size = len(belief.p)
    m = size.bit_length() - 1
    if size != 1 << m:
        raise ValueError(f"joint belief has {size} entries, not 2^M")
    ones = [sum((q for y, q in enumerate(belief.p) if (y >> (m - 1 - i)) & 1), 0) for i in range(m)]
    return Belief(int(belief.x), [float(q) for q in ones])


def predict(problem: FactoredProblem, belief: Belief, action: int) -> np.ndarray:
    """The predictive marginals p(y'_i = 1 | a, b) of every cell."""
    _check_action(problem, belief, action)
    chains = np.array(problem.rest)
    chains[action] = problem.sensed[action]
    p = belief.p
    return (1.0 - p) * chains[:, 0] + p * chains[:, 1]


def observation_probabilities(problem: FactoredProblem, belief: Belief, action: int) -> np.ndarray:
    """[p(z' = 0 | a, b), p(z' = 1 | a, b)]."""
    s = float(predict(problem, belief, action)[action])
    return np.array(_likelihoods(s, problem.q_minus, problem.q_plus))


def successors(
    problem: FactoredProblem, belief: Belief, action: int
) -> list[tuple[int, float, Belief]]:
    """(z', p(z' | a, b), tau(b, a, z')) for every observation of positive probability.

    Raises ValueError for a belief that does not fit the problem or an action not in A(x).
    """
    pred = predict(problem, belief, action)
    s = float(pred[action])
    out = []
    for z, eta in enumerate(_likelihoods(s, problem.q_minus, problem.q_plus)):
        if eta > 0.0:
            child = pred.copy()
            child[action] = _posterior(s, z, eta, problem.q_minus, problem.q_plus)
            out.append((z, eta, Belief(action, child)))
    return out


def update(problem: FactoredProblem, belief: Belief, action: int, z: int) -> Belief:
    """tau(b, a, z') of eq. (1): the belief after sensing cell ``action`` and seeing ``z``.

    Only cell a changes (its posterior); the others are predicted by their rest chains.
    Raises ValueError for z not in {0, 1}, an action not in A(x) or a belief that does
    not fit the problem, and :class:`ZeroProbabilityObservation` (a ValueError) when
    p(z' | a, b) = 0.
    """
    if z not in (0, 1):
        raise ValueError(f"z={z!r} is not an observation (0 or 1)")
    for z2, _, child in successors(problem, belief, action):
        if z2 == z:
            return child
    raise ZeroProbabilityObservation(belief, action, z)


# -- numba kernels -------------------------------------------------------------
#
# Performance notes (measured, numba 0.68).  Every array that a jitted function
# receives as an argument, or holds in a local across a call, costs a pair of
# atomic reference counts per call (numba's refcount pruning removes only pairs
# with no call in between).  So the kernels pass one structref (LazyBelief, one
# pair) and read its fields where they are used (``b.p[a]``), which costs
# nothing; small helpers are ``inline="always"`` and contain no calls (a helper
# with a call inside, even on a rare branch, keeps its pair).  The memo lookup
# of fast/model/information.py is split into a call-free lookup and a fill called
# only on a miss.  Kernels are cached (``cache=True``); numba invalidates a
# cached function when its own file changes, not when a file it calls into
# does, so after editing a kernel module delete fast/__pycache__/*.nbi and *.nbc.

#: Fields of a LazyBelief: the SearchModel's (fast/model/problem.py), then the state.
LAZY_FIELDS = (
    "horizon",
    "actions",
    "n_actions",
    "sensed",
    "rest_power",
    "reach",
    "reach_list",
    "reach_size",
    "memo_depth",
    "q_minus",
    "q_plus",
    "noise_minus",
    "noise_plus",
    "gamma",
    "p",
    "root_p",
    "t",
    "version",
    "path",
    "meta",
    "root_s",
    "root_r",
    "memo_s",
    "memo_r",
    "memo_v",
    "order",
    "stack_i",
    "stack_f",
    "tasks",
    "task_value",
    "task_out",
)


@structref.register
class LazyBeliefType(types.StructRef):
    """The numba type of :class:`LazyBelief`."""

    def preprocess_fields(self, fields: tuple) -> tuple:
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class LazyBelief(structref.StructRefProxy):
    """A lazy factored belief inside a search, with the model it lives in.

    Model fields are those of ``SearchModel``.  State: cell i holds p[i] =
    P(Y_i = 1) at depth t[i] (``root_p``: the root's marginals); ``version[i]``
    names the pair (p[i], t[i]) (0: the root's; ids are never reused).
    ``root_s/root_r[i, d]`` are s and R(b, i) of sensing i at depth d in the root
    version; ``memo_s/memo_r[i, c]`` the same for a later version, valid while
    ``memo_v[i, c] == version[i]``, in column c = d * memo_depth (``memo_depth`` =
    0 for a stationary problem, where the reward of a cell does not depend on its
    age; ``memo_lookup`` and ``fill_memo`` in fast/model/information.py).  ``order[d]``
    lists the cells by decreasing ``root_r[:, d]``, ties by index (the relaxed
    greedy choice, fast/search/bounds.py).  ``path[:meta[0]]`` are the cells touched on
    the current path and ``meta[1]`` is the next version id.  ``stack_i``,
    ``stack_f``, ``tasks``, ``task_value`` and ``task_out`` are the work arrays
    of the greedy-tree kernel (``evaluate_trees`` in fast/search/bounds.py).  Built by
    ``fast.information.root_belief``.
    """


structref.define_proxy(LazyBelief, LazyBeliefType, list(LAZY_FIELDS))


@njit(cache=True, inline="always")
def predicted_sensed(p: float, r0: float, r1: float, w01: float, w11: float) -> float:
    """s = p(y'_a = 1 | a, b): r^n then w applied to P(Y_a = 1) = p, with
    (r0, r1) = r^n(0 -> 1), r^n(1 -> 1) and (w01, w11) = w_a."""
    q = (1.0 - p) * r0 + p * r1
    return (1.0 - q) * w01 + q * w11


@njit(cache=True, inline="always")
def _likelihoods(s: float, q_minus: float, q_plus: float) -> tuple[float, float]:
    """(p(z' = 0 | a, b), p(z' = 1 | a, b)) from s = p(y'_a = 1 | a, b), eq. (12)."""
    return s * q_plus + (1.0 - s) * (1.0 - q_minus), s * (1.0 - q_plus) + (1.0 - s) * q_minus


@njit(cache=True, inline="always")
def _posterior(s: float, z: int, eta: float, q_minus: float, q_plus: float) -> float:
    """P(y'_a = 1 | z', a, b) = s p(z' | y'_a = 1) / eta (eq. 1 on one cell)."""
    like = q_plus if z == 0 else 1.0 - q_plus
    return s * like / eta


@njit(cache=True, inline="always")
def likelihoods(b: LazyBelief, s: float) -> tuple[float, float]:
    """(p(z' = 0 | a, b), p(z' = 1 | a, b)) from s (eq. 12)."""
    return _likelihoods(s, b.q_minus, b.q_plus)


@njit(cache=True, inline="always")
def posterior(b: LazyBelief, s: float, z: int, eta: float) -> float:
    """P(y'_a = 1 | z', a, b) from s and eta = p(z' | a, b)."""
    return _posterior(s, z, eta, b.q_minus, b.q_plus)


@njit(cache=True, inline="always")
def touch(b: LazyBelief, a: int, value: float, d: int) -> tuple[float, int, int]:
    """Set cell a to ``value`` at depth d (a new version); returns the old (p, t, version)."""
    old = (b.p[a], b.t[a], b.version[a])
    b.p[a] = value
    b.t[a] = d
    b.version[a] = b.meta[1]
    b.meta[1] += 1
    b.path[b.meta[0]] = a
    b.meta[0] += 1
    return old


@njit(cache=True, inline="always")
def untouch(b: LazyBelief, a: int, old: tuple[float, int, int]) -> None:
    """Undo the last :func:`touch` of cell a."""
    b.p[a], b.t[a], b.version[a] = old
    b.meta[0] -= 1
