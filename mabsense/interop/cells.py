"""A monitoring problem as per-cell matrices: the one module of the adapters that knows
today's cells are binary.

The Gymnasium environment (``mabsense.gym``) and the pomdp-py models (``mabsense.pomdp``)
read a problem only through a :class:`CellModel`, whose arrays hold, for every cell i,

* ``prior[i]``: the distribution of Y_i at time 0 (the independent prior of Section V);
* ``sensed[i]`` and ``rest[i]``: the chains w_i (cell i is sensed) and r_i (it is not)
  of eq. (11) as n x n matrices, row = the state now, column = the state next;
* ``likelihood[i]``: the sensor p(z' | y'_i) of eq. (12) as an n x |Z| matrix, row = the
  state after the transition, column = the observation;

and see a belief as an (M, n) array of per-cell distributions (:func:`marginals`).  The
truth and the observations of a mission are drawn from these matrices
(:func:`initial_truth`, :func:`step_truth`, :func:`observe`), whatever n and |Z| are.

Binary cells (``FactoredProblem`` today): n = 2 with states (0, 1), a belief's column 1
is P(Y_i = 1) and column 0 its complement, a chain (p01, p11) is the matrix
[[1 - p01, p01], [1 - p11, p11]], and eq. (12) is [[1 - q_minus, q_minus], [q_plus,
1 - q_plus]].  Only :func:`cell_model`, :func:`observation_count`, :func:`marginals` and
:func:`belief_of` say so; when issue 18 brings n-state cells and |Z|-ary sensors they
are what changes (a cell with fewer states than the widest one then pads its row with
zeros).  The Bayes filter and the reward stay those of ``mabsense.update`` and
``mabsense.mutual_information``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mabsense.fast.model.belief import Belief
from mabsense.fast.model.problem import FactoredProblem

__all__ = [
    "CellModel",
    "belief_of",
    "cell_model",
    "draw",
    "entropy",
    "initial_truth",
    "marginals",
    "observation_count",
    "observe",
    "predict",
    "step_truth",
]


def _readonly(a: object) -> np.ndarray:
    a = np.array(a, dtype=np.float64)
    a.flags.writeable = False
    return a


@dataclass(frozen=True, eq=False)
class CellModel:
    """The per-cell matrices of a problem (module docstring); arrays are read-only.

    Attributes:
        prior: (M, n) the distribution of each Y_i at time 0.
        sensed: (M, n, n) w_i, row = y_i, column = y'_i.
        rest: (M, n, n) r_i, the same layout.
        likelihood: (M, n, |Z|) p(z' | y'_i) when cell i is sensed.
    """

    prior: np.ndarray
    sensed: np.ndarray
    rest: np.ndarray
    likelihood: np.ndarray

    @property
    def cells(self) -> int:
        """M, the number of cells."""
        return int(self.prior.shape[0])

    @property
    def states(self) -> int:
        """n, the number of states of the widest cell (2 for binary cells)."""
        return int(self.prior.shape[1])

    @property
    def observations(self) -> int:
        """|Z|, the number of sensor readings."""
        return int(self.likelihood.shape[2])


def _chain(p01: float, p11: float) -> list[list[float]]:
    return [[1.0 - p01, p01], [1.0 - p11, p11]]


def cell_model(problem: FactoredProblem) -> CellModel:
    """The matrices of a binary FactoredProblem (module docstring: the binary reading)."""
    sensor = [[1.0 - problem.q_minus, problem.q_minus], [problem.q_plus, 1.0 - problem.q_plus]]
    return CellModel(
        prior=_readonly(np.column_stack([1.0 - problem.prior, problem.prior])),
        sensed=_readonly([_chain(*w) for w in problem.sensed]),
        rest=_readonly([_chain(*r) for r in problem.rest]),
        likelihood=_readonly([sensor] * problem.cells),
    )


def observation_count(problem: FactoredProblem) -> int:
    """|Z| of a problem without building its matrices (binary sensors: 2)."""
    return 2


def marginals(belief: Belief) -> np.ndarray:
    """The belief's per-cell distributions as a new (M, n) float64 array (binary:
    columns P(Y_i = 0), P(Y_i = 1))."""
    return np.column_stack([1.0 - belief.p, belief.p])


def belief_of(x: int, distributions: np.ndarray) -> Belief:
    """The mabsense Belief (x, per-cell distributions), the inverse of :func:`marginals`.

    Raises ValueError when ``distributions`` is not an (M, 2) array of rows that sum to 1
    (within 1e-9) with entries in [0, 1].
    """
    d = np.asarray(distributions, dtype=np.float64)
    if d.ndim != 2 or d.shape[1] != 2:
        raise ValueError(f"belief: expected an (M, 2) array of distributions, got {d.shape}")
    if not np.all((d >= 0.0) & (d <= 1.0)) or not np.allclose(d.sum(axis=1), 1.0, atol=1e-9):
        raise ValueError("belief: every row must be a distribution (entries in [0, 1], sum 1)")
    return Belief(x, d[:, 1])


def draw(probabilities: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One categorical draw per row of ``probabilities`` (last axis = the outcomes).

    One uniform u per row; the outcome is the first k with u < P(0) + ... + P(k) (the last
    cumulative sum is set to 1, so rounding cannot leave u above every sum).  An outcome
    of probability 0 is never drawn (its cumulative sum equals its predecessor's).
    """
    cdf = np.cumsum(probabilities, axis=-1)
    cdf[..., -1] = 1.0
    u = rng.random(cdf.shape[:-1])
    return np.argmax(u[..., None] < cdf, axis=-1)


def initial_truth(model: CellModel, rng: np.random.Generator) -> np.ndarray:
    """y_0: every Y_i drawn from its prior, independently (M uniforms)."""
    return draw(model.prior, rng)


def step_truth(
    model: CellModel, truth: np.ndarray, action: int, rng: np.random.Generator
) -> np.ndarray:
    """y': cell ``action`` moves by its sensed chain w_a, every other cell by r_i (eq. 11);
    M uniforms."""
    rows = model.rest[np.arange(model.cells), truth]
    rows[action] = model.sensed[action, truth[action]]
    return draw(rows, rng)


def observe(model: CellModel, truth: np.ndarray, action: int, rng: np.random.Generator) -> int:
    """z' ~ p(z' | y'_a) of eq. (12) from the new truth of the sensed cell; one uniform."""
    return int(draw(model.likelihood[action, truth[action]], rng))


def predict(model: CellModel, distributions: np.ndarray, action: int) -> np.ndarray:
    """The predictive distributions p(y'_i | a, b): row i times r_i, row a times w_a."""
    out = np.einsum("ij,ijk->ik", distributions, model.rest)
    out[action] = distributions[action] @ model.sensed[action]
    return out


def entropy(distributions: np.ndarray) -> np.ndarray:
    """H(Y_i) = -sum_y p ln p in nats per row (0 ln 0 = 0)."""
    p = np.asarray(distributions, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        terms = np.where(p > 0.0, -p * np.log(p), 0.0)
    return terms.sum(axis=-1)
