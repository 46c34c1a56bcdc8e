"""A monitoring problem as float enclosures of its exact Fractions, for the interval kernels.

Every input of the kernels (modules ``kernels`` and ``cells``) is a pair (lo, hi) of
floats around an exact number of the problem: the prior marginals, the chains w_i and
r_i, the n-step rest chains r_i^n (computed exactly as Fractions, then enclosed), the
observation model (eq. 12, or the cell's likelihood), the noise entropies H(Z' | y'_a)
(arb at 200 bits), the discount and its powers.  :func:`fraction_bounds` gives the
tightest such pair, so the kernels start from enclosures one ulp wide at most.

Binary problems (``Monitoring.is_binary``) get a :class:`KernelModel` (one number per
cell: P(Y_i = 1)); problems with n-state cells or a |Z|-ary sensor get a
:class:`CellsModel` (a distribution per cell, matrices per cell) for the kernels of
module ``cells``.

The belief is factored (Corollary, eqs. 9-10): fast/model/problem.py gives the
argument, for Case 1, Case 2 and own rest chains alike.  Cells are numbered as in
``Monitoring``; A(x) = {x} + N(x) in index order.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction
from typing import NamedTuple

import networkx as nx
import numpy as np

from mabsense.core import check_horizon
from mabsense.reference.certify.rounding import arb_bounds, fraction_bounds
from mabsense.reference.domains import Matrix, Monitoring

__all__ = [
    "MAX_CELLS",
    "CellsModel",
    "IntervalModel",
    "KernelModel",
    "cells_model",
    "interval_model",
    "rest_powers",
    "sense_powers",
]

#: The interval kernels refuse graphs with more cells (they hold an M x M distance table).
MAX_CELLS = 1024


class KernelModel(NamedTuple):
    """The arrays the kernels read (last axis: 0 = lower end, 1 = upper end).

    ``actions[x, :n_actions[x]]`` is A(x); ``prior[i]`` encloses P(Y_i = 1);
    ``sensed[i, y0]`` encloses w_i(y0 -> 1); ``rest_power[i, n, y0]`` encloses
    r_i^n(y0 -> 1), n = 0..T; ``like[z, y]`` encloses p(z' = z | y'_a = y) (eq. 12);
    ``noise[y]`` encloses H(Z' | y'_a = y); ``gamma`` encloses the discount;
    ``gamma_power[e]`` encloses gamma^e and ``discounts[t]`` = sum_{k<t} gamma^k
    (e, t = 0..T); ``distance[x, c]`` is the graph distance.
    """

    horizon: int
    actions: np.ndarray
    n_actions: np.ndarray
    prior: np.ndarray
    sensed: np.ndarray
    rest_power: np.ndarray
    like: np.ndarray
    noise: np.ndarray
    gamma: np.ndarray
    gamma_power: np.ndarray
    discounts: np.ndarray
    distance: np.ndarray


class CellsModel(NamedTuple):
    """The arrays of the n-state kernels (module ``cells``; last axis: lower, upper end).

    With N = max_i n_i (entries past n_i are exact zeros): ``n_states[i]`` = n_i;
    ``prior[i, y]`` encloses b0(Y_i = y); ``sense_power[i, k, y, y']`` encloses
    (r_i^k w_i)(y -> y'), the chain from a marginal set k steps ago to the predictive
    marginal of a sensing now (k = 0..T); ``like[i, y, z]`` encloses p(z' = z | y'_i = y);
    ``noise[i, y]`` encloses H(Z' | y'_i = y); ``max_info[1]`` is >= ln |Z| (the largest
    I(Y'; Z')); the rest as in :class:`KernelModel`.
    """

    horizon: int
    actions: np.ndarray
    n_actions: np.ndarray
    n_states: np.ndarray
    prior: np.ndarray
    sense_power: np.ndarray
    like: np.ndarray
    noise: np.ndarray
    max_info: np.ndarray
    gamma: np.ndarray
    gamma_power: np.ndarray
    discounts: np.ndarray
    distance: np.ndarray


def sense_powers(rest: Matrix, sensed: Matrix, steps: int) -> list[Matrix]:
    """[r^k w for k = 0..steps], exactly: (r^k w)(y -> y') = sum_u r^k(y -> u) w(u -> y')."""
    out = [sensed]
    for _ in range(steps):
        out.append(_product(rest, out[-1]))
    return out


def _product(a: Matrix, b: Matrix) -> Matrix:
    n = len(b[0])
    return tuple(
        tuple(
            sum((row[u] * b[u][j] for u in range(len(b)) if row[u]), Fraction(0)) for j in range(n)
        )
        for row in a
    )


def rest_powers(chain: tuple[Fraction, Fraction], steps: int) -> list[tuple[Fraction, Fraction]]:
    """[(r^n(0 -> 1), r^n(1 -> 1)) for n = 0..steps], exactly.

    r^{n+1}(y0 -> 1) = (1 - r^n(y0 -> 1)) p01 + r^n(y0 -> 1) p11.
    """
    p01, p11 = chain
    out = [(Fraction(0), Fraction(1))]
    for _ in range(steps):
        out.append(tuple((1 - q) * p01 + q * p11 for q in out[-1]))
    return out


def _binary_entropy_bounds(q: Fraction) -> tuple[float, float]:
    """An enclosure of h(q) = -q ln q - (1 - q) ln(1 - q) from arb at 200 bits."""
    from flint import arb, ctx

    if q in (0, 1):
        return 0.0, 0.0
    old = ctx.prec
    ctx.prec = 200
    try:
        x = arb(q.numerator) / q.denominator
        return arb_bounds(-(x * x.log()) - (1 - x) * (1 - x).log())
    finally:
        ctx.prec = old


def _entropy_bounds(row: tuple[Fraction, ...]) -> tuple[float, float]:
    """An enclosure of H(row) = -sum_z p_z ln p_z (0 ln 0 = 0) from arb at 200 bits."""
    from flint import arb, ctx

    if all(p in (0, 1) for p in row):
        return 0.0, 0.0
    old = ctx.prec
    ctx.prec = 200
    try:
        total = arb(0)
        for p in row:
            if p:
                x = arb(p.numerator) / p.denominator
                total -= x * x.log()
        return arb_bounds(total)
    finally:
        ctx.prec = old


def _ln_bounds(n: int) -> tuple[float, float]:
    """An enclosure of ln n from arb at 200 bits."""
    from flint import arb, ctx

    old = ctx.prec
    ctx.prec = 200
    try:
        return arb_bounds(arb(n).log())
    finally:
        ctx.prec = old


def _pairs(values: list[Fraction]) -> np.ndarray:
    return np.array([fraction_bounds(v) for v in values], dtype=np.float64)


@dataclass(frozen=True, eq=False)
class IntervalModel:
    """A monitoring problem enclosed for searches of ``horizon`` decisions.

    Attributes:
        spec: the exact problem.
        horizon: T, the decisions the arrays serve (rest powers up to T).
        kernel: the kernel arrays (:class:`KernelModel` for a binary problem, else
            :class:`CellsModel`).
    """

    spec: Monitoring
    horizon: int
    kernel: KernelModel | CellsModel

    @property
    def cells(self) -> int:
        """M, the number of cells."""
        return self.spec.cells

    def actions(self, x: int) -> tuple[int, ...]:
        """A(x) in index order."""
        return self.spec.actions(x)

    def with_horizon(self, horizon: int) -> IntervalModel:
        """The same enclosures for searches of ``horizon`` <= self.horizon decisions."""
        horizon = check_horizon(horizon)
        if horizon > self.horizon:
            raise ValueError(f"horizon: {horizon} is beyond the model's {self.horizon}")
        return IntervalModel(self.spec, horizon, self.kernel._replace(horizon=horizon))


def interval_model(spec: Monitoring, horizon: int) -> IntervalModel:
    """The enclosures of ``spec`` for searches of ``horizon`` decisions (module docstring)."""
    horizon = check_horizon(horizon)
    if not isinstance(spec, Monitoring):
        raise ValueError(f"problem: expected a Monitoring instance, got {type(spec).__name__}")
    m = spec.cells
    if m > MAX_CELLS:
        raise ValueError(
            f"grid: {m} cells; certification handles at most {MAX_CELLS} (M x M distances)"
        )
    if not spec.is_binary:
        return IntervalModel(spec, horizon, cells_model(spec, horizon))
    actions, n_actions = _actions(spec)
    prior = _pairs(list(spec.prior))
    sensed = np.array(
        [
            [fraction_bounds(spec.sensed[i][0]), fraction_bounds(spec.sensed[i][1])]
            for i in range(m)
        ],
        dtype=np.float64,
    )
    power = np.array(
        [
            [
                [fraction_bounds(v) for v in pair]
                for pair in rest_powers(spec.rest_chain(i), horizon)
            ]
            for i in range(m)
        ],
        dtype=np.float64,
    )
    like = np.array(
        [
            [fraction_bounds(1 - spec.q_minus), fraction_bounds(spec.q_plus)],
            [fraction_bounds(spec.q_minus), fraction_bounds(1 - spec.q_plus)],
        ],
        dtype=np.float64,
    )
    # H(Z' | y'_a = 0) = h(q_minus), H(Z' | y'_a = 1) = h(q_plus)
    noise = np.array([_binary_entropy_bounds(spec.q_minus), _binary_entropy_bounds(spec.q_plus)])
    gamma, gamma_power, discounts = _discounting(spec.gamma, horizon)
    distance = _distances(spec, horizon)
    kernel = KernelModel(
        horizon=horizon,
        actions=actions,
        n_actions=n_actions,
        prior=prior,
        sensed=sensed,
        rest_power=power,
        like=like,
        noise=noise,
        gamma=gamma,
        gamma_power=gamma_power,
        discounts=discounts,
        distance=distance,
    )
    return IntervalModel(spec, horizon, kernel)


def _actions(spec: Monitoring) -> tuple[np.ndarray, np.ndarray]:
    """A(x) per row padded with -1, and |A(x)|."""
    m = spec.cells
    rows = [spec.actions(x) for x in range(m)]
    actions = np.full((m, max(len(r) for r in rows)), -1, dtype=np.int64)
    for x, r in enumerate(rows):
        actions[x, : len(r)] = r
    return actions, np.array([len(r) for r in rows], dtype=np.int64)


def _discounting(gamma: Fraction, horizon: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Enclosures of gamma, gamma^e (e = 0..T) and sum_{k<t} gamma^k (t = 0..T)."""
    return (
        np.array(fraction_bounds(gamma)),
        _pairs([gamma**e for e in range(horizon + 1)]),
        _pairs([sum((gamma**k for k in range(t)), Fraction(0)) for t in range(horizon + 1)]),
    )


def _distances(spec: Monitoring, horizon: int) -> np.ndarray:
    """Graph distances; unreachable cells are farther than T."""
    m = spec.cells
    lengths = dict(nx.all_pairs_shortest_path_length(spec.graph))
    distance = np.full((m, m), m + horizon + 1, dtype=np.int64)
    for x, row in lengths.items():
        for c, d in row.items():
            distance[x, c] = d
    return distance


def cells_model(spec: Monitoring, horizon: int) -> CellsModel:
    """The :class:`CellsModel` of any problem (binary ones too: the kernels of module
    ``cells`` then enclose the same numbers as those of ``kernels``);
    :func:`interval_model` uses it for n-state cells or a |Z|-ary sensor."""
    m, z = spec.cells, spec.observations
    n = max(spec.states)
    actions, n_actions = _actions(spec)
    prior = np.zeros((m, n, 2))
    power = np.zeros((m, horizon + 1, n, n, 2))
    like = np.zeros((m, n, z, 2))
    noise = np.zeros((m, n, 2))
    for i in range(m):
        cell = spec.cell(i)
        for y, p in enumerate(cell.prior):
            prior[i, y] = fraction_bounds(p)
        for k, matrix in enumerate(sense_powers(cell.rest, cell.sensed, horizon)):
            for y, row in enumerate(matrix):
                for y2, p in enumerate(row):
                    power[i, k, y, y2] = fraction_bounds(p)
        for y, row in enumerate(cell.likelihood):
            noise[i, y] = _entropy_bounds(row)
            for v, p in enumerate(row):
                like[i, y, v] = fraction_bounds(p)
    gamma, gamma_power, discounts = _discounting(spec.gamma, horizon)
    return CellsModel(
        horizon=horizon,
        actions=actions,
        n_actions=n_actions,
        n_states=np.array(spec.states, dtype=np.int64),
        prior=prior,
        sense_power=power,
        like=like,
        noise=noise,
        max_info=np.array(_ln_bounds(z)),
        gamma=gamma,
        gamma_power=gamma_power,
        discounts=discounts,
        distance=_distances(spec, horizon),
    )
