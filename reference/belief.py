"""Exact beliefs b = (x, p(y)) and the Bayes filter of eq. (1).

    p(y' | z', a, b) = p(z' | y', a) p(y' | a, b) / eta,
    p(y' | a, b)     = sum_y p(y' | y, a) p(y),
    eta              = p(z' | a, b).

An observation of probability 0 is not a branch of the belief tree:
:func:`successors` omits it and :func:`update` refuses it with an error that
prints b, a and z (as POMDPTools' DiscreteUpdater does).

Beliefs are Fractions.  Internally the filter works on integer weights over
one common denominator (a belief p = w / D, a kernel K = n / D_K), which is
the same exact arithmetic without a gcd per operation; tests/test_belief.py
checks it against the Fraction formulas above.
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Sequence
from fractions import Fraction

from mabsense.reference.model import MOMDP

__all__ = [
    "Belief",
    "ZeroProbabilityObservation",
    "initial_belief",
    "observation_probabilities",
    "predict",
    "successors",
    "update",
]


class Belief:
    """b = (x, p(y)): the internal state and a distribution over the joint Y.

    ``p`` is a tuple of Fractions, dense over the joint index of the problem
    (``MOMDP.joint_values``).  Immutable and hashable (the hash is cached, as
    beliefs are memo keys of the value iteration).
    """

    __slots__ = ("_hash", "p", "x")

    x: Hashable
    p: tuple[Fraction, ...]

    def __init__(self, x: Hashable, p: Sequence[Fraction]) -> None:
        p = tuple(p)
        if any(not isinstance(q, Fraction) or q < 0 for q in p) or sum(p, Fraction(0)) != 1:
            raise ValueError(f"belief p(y) is not a distribution of Fractions: {p}")
        object.__setattr__(self, "x", x)
        object.__setattr__(self, "p", p)
        object.__setattr__(self, "_hash", None)

    @classmethod
    def _trusted(cls, x: Hashable, p: tuple[Fraction, ...]) -> Belief:
        """Internal constructor for a p already known to be a distribution."""
        self = object.__new__(cls)
        object.__setattr__(self, "x", x)
        object.__setattr__(self, "p", p)
        object.__setattr__(self, "_hash", None)
        return self

    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError("Belief is immutable")

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Belief):
            return NotImplemented
        return self.x == other.x and self.p == other.p

    def __hash__(self) -> int:
        if self._hash is None:
            object.__setattr__(self, "_hash", hash((self.x, self.p)))
        return self._hash

    def __repr__(self) -> str:
        return f"Belief(x={self.x!r}, p=({', '.join(str(q) for q in self.p)}))"


class ZeroProbabilityObservation(ValueError):
    """eta = p(z' | a, b) = 0: the observation cannot follow (b, a)."""

    def __init__(self, belief: Belief, action: Hashable, z: Hashable) -> None:
        super().__init__(
            f"observation z={z!r} has probability 0 after action a={action!r} "
            f"in belief b={belief!r}"
        )


def initial_belief(problem: MOMDP) -> Belief:
    """b_0 = (x_0, prior)."""
    return Belief(problem.x0, problem.prior)


def _allowed(problem: MOMDP, belief: Belief, action: Hashable) -> None:
    if action not in problem.actions.get(belief.x, ()):
        raise ValueError(f"action {action!r} is not in A(x) for x={belief.x!r}")


def _predicted_weights(problem: MOMDP, belief: Belief, action: Hashable) -> tuple[list[int], int]:
    """p(y' | a, b) as integer weights w and a denominator D (p = w / D)."""
    _allowed(problem, belief, action)
    d_belief = math.lcm(*(q.denominator for q in belief.p))
    d_kernel, rows = problem.integer_transition[action]
    out = [0] * problem.size
    for q, row in zip(belief.p, rows, strict=True):
        if q:
            w = q.numerator * (d_belief // q.denominator)
            for y2, n in row:
                out[y2] += w * n
    return out, d_belief * d_kernel


def _observation_weights(
    problem: MOMDP, weights: list[int], action: Hashable
) -> tuple[list[list[tuple[int, int]]], int]:
    """For each z, the integer weights of p(z' | y', a) p(y' | a, b), and their D."""
    d_obs, rows = problem.integer_observation[action]
    parts: list[list[tuple[int, int]]] = [[] for _ in problem.observations]
    for y2, (w, row) in enumerate(zip(weights, rows, strict=True)):
        if w:
            for z, n in row:
                parts[z].append((y2, w * n))
    return parts, d_obs


def predict(problem: MOMDP, belief: Belief, action: Hashable) -> tuple[Fraction, ...]:
    """The predictive pdf p(y' | a, b) = sum_y p(y' | y, a) p(y)."""
    weights, d = _predicted_weights(problem, belief, action)
    return tuple(Fraction(w, d) for w in weights)


def observation_probabilities(
    problem: MOMDP, belief: Belief, action: Hashable
) -> tuple[Fraction, ...]:
    """p(z' | a, b) for every z' (in ``problem.observations`` order)."""
    weights, d = _predicted_weights(problem, belief, action)
    parts, d_obs = _observation_weights(problem, weights, action)
    return tuple(Fraction(sum(w for _, w in part), d * d_obs) for part in parts)


def successors(
    problem: MOMDP, belief: Belief, action: Hashable
) -> list[tuple[Hashable, Fraction, Belief]]:
    """(z', eta, tau(b, a, z')) for every observation of positive probability."""
    weights, d = _predicted_weights(problem, belief, action)
    parts, d_obs = _observation_weights(problem, weights, action)
    x2 = problem.successor[(belief.x, action)]
    zero = Fraction(0)
    out = []
    for z, part in enumerate(parts):
        total = sum(w for _, w in part)
        if total:
            post = [zero] * problem.size
            for y2, w in part:
                post[y2] = Fraction(w, total)
            eta = Fraction(total, d * d_obs)
            out.append((problem.observations[z], eta, Belief._trusted(x2, tuple(post))))
    return out


def update(problem: MOMDP, belief: Belief, action: Hashable, z: Hashable) -> Belief:
    """tau(b, a, z') of eq. (1); raises ZeroProbabilityObservation if eta = 0."""
    if z not in problem.observations:
        raise ValueError(f"z={z!r} is not an observation of the problem")
    for z2, _, child in successors(problem, belief, action):
        if z2 == z:
            return child
    raise ZeroProbabilityObservation(belief, action, z)
