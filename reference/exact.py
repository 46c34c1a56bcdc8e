"""Exact numbers: rationals read without float, and information numbers.

An *information number* is an exact real of the form

    q_0 + sum_p c_p * ln p        (p prime, q_0 and every c_p rational)

that is, an element of Q + span_Q{ln p : p prime}.  Entropies and mutual
informations of rational distributions (eq. 2 of the paper) live in this set:
ln(n/d) is written through the prime factorisations of n and d (sympy), so
the representation is canonical and equality is equality of coefficients.

Certified sign.  The logarithms of the primes are linearly independent over
Q (unique factorisation), and q_0 + sum c_p ln p with some c_p != 0 is never
0: otherwise e^{q_0} = prod p^{-c_p} would be algebraic, but e^q is
transcendental for rational q != 0 (Lindemann) and the product is != 1 for
q_0 = 0 (unique factorisation).  So a number whose log coefficients are not
all zero has a non-zero value, and evaluating it in rigorous interval
arithmetic (mpmath's ``iv``) with the working precision doubled until the
interval excludes 0 terminates.  Exact zero is recognised from the
coefficients.  Checked by tests/test_exact.py (``test_sign_*``).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable, Iterator, Mapping
from contextlib import contextmanager
from fractions import Fraction
from functools import lru_cache

import mpmath
import sympy
from mpmath.ctx_iv import MPIntervalContext
from mpmath.ctx_mp import MPContext

__all__ = [
    "ExactValueError",
    "InfoNumber",
    "as_fraction",
    "compare",
    "entropy",
    "ln",
    "max_with_ties",
    "sign",
    "xlnx",
]

Rational = Fraction | int

#: Working precision (bits) of the first interval evaluation of a sign.
START_PRECISION = 64
#: A sign that is still undecided at this precision is reported as an error
#: (it cannot happen for a well-formed number; the limit guards against bugs).
MAX_PRECISION = 1 << 16

#: This module's own interval and float contexts: their precision is set here
#: only, and a user's ``mpmath.iv.prec`` / ``mpmath.mp.prec`` are never touched
#: (tests/test_exact.py::test_mpmath_precision_stays_local).
IV = MPIntervalContext()
IV.prec = START_PRECISION
MP = MPContext()


class ExactValueError(ValueError):
    """A value that cannot be read as an exact rational; names the field."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field


def as_fraction(value: object, field: str = "value") -> Fraction:
    """Read ``value`` as an exact Fraction.

    Accepts Fraction, int, a decimal or "a/b" string, and float, which is read
    through its shortest decimal string (0.05 -> 1/20), never through its binary
    expansion.  Rejects bool, NaN, infinities and anything else, with an
    :class:`ExactValueError` naming ``field``.
    """
    if isinstance(value, bool):
        raise ExactValueError(field, f"expected a number, got the boolean {value!r}")
    if isinstance(value, Fraction):
        return value
    if isinstance(value, int):
        return Fraction(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ExactValueError(field, f"{value!r} is not a finite number")
        return Fraction(repr(value))
    if isinstance(value, str):
        text = value.strip()
        if text.lower().lstrip("+-") in {"nan", "inf", "infinity"}:
            raise ExactValueError(field, f"{value!r} is not a finite number")
        exponent = text.lower().partition("e")[2]
        if exponent and (not exponent.lstrip("+-").isdigit() or len(exponent.lstrip("+-")) > 4):
            raise ExactValueError(field, f"{value!r}: exponent out of range")
        try:
            return Fraction(text)
        except (ValueError, ZeroDivisionError):
            raise ExactValueError(
                field, f"{value!r} is not a number (write 0.05, 1/20 or 1e-2)"
            ) from None
    if isinstance(value, numbers.Rational):
        return Fraction(value.numerator, value.denominator)
    raise ExactValueError(field, f"expected a number, got {type(value).__name__}")


@lru_cache(maxsize=1 << 16)
def _factor(n: int) -> tuple[tuple[int, int], ...]:
    """Prime factorisation of a positive integer, as sorted (prime, exponent)."""
    return tuple(sorted(sympy.factorint(n).items()))


def _exact(value: object) -> Fraction:
    if isinstance(value, Fraction):
        return value
    if isinstance(value, int) and not isinstance(value, bool):
        return Fraction(value)
    raise TypeError(f"expected an exact rational, got {type(value).__name__}")


class InfoNumber:
    """An exact real ``rational + sum_p logs[p] * ln p`` (p prime).

    Immutable and hashable.  Arithmetic with other InfoNumbers and with
    rationals (Fraction, int) stays exact; multiplication is by rationals only.
    Floats are refused: they are a view (``float(x)``), never an operand.
    Ordering is certified (see the module docstring).

    Every number also carries a rigorous enclosure at START_PRECISION bits
    (an mpmath ``iv`` interval), propagated through the arithmetic by
    interval arithmetic.  A comparison whose difference's enclosure excludes
    0 is decided at once; otherwise the exact difference is re-evaluated from
    its coefficients at doubling precision.  The enclosure only ever decides a
    sign it certifies; equality is always decided on the coefficients.
    """

    __slots__ = ("_box", "_hash", "_logs", "_rational")

    _rational: Fraction
    _logs: dict[int, Fraction]

    def __init__(self, rational: Rational = 0, logs: Mapping[int, Rational] | None = None) -> None:
        items: dict[int, Fraction] = {}
        for p, c in (logs or {}).items():
            if not isinstance(p, int) or isinstance(p, bool) or not sympy.isprime(p):
                raise ValueError(f"log coefficient key {p!r} is not a prime")
            c = _exact(c)
            if c:
                items[p] = c
        self._rational = _exact(rational)
        self._logs = items
        self._hash: int | None = None
        self._box = None

    @classmethod
    def _make(cls, rational: Fraction, logs: dict[int, Fraction], box: object = None) -> InfoNumber:
        """Internal constructor: ``logs`` has prime keys and non-zero values."""
        self = object.__new__(cls)
        self._rational = rational
        self._logs = logs
        self._hash = None
        self._box = box
        return self

    # -- views ---------------------------------------------------------------
    @property
    def rational(self) -> Fraction:
        """The rational part q_0."""
        return self._rational

    @property
    def logs(self) -> dict[int, Fraction]:
        """The coefficients c_p of ln p, by prime (non-zero entries only)."""
        return dict(sorted(self._logs.items()))

    def is_rational(self) -> bool:
        """True when no logarithm is present (the value is then ``rational``)."""
        return not self._logs

    def enclosure(self, precision: int = START_PRECISION) -> mpmath.ctx_iv.ivmpf:
        """A rigorous interval (mpmath ``iv``) containing the value.

        Evaluated from the coefficients: the enclosure is as tight as
        ``precision`` allows, whatever arithmetic produced the number.
        """
        with _iv_precision(precision):
            total = _iv_rational(self._rational)
            for p, c in self._logs.items():
                total += _iv_rational(c) * _iv_log_prime(p, precision)
            return total

    @property
    def box(self) -> mpmath.ctx_iv.ivmpf:
        """The cached enclosure at START_PRECISION bits (see the class docstring)."""
        if self._box is None:
            self._box = self.enclosure()
        return self._box

    def __float__(self) -> float:
        """The nearest float (a display view; never used to decide anything)."""
        with MP.workprec(80):
            total = MP.mpf(self._rational.numerator) / self._rational.denominator
            for p, c in self._logs.items():
                total += MP.mpf(c.numerator) / c.denominator * MP.log(p)
            return float(total)

    def bits(self) -> float:
        """The value in bits (float view): value / ln 2."""
        return float(self) / math.log(2)

    def __repr__(self) -> str:
        logs = ", ".join(
            f"{p}: Fraction({c.numerator}, {c.denominator})" for p, c in sorted(self._logs.items())
        )
        r = self._rational
        return f"InfoNumber(Fraction({r.numerator}, {r.denominator}), {{{logs}}})"

    def __str__(self) -> str:
        terms = []
        if self._rational or not self._logs:
            terms.append(str(self._rational))
        for p, c in sorted(self._logs.items()):
            if c == 1:
                terms.append(f"ln {p}")
            elif c == -1:
                terms.append(f"-ln {p}")
            else:
                terms.append(f"{c}*ln {p}")
        return " + ".join(terms).replace("+ -", "- ")

    # -- arithmetic ------------------------------------------------------------
    @staticmethod
    def _coerce(other: object) -> InfoNumber | None:
        if isinstance(other, InfoNumber):
            return other
        if isinstance(other, Fraction) or (isinstance(other, int) and not isinstance(other, bool)):
            q = Fraction(other)
            with _iv_precision(START_PRECISION):
                return InfoNumber._make(q, {}, _iv_rational(q))
        return None

    def __add__(self, other: object) -> InfoNumber:
        o = self._coerce(other)
        if o is None:
            return NotImplemented
        if not o._logs:
            logs = self._logs
        elif not self._logs:
            logs = o._logs
        else:
            logs = dict(self._logs)
            for p, c in o._logs.items():
                s = logs.get(p, 0) + c
                if s:
                    logs[p] = s
                else:
                    del logs[p]
        box = None
        if self._box is not None and o._box is not None:
            with _iv_precision(START_PRECISION):
                box = self._box + o._box
        return InfoNumber._make(self._rational + o._rational, logs, box)

    __radd__ = __add__

    def __neg__(self) -> InfoNumber:
        box = None if self._box is None else -self._box
        return InfoNumber._make(-self._rational, {p: -c for p, c in self._logs.items()}, box)

    def __pos__(self) -> InfoNumber:
        return self

    def __sub__(self, other: object) -> InfoNumber:
        o = self._coerce(other)
        if o is None:
            return NotImplemented
        return self + (-o)

    def __rsub__(self, other: object) -> InfoNumber:
        o = self._coerce(other)
        if o is None:
            return NotImplemented
        return o + (-self)

    def __mul__(self, other: object) -> InfoNumber:
        if isinstance(other, bool) or not isinstance(other, Fraction | int):
            return NotImplemented
        k = Fraction(other)
        if not k:
            return ZERO
        box = None
        if self._box is not None:
            with _iv_precision(START_PRECISION):
                box = self._box * _iv_rational(k)
        return InfoNumber._make(self._rational * k, {p: c * k for p, c in self._logs.items()}, box)

    __rmul__ = __mul__

    def __truediv__(self, other: object) -> InfoNumber:
        if isinstance(other, bool) or not isinstance(other, Fraction | int):
            return NotImplemented
        return self * (1 / Fraction(other))

    # -- equality and order (certified) ---------------------------------------
    def __eq__(self, other: object) -> bool:
        o = self._coerce(other)
        if o is None:
            return NotImplemented
        return self._rational == o._rational and self._logs == o._logs

    def __hash__(self) -> int:
        # Equal values hash equal: a rational InfoNumber equals its Fraction (and
        # int), so it takes the Fraction's hash (tests/test_exact.py::test_hash_*).
        if self._hash is None:
            if self._logs:
                self._hash = hash((self._rational, frozenset(self._logs.items())))
            else:
                self._hash = hash(self._rational)
        return self._hash

    def __lt__(self, other: object) -> bool:
        return compare(self, other) < 0

    def __le__(self, other: object) -> bool:
        return compare(self, other) <= 0

    def __gt__(self, other: object) -> bool:
        return compare(self, other) > 0

    def __ge__(self, other: object) -> bool:
        return compare(self, other) >= 0

    def __bool__(self) -> bool:
        return bool(self._rational) or bool(self._logs)

    def sign(self) -> int:
        """The certified sign: -1, 0 or 1 (see the module docstring)."""
        return sign(self)


ZERO = InfoNumber._make(Fraction(0), {}, IV.mpf(0))


@contextmanager
def _iv_precision(bits: int) -> Iterator[None]:
    """Set this module's interval precision (:data:`IV`) for a block."""
    old = IV.prec
    IV.prec = bits
    try:
        yield
    finally:
        IV.prec = old


def _iv_rational(q: Fraction) -> mpmath.ctx_iv.ivmpf:
    return IV.mpf(q.numerator) / q.denominator


@lru_cache(maxsize=1 << 14)
def _iv_log_prime(p: int, precision: int) -> mpmath.ctx_iv.ivmpf:
    with _iv_precision(precision):
        return IV.log(p)


def ln(q: object) -> InfoNumber:
    """ln q of a positive rational, exactly: sum of exponents times ln p."""
    q = _exact(q)
    if q <= 0:
        raise ValueError(f"ln of a non-positive number {q}")
    logs: dict[int, Fraction] = {}
    for p, e in _factor(q.numerator):
        logs[p] = Fraction(e)
    for p, e in _factor(q.denominator):
        logs[p] = logs.get(p, 0) - e
    with _iv_precision(START_PRECISION):
        box = IV.log(_iv_rational(q))
    return InfoNumber._make(Fraction(0), {p: c for p, c in logs.items() if c}, box)


def xlnx(q: Fraction) -> InfoNumber:
    """q * ln q with the convention 0 * ln 0 = 0 (entropy's summand)."""
    return ZERO if q == 0 else ln(q) * q


def entropy(distribution: Iterable[Fraction]) -> InfoNumber:
    """H(p) = -sum_i p_i ln p_i in nats, exactly (0 ln 0 = 0).

    Raises ValueError for a negative probability.
    """
    total = ZERO
    for p in distribution:
        if p < 0:
            raise ValueError(f"negative probability {p}")
        total = total - xlnx(p)
    return total


def sign(x: InfoNumber | Rational) -> int:
    """Certified sign of an exact number: -1, 0 or 1.

    Exact zero is read off the coefficients; otherwise the value is enclosed
    in an mpmath ``iv`` interval at 64, 128, 256, ... bits until the interval
    excludes 0, which terminates (module docstring).
    """
    if not isinstance(x, InfoNumber):
        q = _exact(x)
        return (q > 0) - (q < 0)
    if not x._logs:
        return (x._rational > 0) - (x._rational < 0)
    if x._box is not None:
        if x._box.a > 0:
            return 1
        if x._box.b < 0:
            return -1
    precision = START_PRECISION
    while precision <= MAX_PRECISION:
        box = x.enclosure(precision)
        if box.a > 0:
            return 1
        if box.b < 0:
            return -1
        precision *= 2
    raise ArithmeticError(f"sign of {x!r} undecided at {MAX_PRECISION} bits")


def compare(a: InfoNumber | Rational, b: InfoNumber | Rational) -> int:
    """Certified comparison of exact numbers: the sign of a - b (-1, 0 or 1).

    ``a`` and ``b`` are InfoNumbers or rationals (Fraction, int).  Raises TypeError
    for a float (floats are a view, never an operand).
    """
    if not isinstance(a, InfoNumber):
        a = InfoNumber._make(_exact(a), {})
    return sign(a - b)


def max_with_ties(values: Iterable[tuple[object, InfoNumber]]) -> tuple[InfoNumber, list]:
    """The maximum of keyed exact values and every key attaining it, in order.

    Each comparison is certified; exact ties are recognised exactly.
    """
    best: InfoNumber | None = None
    keys: list = []
    for key, value in values:
        if best is None:
            best, keys = value, [key]
            continue
        c = compare(value, best)
        if c > 0:
            best, keys = value, [key]
        elif c == 0:
            keys.append(key)
    if best is None:
        raise ValueError("max of an empty collection")
    return best, keys
