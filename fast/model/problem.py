"""The factored float64 sensing problem that every fast/ planner searches.

A monitoring instance (Section V) is stored per cell: the prior P(Y_i = 1), the
sensed chain w_i and the rest chain r_i as (p01, p11), the observation noise
(q_minus, q_plus) of eq. (12), the discount, and the action table A(x) = {x} + N(x).

Why per-cell marginals are exact (the Corollary, eqs. 9-10 as the paper is typeset;
the issue calls it "eq. 8").  Let the prior be a product p(y) = prod_i p(y_i).
Under action a every cell moves by its own
two-state chain (w_a for cell a, r_i for every other cell), so the predictive pdf
p(y' | a, b) = sum_y prod_i K_i(y'_i | y_i) prod_i p(y_i) = prod_i p(y'_i | a, b) is
again a product.  The observation depends on y'_a only (eq. 12, Property 3), so
the Bayes filter of eq. (1) multiplies the product by a function of y'_a alone:

    p(y' | z', a, b) = [p(z' | y'_a) p(y'_a | a, b) / eta] * prod_{i != a} p(y'_i | a, b),

a product whose factor i != a is the prediction and whose factor a is the
posterior of one binary variable.  This holds in Case 1 (r_i = identity,
Properties 1-3) and in Case 2 (r_i = w_i: Property 2 fails, yet each cell still
evolves independently given the action), so the belief stays the vector of M
marginals for ever, and I(Y'; Z' | a) = I(Y'_a; Z') (eq. 10).  The joint exact
reference agrees: tests/test_fast_belief.py compares the marginals of its joint
belief with ours after every update.

:meth:`FactoredProblem.from_momdp` refuses, with a :class:`NotFactoredError`
naming what breaks, any MOMDP for which this argument fails; it decides every
condition exactly on the Fractions of the MOMDP.

The search kernels read a :class:`SearchModel` (numba-friendly named tuple of
arrays) built by :meth:`FactoredProblem.search_model` for one horizon.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import NamedTuple

import numpy as np
from numba import njit

from mabsense.fast.model.belief import Belief
from mabsense.fast.model.information import binary_entropy
from mabsense.reference.domains import Monitoring
from mabsense.reference.model import MOMDP

__all__ = ["FactoredProblem", "NotFactoredError", "SearchModel"]


class NotFactoredError(ValueError):
    """A MOMDP whose belief does not stay a product of per-cell marginals.

    ``field`` names the part of the MOMDP that breaks the factored structure.
    """

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field


class SearchModel(NamedTuple):
    """The arrays a numba kernel reads, for one horizon T (see ``search_model``).

    ``rest_power[i, n]`` = (P(Y_i^n = 1 | Y_i^0 = 0), P(Y_i^n = 1 | Y_i^0 = 1)) for
    the n-step rest chain r_i^n, n = 0..T; a cell last touched n steps ago is
    advanced in O(1) by it (module ``belief``).  ``reach[x, n]`` is the mask of
    F^n({x}) of eqs. (4)-(5) and ``reach_list[x, n, :reach_size[x, n]]`` its sorted
    cells; F^h({x}) is the action set A-hat_{h-1} of the k-step relaxation with
    k = h - 1 (module ``bounds``).  The extra row x = M holds all cells for every
    n (A-hat, the universal relaxation's action set).  ``dist[x, c]`` is the graph
    distance min{n <= T : c in F^n({x})} (T + 1 beyond T; x < M), the one table of
    e_c = max(dist - 1, 0) in the Lagrangian bounds (fast/search/whittle.py,
    fast/search/arms.py).  ``observations`` is |Z| (2, the
    sensor of eq. 12; the arm trees of fast/search/arm.py have one child column per z).
    ``stationary``:
    every r_i is the identity, so a cell's reward does not depend on its age.
    """

    horizon: int
    actions: np.ndarray
    n_actions: np.ndarray
    sensed: np.ndarray
    rest_power: np.ndarray
    reach: np.ndarray
    reach_list: np.ndarray
    reach_size: np.ndarray
    dist: np.ndarray
    observations: int
    stationary: bool
    q_minus: float
    q_plus: float
    noise_minus: float
    noise_plus: float
    gamma: float


@njit(cache=True)
def _reach_table(actions: np.ndarray, n_actions: np.ndarray, horizon: int) -> tuple:
    """F^n({x}) for every x and n = 0..horizon (exactly n steps, eqs. 4-5).

    Returns the masks reach[x, n, i] = (i in F^n({x})), the sorted lists
    reach_list[x, n, :size[x, n]] (padded with -1) and the sizes; row x = M is
    every cell for every n.
    """
    m = actions.shape[0]
    reach = np.zeros((m + 1, horizon + 1, m), dtype=np.bool_)
    cells = np.full((m + 1, horizon + 1, m), -1, dtype=np.int64)
    size = np.zeros((m + 1, horizon + 1), dtype=np.int64)
    reach[m] = True
    for x in range(m):
        reach[x, 0, x] = True
        for n in range(horizon):
            for i in range(m):
                if reach[x, n, i]:
                    for j in range(n_actions[i]):
                        reach[x, n + 1, actions[i, j]] = True
    for x in range(m + 1):
        for n in range(horizon + 1):
            for i in range(m):
                if reach[x, n, i]:
                    cells[x, n, size[x, n]] = i
                    size[x, n] += 1
    return reach, cells, size


def _readonly(a: object, dtype: type) -> np.ndarray:
    out: np.ndarray = np.array(a, dtype=dtype)
    out.flags.writeable = False
    return out


@dataclass(frozen=True, eq=False)
class FactoredProblem:
    """A monitoring problem as per-cell float64 arrays (Section V, eqs. 11-12).

    Attributes:
        prior: (M,) P(Y_i = 1) at time 0, independent across cells.
        sensed: (M, 2) w_i as [p01, p11], the chain of cell i when it is sensed.
        rest: (M, 2) r_i as [p01, p11], the chain of cell i when it is not sensed.
        q_minus: p(z' = 1 | y'_a = 0) (eq. 12: p(z' = 0 | y'_a = 0) = 1 - q_minus).
        q_plus: p(z' = 0 | y'_a = 1).
        gamma: the discount factor.
        actions: (M, D) int64, row x = sorted A(x) = {x} + N(x), padded with -1;
            action a moves the agent to cell a and senses Y_a.
        x0: the initial cell.
        stationary: every r_i is the identity (Case 1); derived, not an argument.

    Arrays are read-only copies.  Equality is identity (compare arrays directly).
    """

    prior: np.ndarray
    sensed: np.ndarray
    rest: np.ndarray
    q_minus: float
    q_plus: float
    gamma: float
    actions: np.ndarray
    x0: int
    stationary: bool = field(init=False)
    _models: dict = field(default_factory=dict, init=False, repr=False)

    def __post_init__(self) -> None:
        set_ = lambda name, value: object.__setattr__(self, name, value)  # noqa: E731
        for name in ("prior", "sensed", "rest"):
            set_(name, _readonly(getattr(self, name), np.float64))
        set_("actions", _readonly(self.actions, np.int64))
        m = self.prior.shape[0]
        if self.prior.shape != (m,) or m == 0:
            raise ValueError(f"prior: expected a non-empty vector, got shape {self.prior.shape}")
        for name in ("sensed", "rest"):
            if getattr(self, name).shape != (m, 2):
                raise ValueError(
                    f"{name}: expected shape ({m}, 2), got {getattr(self, name).shape}"
                )
        for name in ("prior", "sensed", "rest", "q_minus", "q_plus", "gamma"):
            values = np.asarray(getattr(self, name), dtype=np.float64)
            if not np.all((values >= 0.0) & (values <= 1.0)):
                raise ValueError(f"{name}: probabilities must lie in [0, 1]")
        self._check_actions(m)
        if not 0 <= self.x0 < m:
            raise ValueError(f"x0: cell {self.x0} is not in 0..{m - 1}")
        set_("stationary", bool(np.all(self.rest == (0.0, 1.0))))
        for name in ("q_minus", "q_plus", "gamma"):
            set_(name, float(getattr(self, name)))
        set_("x0", int(self.x0))

    def _check_actions(self, m: int) -> None:
        a = self.actions
        if a.ndim != 2 or a.shape[0] != m or a.shape[1] == 0:
            raise ValueError(f"actions: expected shape ({m}, D), got {a.shape}")
        for x, row in enumerate(a):
            valid = row[row >= 0]
            if valid.size == 0 or np.any(row[valid.size :] != -1):
                raise ValueError(f"actions[{x}]: A(x) must be non-empty and padded with -1")
            if np.any(valid >= m) or np.any(np.diff(valid) <= 0):
                raise ValueError(f"actions[{x}]: cells must be distinct, sorted, in 0..{m - 1}")

    # -- constructors --------------------------------------------------------
    @classmethod
    def from_monitoring(cls, spec: Monitoring) -> FactoredProblem:
        """The factored arrays of an exact Monitoring instance (Fractions rounded once).

        Binary cells with one sensor of eq. (12) only: any other problem raises a
        ``ProblemError`` (a ValueError) naming the field, e.g. "states: the fast planners
        take binary cells ... (n = 3 in cell 0); use mabsense exact / certify".
        """
        spec.require_binary("the fast planners", "use mabsense exact / certify")
        m = spec.cells
        rows = [spec.actions(x) for x in range(m)]
        width = max(len(r) for r in rows)
        actions = np.full((m, width), -1, dtype=np.int64)
        for x, r in enumerate(rows):
            actions[x, : len(r)] = r
        return cls(
            prior=np.array([float(p) for p in spec.prior]),
            sensed=np.array([[float(c) for c in spec.sensed[i]] for i in range(m)]),
            rest=np.array([[float(c) for c in spec.rest_chain(i)] for i in range(m)]),
            q_minus=float(spec.q_minus),
            q_plus=float(spec.q_plus),
            gamma=float(spec.gamma),
            actions=actions,
            x0=spec.x0,
        )

    @classmethod
    def from_file(cls, path: str | Path) -> FactoredProblem:
        """Read a JSON problem file (reference/problem_file.py format)."""
        from mabsense.reference.problem_file import load

        return cls.from_monitoring(load(path))

    @classmethod
    def from_momdp(cls, momdp: MOMDP) -> FactoredProblem:
        """The factored arrays of a joint MOMDP, refusing any non-factored structure.

        Checked exactly on the Fractions: binary inference variables; internal
        states = actions = cells (cell i senses Y_i, f_a(x) = a, tie-break order =
        cell order); two observations depending on y'_a only, with the same noise
        for every action; each joint kernel p(y' | y, a) the product of per-cell
        chains, cell a by w_a and every other cell i by one r_i that does not
        depend on a; a product prior.  Raises :class:`NotFactoredError`.
        """
        m = len(momdp.domains)
        _check_layout(momdp, m)
        q_minus, q_plus = _observation_noise(momdp, m)
        kernels = {a: _cell_kernels(momdp, a, m) for a in range(m)}
        sensed = [kernels[i][i] for i in range(m)]
        rest = [_rest_chain(kernels, i, m) for i in range(m)]
        prior = _product_prior(momdp, m)
        actions = np.full((m, max(len(momdp.actions[x]) for x in momdp.states)), -1, np.int64)
        for x in range(m):
            row = [momdp.states.index(a) for a in momdp.actions[momdp.states[x]]]
            actions[x, : len(row)] = row
        return cls(
            prior=np.array([float(p) for p in prior]),
            sensed=np.array([[float(c) for c in chain] for chain in sensed]),
            rest=np.array([[float(c) for c in chain] for chain in rest]),
            q_minus=float(q_minus),
            q_plus=float(q_plus),
            gamma=float(momdp.discount),
            actions=actions,
            x0=momdp.states.index(momdp.x0),
        )

    # -- views ---------------------------------------------------------------
    @property
    def cells(self) -> int:
        """M, the number of cells."""
        return self.prior.shape[0]

    def initial_belief(self) -> Belief:
        """b_0 = (x_0, prior) (as ``fast.belief.initial_belief``)."""
        return Belief(self.x0, self.prior)

    def action_set(self, x: int) -> tuple[int, ...]:
        """A(x), sorted (the tie-break order)."""
        row = self.actions[x]
        return tuple(int(a) for a in row[row >= 0])

    def relaxed_actions(self, x: int, k: int | None = None) -> tuple[int, ...]:
        """A-hat (k None) or A-hat_k = union of A(i), i in F^k({x}), = F^{k+1}({x})."""
        n = 0 if k is None else k + 1
        row = self.cells if k is None else x
        return tuple(int(i) for i in np.flatnonzero(self.search_model(n).reach[row, n]))

    def search_model(self, horizon: int) -> SearchModel:
        """The kernel arrays for searches of ``horizon`` decisions (cached per horizon)."""
        model = self._models.get(horizon)
        if model is None:
            model = self._models[horizon] = self._build_model(horizon)
        return model

    def _build_model(self, horizon: int) -> SearchModel:
        # Writable copies: every array of one kind must have one numba type, or a
        # recursive kernel gets two signatures, and numba's cache of recursive
        # functions with casts between signatures segfaults (numba issue #6713).
        power = np.empty((self.cells, horizon + 1, 2))
        power[:, 0] = (0.0, 1.0)
        r01, r11 = self.rest[:, 0], self.rest[:, 1]
        for n in range(horizon):
            # r^{n+1}(y0 -> 1) = (1 - r^n(y0 -> 1)) p01 + r^n(y0 -> 1) p11, in the
            # (1 - p) p01 + p p11 form that keeps exact 0 and 1 exact.
            prev = power[:, n]
            power[:, n + 1] = (1.0 - prev) * r01[:, None] + prev * r11[:, None]
        n_actions = (self.actions >= 0).sum(axis=1).astype(np.int64)
        actions = np.array(self.actions)
        reach, reach_list, reach_size = _reach_table(actions, n_actions, horizon)
        m = self.cells
        dist = np.full((m, m), horizon + 1, dtype=np.int64)
        for n in range(horizon, -1, -1):  # the smallest n with c in F^n({x}) wins
            dist[reach[:m, n]] = n
        return SearchModel(
            horizon=horizon,
            actions=actions,
            n_actions=n_actions,
            sensed=np.array(self.sensed),
            rest_power=power,
            reach=reach,
            reach_list=reach_list,
            reach_size=reach_size,
            dist=dist,
            observations=2,
            stationary=self.stationary,
            q_minus=self.q_minus,
            q_plus=self.q_plus,
            noise_minus=float(binary_entropy(self.q_minus)),
            noise_plus=float(binary_entropy(self.q_plus)),
            gamma=self.gamma,
        )


# -- from_momdp checks (exact) ------------------------------------------------


def _bit(y: int, i: int, m: int) -> int:
    """Value of Y_i in joint index y (Y_0 most significant)."""
    return (y >> (m - 1 - i)) & 1


def _check_layout(momdp: MOMDP, m: int) -> None:
    for i, d in enumerate(momdp.domains):
        if len(d) != 2:
            raise NotFactoredError(f"domains[{i}]", f"Y_{i} has {len(d)} values; cells are binary")
    if len(momdp.states) != m:
        raise NotFactoredError(
            "states", f"{len(momdp.states)} internal states for {m} cells; they must be the cells"
        )
    if tuple(momdp.action_order) != tuple(momdp.states):
        raise NotFactoredError(
            "action_order", "the actions must be the cells, in the order of the states"
        )
    for (x, a), nxt in momdp.successor.items():
        if nxt != a:
            raise NotFactoredError(f"successor[{x!r}, {a!r}]", "f_a(x) must be the cell a")
    if len(momdp.observations) != 2:
        raise NotFactoredError("observations", f"|Z| = {len(momdp.observations)}; expected 2")


def _observation_noise(momdp: MOMDP, m: int) -> tuple[Fraction, Fraction]:
    """(q_minus, q_plus), the same for every action, or NotFactoredError."""
    noise: dict[int, dict[int, Fraction]] = {}
    for a in range(m):
        for y2, row in enumerate(momdp.observation[momdp.states[a]]):
            bit = _bit(y2, a, m)
            dist = dict(row)
            expected = noise.setdefault(bit, dist)
            if dist != expected:
                raise NotFactoredError(
                    f"observation[{momdp.states[a]!r}]",
                    f"p(z' | y', a) at y' = {y2} depends on more than y'_a "
                    "(or the noise differs between actions)",
                )
    zero = Fraction(0)
    q_minus = noise.get(0, {}).get(1, zero)
    q_plus = noise.get(1, {}).get(0, zero)
    return q_minus, q_plus


def _cell_kernels(momdp: MOMDP, action: int, m: int) -> list[tuple[Fraction, Fraction]]:
    """Per-cell chains (p01, p11) under ``action``; checks the joint is their product."""
    label = momdp.states[action]
    rows = momdp.transition[label]
    chains = []
    for i in range(m):
        ones = [
            sum((p for y2, p in rows[v << (m - 1 - i)] if _bit(y2, i, m)), Fraction(0))
            for v in (0, 1)
        ]
        chains.append((ones[0], ones[1]))
    for y, row in enumerate(rows):
        for y2, p in row:
            product = Fraction(1)
            for i, (p01, p11) in enumerate(chains):
                one = p11 if _bit(y, i, m) else p01
                product *= one if _bit(y2, i, m) else 1 - one
            if product != p:
                raise NotFactoredError(
                    f"transition[{label!r}]",
                    f"p(y' = {y2} | y = {y}) = {p} is not the product of per-cell chains "
                    f"({product}); the action couples cells",
                )
    return chains


def _rest_chain(
    kernels: dict[int, list[tuple[Fraction, Fraction]]], i: int, m: int
) -> tuple[Fraction, Fraction]:
    """r_i: the chain of cell i under every action a != i (identity when M = 1)."""
    others = {kernels[a][i] for a in range(m) if a != i}
    if len(others) > 1:
        raise NotFactoredError(
            "transition", f"cell {i} moves by different chains under different other actions"
        )
    return others.pop() if others else (Fraction(0), Fraction(1))


def _product_prior(momdp: MOMDP, m: int) -> list[Fraction]:
    marginals = [
        sum((p for y, p in enumerate(momdp.prior) if _bit(y, i, m)), Fraction(0)) for i in range(m)
    ]
    for y, p in enumerate(momdp.prior):
        product = Fraction(1)
        for i, q in enumerate(marginals):
            product *= q if _bit(y, i, m) else 1 - q
        if product != p:
            raise NotFactoredError(
                "prior", f"p(y = {y}) = {p} is not the product of the marginals ({product})"
            )
    return marginals
