"""The outward rounding of reference/certify/rounding.py (Lemmas 1-3 there).

Every bound is checked against exact rationals (Lemma 1) or python-flint's arb at 200
bits (Lemmas 2-3), on random and on adversarial arguments.
"""

import math
import random
from fractions import Fraction

import pytest
from flint import arb, ctx
from hypothesis import given
from hypothesis import strategies as st

from mabsense.reference.certify.rounding import (
    LN2,
    add_dn,
    add_up,
    arb_bounds,
    div_dn,
    div_up,
    down,
    entropy_bounds,
    fraction_bounds,
    log_bounds,
    mix_bounds,
    mul_dn,
    mul_up,
    neg_xlogx_bounds,
    sub_dn,
    sub_up,
    up,
)

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
probabilities = st.floats(min_value=0.0, max_value=1.0, allow_nan=False)


def _arb(x: float) -> object:
    q = Fraction(x)
    return arb(q.numerator) / q.denominator


@pytest.fixture(autouse=True)
def _precision():
    old = ctx.prec
    ctx.prec = 200
    yield
    ctx.prec = old


@pytest.mark.parametrize(
    "x", [1.0, -1.0, 0.0, 5e-324, -5e-324, 2.2250738585072014e-308, 0.1, 1e300]
)
def test_neighbours_are_the_adjacent_floats(x: float) -> None:
    assert up(x) == math.nextafter(x, math.inf)
    assert down(x) == math.nextafter(x, -math.inf)


@given(finite, finite)
def test_operations_enclose_the_exact_result(a: float, b: float) -> None:
    fa, fb = Fraction(a), Fraction(b)
    for lo, hi, exact in [
        (add_dn, add_up, fa + fb),
        (sub_dn, sub_up, fa - fb),
        (mul_dn, mul_up, fa * fb),
    ]:
        low, high = lo(a, b), hi(a, b)
        if math.isfinite(low) and math.isfinite(high):
            assert Fraction(low) <= exact <= Fraction(high)
    if b != 0:
        low, high = div_dn(a, b), div_up(a, b)
        if math.isfinite(low) and math.isfinite(high):
            assert Fraction(low) <= fa / fb <= Fraction(high)


def test_exact_zero_stays_exact() -> None:
    assert mul_dn(0.3, 0.0) == mul_up(0.0, 0.3) == 0.0
    assert add_dn(0.3, 0.0) == add_up(0.0, 0.3) == 0.3
    assert mix_bounds(0.4, 0.5, 0.0, 0.0, 0.0, 0.0) == (0.0, 0.0)


@given(st.fractions(min_value=-2, max_value=2, max_denominator=10**30))
def test_fraction_bounds_are_the_nearest_floats(q: Fraction) -> None:
    lo, hi = fraction_bounds(q)
    assert Fraction(lo) <= q <= Fraction(hi)
    assert hi == lo or hi == math.nextafter(lo, math.inf)


def _log_arguments() -> list[float]:
    rng = random.Random(2015)
    xs = [rng.random() for _ in range(300)]
    xs += [math.ldexp(rng.random() + 0.5, rng.randint(-1070, 1020)) for _ in range(300)]
    xs += [1.0, 2.0, 0.5, 5e-324, 1e-310, 2.2250738585072014e-308, 1.7976931348623157e308]
    xs += [math.nextafter(1.0, 0.0), math.nextafter(1.0, 2.0), 1 - 1e-9, 1 + 1e-9]
    xs += [math.sqrt(2), 1 / math.sqrt(2), 1 + 1 / 256, 1 + 1 / 128, 2 - 2**-52]
    xs += [1 + (2 * k + 1) / 256 for k in range(0, 128, 7)]  # the table's centres
    return xs


def test_log_bounds_contain_arb() -> None:
    """Lemma 2: lo <= ln x <= hi against arb at 200 bits, a few ulps wide."""
    for x in _log_arguments():
        lo, hi = log_bounds(x)
        exact_lo, exact_hi = arb_bounds(_arb(x).log())
        assert lo <= exact_lo and exact_hi <= hi, x
        assert hi - lo <= 16 * math.ulp(max(abs(lo), abs(hi), 1.0)), x


def test_ln2_encloses_ln_2() -> None:
    lo, hi = arb_bounds(arb(2).log())
    assert LN2[0] <= lo and hi <= LN2[1] and LN2[1] == math.nextafter(LN2[0], 1.0)


def _h(x: object) -> object:
    out = arb(0)
    for t in (x, 1 - x):
        if not t.is_zero():
            out -= t * t.log()
    return out


@given(probabilities, st.floats(min_value=0.0, max_value=1e-6))
def test_entropy_bounds_contain_arb(p: float, width: float) -> None:
    """Lemma 3: the binary entropy on [p, p + width] within [0, 1], at three points."""
    q = min(p + width, 1.0)
    lo, hi = entropy_bounds(p, q)
    for x in (p, q, (p + q) / 2):
        exact_lo, exact_hi = arb_bounds(_h(_arb(x)))
        assert lo <= max(exact_lo, 0.0) and exact_hi <= hi  # h >= 0: arb's ball may reach below
    f_lo, f_hi = neg_xlogx_bounds(p, q)
    for x in (p, q):
        value = -(_arb(x) * _arb(x).log()) if x > 0 else arb(0)
        exact_lo, exact_hi = arb_bounds(value)
        assert f_lo <= max(exact_lo, 0.0) and exact_hi <= f_hi


@given(probabilities, probabilities, probabilities, probabilities)
def test_mix_bounds_contain_every_mix(p: float, q: float, a: float, b: float) -> None:
    p, q = min(p, q), max(p, q)
    lo, hi = mix_bounds(p, q, a, a, b, b)
    for x in (p, q):
        exact = (1 - Fraction(x)) * Fraction(a) + Fraction(x) * Fraction(b)
        assert Fraction(lo) <= exact <= Fraction(hi)
