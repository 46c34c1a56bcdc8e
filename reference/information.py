"""Entropy and mutual information (eq. 2) as exact information numbers.

The reward is R(b, a) = I(Y'; Z' | a), the mutual information between the
next inference state and the observation under the predictive pdf
p(y' | a, b).  Eq. (2) writes it as H(Y' | a) - E_z[H(Y' | z', a)]; mutual
information is symmetric, so it equals

    I = H(Z' | a) - sum_{y'} p(y' | a, b) H(Z' | y', a),

which needs the logarithms of only |Z| numbers p(z' | a, b) per step (the
H(Z' | y', a) are constants of the model).  :func:`mutual_information` uses
the second form; :func:`mutual_information_eq2` is eq. (2) literally, and
tests/test_information.py checks that both are the same exact number.
"""

from __future__ import annotations

from collections.abc import Hashable
from fractions import Fraction

from mabsense.reference.belief import (
    Belief,
    _observation_weights,
    _predicted_weights,
    predict,
    successors,
)
from mabsense.reference.exact import ZERO, InfoNumber, entropy
from mabsense.reference.model import MOMDP

__all__ = ["entropy", "mutual_information", "mutual_information_eq2", "reward"]


def mutual_information(problem: MOMDP, belief: Belief, action: Hashable) -> InfoNumber:
    """R(b, a) = I(Y'; Z' | a) of eq. (2), computed as H(Z') - H(Z' | Y')."""
    weights, d = _predicted_weights(problem, belief, action)
    groups, noise = problem.observation_noise[action]
    mass = [0] * len(noise)
    for w, g in zip(weights, groups, strict=True):
        mass[g] += w
    conditional = ZERO
    for h, m in zip(noise, mass, strict=True):
        if m:
            conditional = conditional + h * Fraction(m, d)
    parts, d_obs = _observation_weights(problem, weights, action)
    etas = [Fraction(sum(w for _, w in part), d * d_obs) for part in parts]
    return entropy(etas) - conditional


def mutual_information_eq2(problem: MOMDP, belief: Belief, action: Hashable) -> InfoNumber:
    """Eq. (2) literally: H(Y' | a) - sum_z p(z' | a, b) H(Y' | z', a)."""
    total = entropy(predict(problem, belief, action))
    for _, eta, child in successors(problem, belief, action):
        total = total - entropy(child.p) * eta
    return total


#: The paper's reward function R(b, a).
reward = mutual_information
