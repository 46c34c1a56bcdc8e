"""A symbolic proof of Corollary 1 (eqs. 9 and 10) on a two-variable binary instance.

Y1 is sensed: it moves by the chain (a01, a11) = (P(0 -> 1), P(1 -> 1)) and
z' reads it with false-negative / false-positive probabilities (q-, q+) as
in eq. (12); Y2 is stationary; the prior is P(Y1 = 1) = p1 and P(Y2 = 1) =
p2, independently.  Everything is derived from the joint model by sympy with
the six parameters as symbols, nothing is evaluated at numbers:

* eq. (9): the joint posterior minus the product of its marginals cancels to
  the zero rational function, for every y' and z' (``cancel`` puts a rational
  function in lowest terms, so the result is 0 exactly when the identity
  holds for all parameter values); and Y2's posterior marginal is p2.
* eq. (10): I(Y'; Z') - I(Y1'; Z'), both computed from eq. (2) literally
  (H of the predictive minus the expected H of the posterior), is rewritten
  with every logarithm of a rational function split over the irreducible
  factors of its numerator and denominator, log|f| becoming one symbol L_f
  per factor.  The difference is then linear in the L_f with rational
  coefficients, and every coefficient cancels to 0: the difference is zero
  whatever the values of the logarithms, hence zero.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Mapping

import sympy as sp

P1, P2, A01, A11, QM, QP = sp.symbols("p1 p2 a01 a11 q_minus q_plus", positive=True)
PARAMETERS = (P1, P2, A01, A11, QM, QP)
JOINT = tuple(itertools.product((0, 1), repeat=2))
Distribution = Mapping[tuple[int, ...], sp.Expr]


def bernoulli(p: sp.Expr, value: int) -> sp.Expr:
    return p if value else 1 - p


def model(read: int = 0) -> tuple[dict[int, sp.Expr], Distribution, dict[int, Distribution]]:
    """p(z' | a, b), p(y' | a, b) and the posteriors p(y' | z', a, b) of eq. (1).

    Derived from the joint model; z' reads Y1 (``read=0``, the instance of
    the module docstring) or, as a negative control breaking Property 3, Y2.
    """
    prior = {y: bernoulli(P1, y[0]) * bernoulli(P2, y[1]) for y in JOINT}
    chain = {0: A01, 1: A11}

    def transition(y: tuple[int, int], y2: tuple[int, int]) -> sp.Expr:
        return bernoulli(chain[y[0]], y2[0]) * (1 if y2[1] == y[1] else 0)

    def sense(z: int, y2: tuple[int, int]) -> sp.Expr:
        zero = 1 - QM if y2[read] == 0 else QP  # p(z' = 0 | y'), eq. (12)
        return zero if z == 0 else 1 - zero

    predictive = {y2: sum(transition(y, y2) * prior[y] for y in JOINT) for y2 in JOINT}
    eta = {z: sum(sense(z, y2) * predictive[y2] for y2 in JOINT) for z in (0, 1)}
    posterior = {z: {y2: sense(z, y2) * predictive[y2] / eta[z] for y2 in JOINT} for z in (0, 1)}
    return eta, predictive, posterior


def marginal(p: Distribution, i: int) -> dict[tuple[int, ...], sp.Expr]:
    return {(v,): sum(q for y, q in p.items() if y[i] == v) for v in (0, 1)}


class LogAtoms:
    """log|r| of rational functions r, as sums of symbols L_f over irreducible factors f."""

    def __init__(self) -> None:
        self.atoms: dict[sp.Expr, sp.Symbol] = {}

    def symbol(self, factor: sp.Expr) -> sp.Symbol:
        poly = sp.Poly(factor, *PARAMETERS)
        key = sp.expand(-factor if poly.LC() < 0 else factor)
        return self.atoms.setdefault(key, sp.Symbol(f"L{len(self.atoms)}"))

    def log_abs(self, r: sp.Expr) -> sp.Expr:
        numerator, denominator = sp.fraction(sp.cancel(sp.together(r)))
        out = sp.Integer(0)
        for part, sign in ((numerator, 1), (denominator, -1)):
            coefficient, factors = sp.factor_list(part, *PARAMETERS)
            out += sign * sp.log(abs(coefficient))
            out += sum(sign * e * self.symbol(f) for f, e in factors)
        return out

    def entropy(self, ps: Iterable[sp.Expr]) -> sp.Expr:
        """H = -sum p log p; p > 0, so log p = log|p|."""
        return -sum(sp.cancel(p) * self.log_abs(p) for p in ps)


def mutual_information(
    logs: LogAtoms,
    eta: Mapping[int, sp.Expr],
    predictive: Distribution,
    posteriors: Mapping[int, Distribution],
) -> sp.Expr:
    """Eq. (2): H(Y' | a) - sum_z p(z' | a, b) H(Y' | z', a)."""
    expected = sum(eta[z] * logs.entropy(posteriors[z].values()) for z in (0, 1))
    return logs.entropy(predictive.values()) - expected


def test_posterior_separation_symbolically() -> None:
    """Eq. (9): p(y1', y2' | z') = p(y1' | z') p(y2' | z'), and p(y2' | z') = p(y2)."""
    _, _, posterior = model()
    for z in (0, 1):
        post = posterior[z]
        first, second = marginal(post, 0), marginal(post, 1)
        for y in JOINT:
            assert sp.cancel(post[y] - first[y[:1]] * second[y[1:]]) == 0
        assert sp.cancel(second[(1,)] - P2) == 0
        # not trivially so: the posterior of Y1 does depend on z'
        assert sp.cancel(first[(1,)] - marginal(posterior[1 - z], 0)[(1,)]) != 0


def information_gap(read: int) -> tuple[sp.Expr, sp.Expr, list[sp.Symbol]]:
    """(I(Y'; Z') - I(Y1'; Z'), I(Y1'; Z'), the log symbols L_f), from eq. (2) literally."""
    eta, predictive, posterior = model(read)
    logs = LogAtoms()
    joint = mutual_information(logs, eta, predictive, posterior)
    arm = mutual_information(
        logs, eta, marginal(predictive, 0), {z: marginal(posterior[z], 0) for z in (0, 1)}
    )
    return sp.expand(joint - arm), sp.expand(arm), sorted(logs.atoms.values(), key=str)


def vanishes(expression: sp.Expr, atoms: list[sp.Symbol]) -> bool:
    """True when every L_f coefficient and the L-free part cancel to 0."""
    parts = [expression.coeff(atom) for atom in atoms]
    parts.append(expression.subs(dict.fromkeys(atoms, 0)))
    return all(sp.cancel(part) == 0 for part in parts)


def test_mi_separation_symbolically() -> None:
    """Eq. (10): I(Y'; Z') - I(Y1'; Z') is identically 0 in the six parameters."""
    difference, arm, atoms = information_gap(read=0)
    assert len(atoms) >= 6  # log|f| for p2, 1 - p2, q-, q+, ... really occur
    assert vanishes(difference, atoms)
    assert not vanishes(arm, atoms)  # I(Y1'; Z') itself is not 0


def test_negative_control_when_z_reads_the_other_variable() -> None:
    """With z' reading Y2 (Property 3 broken for Y_a = {Y1}) the same procedure finds no 0."""
    difference, _, atoms = information_gap(read=1)
    assert not vanishes(difference, atoms)
