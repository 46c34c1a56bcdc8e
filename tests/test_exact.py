"""Exact numbers: reading rationals, information numbers, certified signs."""

from fractions import Fraction

import mpmath
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mabsense.reference.exact import (
    ExactValueError,
    InfoNumber,
    as_fraction,
    compare,
    ln,
    max_with_ties,
    sign,
    xlnx,
)

PRIMES = [2, 3, 5, 7, 11, 13, 1009]


def assert_typed_equal(a: object, b: object) -> None:
    """Equal value and equal type (a float sneaking in is a bug)."""
    assert type(a) is type(b), (type(a), type(b))
    assert a == b


@pytest.mark.parametrize(
    ("value", "expected"),
    [
        (0.05, Fraction(1, 20)),
        ("0.05", Fraction(1, 20)),
        ("1/20", Fraction(1, 20)),
        (" 3/20 ", Fraction(3, 20)),
        ("1e-2", Fraction(1, 100)),
        (1, Fraction(1)),
        (Fraction(2, 3), Fraction(2, 3)),
        (0.1, Fraction(1, 10)),
    ],
)
def test_as_fraction_reads_exactly(value: object, expected: Fraction) -> None:
    assert_typed_equal(as_fraction(value), expected)


@pytest.mark.parametrize(
    "value",
    [
        float("nan"),
        float("inf"),
        -float("inf"),
        "nan",
        "inf",
        "-Infinity",
        True,
        None,
        "1/0",
        "abc",
        "1e99999",
        [1],
        {},
    ],
)
def test_as_fraction_rejects(value: object) -> None:
    with pytest.raises(ExactValueError) as info:
        as_fraction(value, "prior[3]")
    assert info.value.field == "prior[3]"
    assert str(info.value).startswith("prior[3]: ")


def test_ln_is_canonical() -> None:
    assert ln(8) == 3 * ln(2)
    assert ln(Fraction(1, 2)) == -ln(2)
    assert ln(6) == ln(2) + ln(3)
    assert ln(1) == 0
    assert ln(Fraction(9, 4)).logs == {2: -2, 3: 2}
    assert_typed_equal(ln(6) - ln(3), ln(2))
    with pytest.raises(ValueError):
        ln(0)


def test_xlnx_convention() -> None:
    assert xlnx(Fraction(0)) == 0
    assert xlnx(Fraction(1, 2)) == -ln(2) / 2


def test_floats_are_refused_as_operands() -> None:
    with pytest.raises(TypeError):
        ln(2) + 0.5
    with pytest.raises(TypeError):
        ln(2) * 0.5
    with pytest.raises(TypeError):
        compare(ln(2), 0.69)
    assert ln(2) != 0.6931471805599453


def test_sign_simple() -> None:
    assert sign(ln(2) - Fraction(69, 100)) == 1
    assert sign(ln(2) - Fraction(70, 100)) == -1
    assert sign(ln(3) - ln(2)) == 1
    assert sign(ln(6) - ln(2) - ln(3)) == 0
    assert sign(Fraction(-1, 3)) == -1
    assert sign(InfoNumber()) == 0


def test_sign_near_tie_needs_more_precision() -> None:
    # A rational within 1e-40 of ln 2: the 64-bit enclosure cannot decide.
    with mpmath.workdps(60):
        approx = Fraction(int(mpmath.log(2) * 10**45), 10**45)
    assert sign(ln(2) - approx) == 1
    assert sign(approx - ln(2)) == -1
    assert sign(ln(2) - approx - Fraction(1, 10**44)) == -1


def test_repr_round_trips() -> None:
    x = ln(Fraction(3, 20)) * Fraction(7, 9) + Fraction(1, 3)
    assert eval(repr(x), {"InfoNumber": InfoNumber, "Fraction": Fraction}) == x


def test_str_shows_the_expression() -> None:
    assert str(ln(2) * Fraction(1, 2) - ln(5)) == "1/2*ln 2 - ln 5"
    assert str(InfoNumber()) == "0"


def test_constructor_validates() -> None:
    with pytest.raises(ValueError):
        InfoNumber(0, {4: 1})
    with pytest.raises(TypeError):
        InfoNumber(0.5)


def test_max_with_ties_keeps_exact_ties() -> None:
    best, keys = max_with_ties([("a", ln(2)), ("b", ln(3)), ("c", ln(6) - ln(2))])
    assert best == ln(3)
    assert keys == ["b", "c"]


numbers = st.builds(
    lambda q, cs: InfoNumber(q, dict(zip(PRIMES, cs, strict=False))),
    st.fractions(max_denominator=10**6).filter(lambda q: abs(q) < 100),
    st.lists(st.fractions(max_denominator=10**6).filter(lambda q: abs(q) < 100), max_size=7),
)


@settings(max_examples=200, deadline=None)
@given(numbers)
def test_sign_agrees_with_high_precision(x: InfoNumber) -> None:
    with mpmath.workdps(200):
        value = mpmath.mpf(x.rational.numerator) / x.rational.denominator
        for p, c in x.logs.items():
            value += mpmath.mpf(c.numerator) / c.denominator * mpmath.log(p)
    # A number with a log term is never 0 (reference.exact); 200 digits resolve it here.
    expected = (x.rational > 0) - (x.rational < 0) if x.is_rational() else (1 if value > 0 else -1)
    assert sign(x) == expected
    assert float(x) == pytest.approx(float(value), abs=1e-12)
    assert x.box.a <= value <= x.box.b


@settings(max_examples=100, deadline=None)
@given(numbers, numbers, numbers)
def test_order_is_consistent(a: InfoNumber, b: InfoNumber, c: InfoNumber) -> None:
    assert compare(a, b) == -compare(b, a)
    assert (a - b) + b == a
    if compare(a, b) <= 0 and compare(b, c) <= 0:
        assert compare(a, c) <= 0
    assert_typed_equal(a * Fraction(3, 7) / Fraction(3, 7), a)


def test_hash_of_equal_values_is_equal() -> None:
    """Equal values hash equal (a set or dict key treats them as one)."""
    three = InfoNumber(3)
    assert three == 3 == Fraction(3)
    assert hash(three) == hash(3) == hash(Fraction(3))
    half = InfoNumber(Fraction(1, 2))
    assert hash(half) == hash(Fraction(1, 2))
    assert len({three, 3, Fraction(3), half, Fraction(1, 2)}) == 2
    lg = ln(Fraction(3, 2))
    assert hash(lg) == hash(ln(3) - ln(2))


def test_mpmath_precision_stays_local() -> None:
    """Certified signs use this module's own contexts: mpmath's globals are untouched,
    and a user's setting of them does not change a result."""
    tiny = ln(Fraction(2**200 + 1, 2**200))  # about 2^-200: 64 bits cannot separate it from 0
    old = (mpmath.iv.prec, mpmath.mp.prec)
    try:
        mpmath.iv.prec, mpmath.mp.prec = 12, 12
        assert sign(tiny) == 1
        assert sign(-tiny) == -1
        assert float(ln(3)) == 1.0986122886681098
        assert (mpmath.iv.prec, mpmath.mp.prec) == (12, 12)
    finally:
        mpmath.iv.prec, mpmath.mp.prec = old
