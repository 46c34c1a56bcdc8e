"""The coprime (gcd-free) basis of reference/exact.py (issue 11 item 2).

Large primes below are fixed constants far above SMALL_PRIME_BOUND; each test runs in its own
``fresh_basis`` so that what it splits is not already split by another test.
"""

import itertools
import math
import pickle
from fractions import Fraction

import mpmath
import pytest
import sympy
from hypothesis import given, settings
from hypothesis import strategies as st

from mabsense.reference.exact import (
    BASIS,
    BRACKET_BITS,
    SMALL_PRIME_BOUND,
    InfoNumber,
    compare,
    current_basis,
    fresh_basis,
    linear_combination,
    ln,
    sign,
)

#: Four primes of about 40 digits (sympy.nextprime of fixed numbers).
P, Q, R, S = (int(sympy.nextprime(10**39 * k + 12345)) for k in (3, 5, 7, 11))


def test_large_non_smooth_numbers_are_not_factored() -> None:
    """ln of a product of two 40-digit primes keeps the product as one basis element."""
    with fresh_basis() as basis:
        x = ln(P * Q)
        assert x.logs == {P * Q: 1}
        assert basis.large_elements == (P * Q,)
        assert float(x) == pytest.approx(math.log(P) + math.log(Q))


def test_refinement_splits_and_rewrites_old_numbers() -> None:
    """A later integer sharing P splits P*Q into P and Q; earlier numbers are rewritten."""
    with fresh_basis() as basis:
        pq = ln(P * Q)
        before = hash(pq)
        pr = ln(Fraction(P * R, 4))
        assert set(basis.large_elements) == {P, Q, R}
        assert basis.retired == {P * Q: ((P, 1), (Q, 1))}
        assert pq.logs == {P: 1, Q: 1}
        assert pr.logs == {2: -2, P: 1, R: 1}
        assert pq == ln(P) + ln(Q)
        assert hash(pq) == before == hash(ln(P) + ln(Q))
        assert pq + pr == ln(Fraction(P * P * Q * R, 4))
        assert sign(pq - ln(P) - ln(Q)) == 0


def test_hash_is_invariant_under_refinement() -> None:
    """Equal values hash equal whether written before or after a split (exact.py (d))."""
    with fresh_basis():
        x = ln(P * Q) * Fraction(2, 3) - ln(R * S) / 5 + Fraction(1, 7)
        h = hash(x)
        ln(P * S)  # splits P*Q and R*S
        y = (ln(P) + ln(Q)) * Fraction(2, 3) - (ln(R) + ln(S)) / 5 + Fraction(1, 7)
        assert x == y
        assert hash(x) == hash(y) == h


def test_perfect_powers_are_written_over_their_roots() -> None:
    with fresh_basis() as basis:
        assert ln(P**3).logs == {P: 3}
        assert ln((Q * R) ** 2).logs == {Q * R: 2}
        assert ln(Q).logs == {Q: 1}  # splits Q*R
        assert ln((Q * R) ** 2) == 2 * ln(Q) + 2 * ln(R)
        assert set(basis.large_elements) == {P, Q, R}


def test_constructor_keys() -> None:
    with fresh_basis():
        assert InfoNumber(0, {6: 1}) == ln(6)
        assert InfoNumber(Fraction(1, 2), {P * Q: 3}) == ln(P * Q) * 3 + Fraction(1, 2)
        with pytest.raises(ValueError, match="not coprime"):
            InfoNumber(0, {6: 1, 3: 1})
        with pytest.raises(ValueError, match="perfect power"):
            InfoNumber(0, {P * P: 1})
        with pytest.raises(ValueError, match="integer > 1"):
            InfoNumber(0, {1: 1})


def test_numbers_cross_bases_exactly() -> None:
    """A number written over one basis is rewritten over the current one on use."""
    outside = ln(P * Q) - ln(R)
    with fresh_basis() as inner:
        assert current_basis() is inner is not BASIS
        inside = ln(P) + ln(Q) - ln(R)
        assert inside == outside
        assert hash(inside) == hash(outside)
        blob = pickle.dumps(inside)
    assert current_basis() is BASIS
    assert pickle.loads(blob) == outside
    assert compare(inside, outside) == 0


def test_near_tie_with_large_elements_needs_more_precision() -> None:
    """ln(PQ + 1) - ln(PQ) is about 1e-80: decided by doubling the precision."""
    with fresh_basis():
        tiny = ln(P * Q + 1) - ln(P * Q)
        lo, hi = tiny.bracket()
        assert lo <= 0 <= hi  # the 2^-64 bracket cannot separate it from 0
        assert sign(tiny) == 1
        assert sign(-tiny) == -1


def test_linear_combination_is_the_chain_of_operations() -> None:
    with fresh_basis():
        xs = [ln(P * Q), ln(Fraction(R, 9)), ln(Fraction(3, 2)), InfoNumber(Fraction(5, 7))]
        cs = [Fraction(1, 3), Fraction(-2), Fraction(7, 11), Fraction(1)]
        chain = Fraction(1, 5) + sum((c * x for c, x in zip(cs, xs, strict=True)), InfoNumber())
        combined = linear_combination(zip(cs, xs, strict=True), Fraction(1, 5))
        assert combined == chain
        assert combined.bracket()[0] <= chain.bracket()[1]


def _pairwise_coprime_and_power_free(elements: tuple[int, ...]) -> bool:
    if any(math.gcd(a, b) > 1 for a, b in itertools.combinations(elements, 2)):
        return False
    return all(sympy.perfect_power(e) is False for e in elements)


#: Products of a few large primes (with repeats) and small primes.
POOL = (P, Q, R, S)
products = st.lists(
    st.tuples(
        st.lists(st.sampled_from(POOL), min_size=1, max_size=3),
        st.lists(st.sampled_from((2, 3, 5, 7, 4093)), max_size=3),
    ),
    min_size=1,
    max_size=6,
)


@settings(max_examples=40, deadline=None)
@given(products, st.lists(st.fractions(min_value=-3, max_value=3, max_denominator=12), min_size=6))
def test_coprime_basis_stays_gcd_free(terms: list, coefficients: list[Fraction]) -> None:
    """After any sequence of integers the basis is gcd-free, every number is the sum it
    should be, and its value is that of its integers' logarithms (exact.py (a)-(c))."""
    with fresh_basis() as basis:
        integers = [math.prod(large) * math.prod(small) for large, small in terms]
        numbers = [ln(n) for n in integers]
        assert _pairwise_coprime_and_power_free(basis.large_elements)
        assert all(e >= SMALL_PRIME_BOUND for e in basis.large_elements)
        total = linear_combination(zip(coefficients, numbers, strict=False))
        rebuilt = ln(1)
        for c, (large, small) in zip(coefficients, terms, strict=False):
            for p in (*large, *small):  # the old canonical form, over the known primes
                rebuilt = rebuilt + ln(p) * c
        assert total == rebuilt
        assert hash(total) == hash(rebuilt)
        with mpmath.workdps(120):
            value = sum(
                mpmath.mpf(c.numerator) / c.denominator * mpmath.log(n)
                for c, n in zip(coefficients, integers, strict=False)
            )
            lo, hi = total.bracket()
            assert mpmath.mpf(lo) / 2**BRACKET_BITS <= value <= mpmath.mpf(hi) / 2**BRACKET_BITS
        assert sign(total) == (0 if total.is_rational() else (1 if value > 0 else -1))
