"""Outward-rounded float64 arithmetic: rigorous enclosures of +, -, *, /, ln and entropy.

Every function here returns a float that is *certainly* below (``*_dn``) or above
(``*_up``) the exact real result of its exact float arguments.  No value is an
approximation: a pair (lo, hi) built from these functions is an enclosure, and every
certified statement of ``mabsense.reference.certify`` is a statement about such pairs.

Lemma 1 (one rounding).  IEEE 754 binary64 +, -, *, / are correctly rounded: with
round-to-nearest (the only mode used; numba never enables fast-math here, and x86-64
computes in SSE2 registers without extended precision), fl(x op y) is one of the two
floats f1 <= v <= f2 adjacent to the exact v = x op y (or v itself).  If fl = f1 then
v <= f2 = succ(fl); if fl = f2 then v >= f1 = pred(fl).  So

    pred(fl(x op y)) <= x op y <= succ(fl(x op y)),

with pred/succ the neighbouring floats (:func:`down`, :func:`up`, by one step of the
bit pattern), for every finite result, subnormal or not (no overflow occurs: every
quantity here is a probability, an entropy or a value below T ln 2).  The
``*_dn``/``*_up`` functions are pred/succ of the correctly rounded operation.  A fused
multiply-add would break nothing either (its single rounding obeys the same lemma),
and none can form across :func:`up`/:func:`down`, which read the bits.

Lemma 2 (ln).  For a float x > 0, :func:`log_bounds` reads x = m 2^e exactly from its
bits (m in [1, 2); a subnormal x is first scaled by 2^64, exactly), picks the table
centre c = 1 + (2k + 1)/256 of the interval [1 + k/128, 1 + (k + 1)/128) that holds m
(k = the top 7 fraction bits; c is a float), and uses

    ln x = e ln 2 + ln c + ln(m / c),   ln(m / c) = 2 atanh(v),   v = (m - c) / (m + c),
    atanh(v) = v + v^3 / 3 + v^5 / 5 + tail,   0 <= tail <= v^7 / (7 (1 - v^2)),

for v >= 0 (and -atanh(-v) for v < 0).  m - c is exact (Sterbenz: c / 2 <= m <= 2 c);
|m - c| <= 1/256 and m + c >= 2 give |v| <= 2^-9, so the tail is at most 2.3e-20 (a
geometric series of ratio v^2), added to the upper end.  m + c and the division are
enclosed by Lemma 1; the three terms are positive and increasing in v, so the lower end
is the sum at v_lo with every coefficient and operation rounded down, the upper end the
same at v_hi rounded up.  The constants ln c (128 of them) and ln 2 are enclosed once,
at import, from python-flint's arb at 200 bits (:data:`LN2`), and 1/3, 1/5 from exact
rationals.  So ``lo <= ln x <= hi``, a few ulps apart.  No libm function is trusted.

Lemma 3 (entropy).  f(x) = -x ln x has f'(x) = -ln x - 1, so on [a, 1] (a > 0)
|f'| <= 1 + |ln a| =: D and f([a, b]) lies in [f(a) - D (b - a), f(a) + D (b - a)]; f(a)
is enclosed from the enclosure of ln a (Lemma 2) and Lemma 1.  On [0, b], f >= 0 and
f <= f(b) when b <= 1/e (f increases there), f <= 1/e otherwise
(:func:`neg_xlogx_bounds`).  The entropy of a two-point distribution is the sum of its
two f terms, clamped to [0, ln 2] (:func:`entropy_bounds`).  The entropy of a |Z|-point
distribution whose points are enclosed one by one, H = sum_z f(eta_z), is the sum of the
|Z| enclosures of the f terms (each by the above, summed by Lemma 1), and 0 <= H <= ln |Z|,
so both ends may be clamped there, with ln |Z| enclosed from arb at 200 bits as ln 2 is
(module ``cells``, note V3; tests/test_certify_cells.py).

Tests: tests/test_certify_rounding.py checks Lemma 1's neighbours, Lemma 2 against arb
at 200 bits on random, tiny, huge, near-1, near-sqrt(2) and power-of-two arguments
(``test_log_bounds_contain_arb``), and Lemma 3 against arb
(``test_entropy_bounds_contain_arb``).
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

__all__ = [
    "LN2",
    "add_dn",
    "add_up",
    "arb_bounds",
    "div_dn",
    "div_up",
    "down",
    "entropy_bounds",
    "fraction_bounds",
    "log_bounds",
    "mix_bounds",
    "mul_dn",
    "mul_up",
    "neg_xlogx_bounds",
    "sub_dn",
    "sub_up",
    "up",
]


# -- exact rationals and arb balls as float enclosures (Python) -----------------------


def fraction_bounds(q: Fraction | int) -> tuple[float, float]:
    """(lo, hi): the largest float <= q and the smallest float >= q (equal when q is a float).

    ``float(Fraction)`` divides two Python ints, which CPython rounds correctly, so the
    neighbour on the other side is one ``math.nextafter`` away.  Exact comparisons only.
    """
    q = Fraction(q)
    f = float(q)
    exact = Fraction(f)
    if exact == q:
        return f, f
    if exact < q:
        return f, math.nextafter(f, math.inf)
    return math.nextafter(f, -math.inf), f


def _arb_fraction(x: object) -> Fraction:
    """The exact value of an arb with radius 0 (an endpoint), as a Fraction."""
    man, exp = x.mid().man_exp()
    man, exp = int(man), int(exp)
    return Fraction(man * 2**exp) if exp >= 0 else Fraction(man, 2**-exp)


def arb_bounds(x: object) -> tuple[float, float]:
    """(lo, hi) floats with lo <= every point of the arb ball x <= hi (outward)."""
    if not x.is_finite():
        raise ArithmeticError(f"arb ball {x} is not finite")
    return fraction_bounds(_arb_fraction(x.lower()))[0], fraction_bounds(_arb_fraction(x.upper()))[
        1
    ]


def _ln2_bounds() -> tuple[float, float]:
    from flint import arb, ctx

    old = ctx.prec
    ctx.prec = 200
    try:
        return arb_bounds(arb(2).log())
    finally:
        ctx.prec = old


#: ln 2 enclosed by two floats (from arb at 200 bits; Lemma 2).
LN2 = np.array(_ln2_bounds())
LN2.flags.writeable = False
#: The table of Lemma 2: c_k = 1 + (2k + 1) / 256, k < 128 (exact floats), and ln c_k
#: enclosed from arb at 200 bits (column 0 below, column 1 above).
TABLE_BITS = 7
_CENTRES = np.array([1.0 + (2 * k + 1) / 256.0 for k in range(1 << TABLE_BITS)])
_CENTRES.flags.writeable = False


def _log_table() -> np.ndarray:
    from flint import arb, ctx

    old = ctx.prec
    ctx.prec = 200
    try:
        return np.array([arb_bounds((arb(256 + 2 * k + 1) / 256).log()) for k in range(128)])
    finally:
        ctx.prec = old


_LOG_CENTRES = _log_table()
_LOG_CENTRES.flags.writeable = False
#: 1/3 and 1/5, rounded down (row 0) and up (row 1): the atanh series of Lemma 2.
_THIRD = np.array(fraction_bounds(Fraction(1, 3)))
_FIFTH = np.array(fraction_bounds(Fraction(1, 5)))
#: An upper bound on the series tail v^7 / (7 (1 - v^2)) for v <= 2^-9 (Lemma 2).
_TAIL = 2.3e-20
#: Scale of a subnormal argument (2^64, exact), and the mask of the 52 fraction bits.
_SUBNORMAL_SCALE = 18446744073709551616.0
_FRACTION_MASK = (1 << 52) - 1


# -- Lemma 1: neighbours and the four operations ---------------------------------------


@intrinsic
def _bits(typingctx, x):
    """The IEEE bit pattern of a float64, as an int64 (a bit cast, no conversion)."""

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(64))

    return types.int64(types.float64), codegen


@intrinsic
def _float(typingctx, n):
    """The float64 of an IEEE bit pattern (inverse of :func:`_bits`)."""

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())

    return types.float64(types.int64), codegen


@njit(cache=True)
def up(x: float) -> float:
    """succ(x): the smallest float > x (x finite; +inf and NaN are returned unchanged)."""
    if x > 0.0:
        if x == np.inf:
            return x
        return _float(_bits(x) + 1)
    if x < 0.0:
        return _float(_bits(x) - 1)
    if x == 0.0:
        return 5e-324
    return x


@njit(cache=True)
def down(x: float) -> float:
    """pred(x): the largest float < x (x finite; -inf and NaN are returned unchanged)."""
    if x > 0.0:
        return _float(_bits(x) - 1)
    if x < 0.0:
        if x == -np.inf:
            return x
        return _float(_bits(x) + 1)
    if x == 0.0:
        return -5e-324
    return x


# An operation with an exact 0 operand (a sum with 0, a product with 0) is exact and is
# not widened: exact zeros stay zeros (an observation of probability 0 stays absent).


@njit(cache=True)
def add_dn(a: float, b: float) -> float:
    """A float <= a + b (Lemma 1; exact when a or b is 0)."""
    if a == 0.0 or b == 0.0:
        return a + b
    return down(a + b)


@njit(cache=True)
def add_up(a: float, b: float) -> float:
    """A float >= a + b (Lemma 1; exact when a or b is 0)."""
    if a == 0.0 or b == 0.0:
        return a + b
    return up(a + b)


@njit(cache=True)
def sub_dn(a: float, b: float) -> float:
    """A float <= a - b (Lemma 1; exact when a or b is 0)."""
    if a == 0.0 or b == 0.0:
        return a - b
    return down(a - b)


@njit(cache=True)
def sub_up(a: float, b: float) -> float:
    """A float >= a - b (Lemma 1; exact when a or b is 0)."""
    if a == 0.0 or b == 0.0:
        return a - b
    return up(a - b)


@njit(cache=True)
def mul_dn(a: float, b: float) -> float:
    """A float <= a * b (Lemma 1; exact 0 when a or b is 0)."""
    if a == 0.0 or b == 0.0:
        return 0.0
    return down(a * b)


@njit(cache=True)
def mul_up(a: float, b: float) -> float:
    """A float >= a * b (Lemma 1; exact 0 when a or b is 0)."""
    if a == 0.0 or b == 0.0:
        return 0.0
    return up(a * b)


@njit(cache=True)
def div_dn(a: float, b: float) -> float:
    """A float <= a / b, b != 0 (Lemma 1)."""
    return down(a / b)


@njit(cache=True)
def div_up(a: float, b: float) -> float:
    """A float >= a / b, b != 0 (Lemma 1)."""
    return up(a / b)


# -- Lemma 2: ln ----------------------------------------------------------------------


@njit(cache=True)
def _atanh_series(v: float, upward: bool) -> float:
    """v (1 + v^2 / 3 + v^4 / 5) for 0 <= v <= 2^-9, rounded down or up (Lemma 2)."""
    if upward:
        w = mul_up(v, v)
        return mul_up(v, add_up(1.0, mul_up(w, add_up(_THIRD[1], mul_up(w, _FIFTH[1])))))
    w = mul_dn(v, v)
    return max(mul_dn(v, add_dn(1.0, mul_dn(w, add_dn(_THIRD[0], mul_dn(w, _FIFTH[0]))))), 0.0)


@njit(cache=True)
def log_bounds(x: float) -> tuple[float, float]:
    """(lo, hi) with lo <= ln x <= hi for a float x > 0 (Lemma 2); (-inf, -inf) at x = 0."""
    if x == 0.0:
        return -np.inf, -np.inf
    shift = 0
    if x < 2.2250738585072014e-308:  # subnormal: scale by 2^64 (exact)
        x *= _SUBNORMAL_SCALE
        shift = 64
    bits = _bits(x)
    e = ((bits >> 52) & 0x7FF) - 1023 - shift
    k = (bits >> (52 - TABLE_BITS)) & ((1 << TABLE_BITS) - 1)
    m = _float((bits & _FRACTION_MASK) | (1023 << 52))  # x = m 2^e, m in [1, 2)
    c = _CENTRES[k]
    num = m - c  # exact (Sterbenz: c / 2 <= m <= 2 c)
    a = abs(num)
    s_lo = _atanh_series(div_dn(a, add_up(m, c)), False)
    s_hi = add_up(_atanh_series(div_up(a, add_dn(m, c)), True), _TAIL)
    if num >= 0.0:  # ln(m / c) = 2 atanh(num / (m + c)); doubling is exact
        lm_lo = add_dn(_LOG_CENTRES[k, 0], 2.0 * s_lo)
        lm_hi = add_up(_LOG_CENTRES[k, 1], 2.0 * s_hi)
    else:
        lm_lo = sub_dn(_LOG_CENTRES[k, 0], 2.0 * s_hi)
        lm_hi = sub_up(_LOG_CENTRES[k, 1], 2.0 * s_lo)
    if e == 0:
        return lm_lo, lm_hi
    fe = float(e)  # |e| <= 1138: exact
    if e > 0:
        el_lo, el_hi = mul_dn(fe, LN2[0]), mul_up(fe, LN2[1])
    else:
        el_lo, el_hi = mul_dn(fe, LN2[1]), mul_up(fe, LN2[0])
    return add_dn(el_lo, lm_lo), add_up(el_hi, lm_hi)


# -- Lemma 3: entropy, and the affine mixes of probabilities --------------------------


#: 1/e rounded up: the maximum of -x ln x (Lemma 3).
_INV_E_UP = 0.36787944117144245


@njit(cache=True)
def neg_xlogx_bounds(a: float, b: float) -> tuple[float, float]:
    """(l, u) with l <= -x ln x <= u for every x in [a, b] within [0, 1] (Lemma 3), nats."""
    a, b = max(a, 0.0), min(b, 1.0)
    if a <= 0.0:
        if b <= 0.0:
            return 0.0, 0.0
        if b >= _INV_E_UP:
            return 0.0, _INV_E_UP
        lo, _ = log_bounds(b)  # -x ln x is increasing on [0, 1/e]: bounded by -b ln b
        return 0.0, mul_up(b, -lo)
    lo, hi = log_bounds(a)
    f_lo, f_hi = mul_dn(a, max(-hi, 0.0)), mul_up(a, max(-lo, 0.0))
    if b > a:
        spread = mul_up(add_up(1.0, max(-lo, 0.0)), sub_up(b, a))  # D (b - a)
        f_lo, f_hi = sub_dn(f_lo, spread), add_up(f_hi, spread)
    return max(f_lo, 0.0), min(f_hi, _INV_E_UP)


@njit(cache=True)
def entropy_bounds(lo: float, hi: float) -> tuple[float, float]:
    """(l, u) with l <= h(p) <= u for every p in [lo, hi] within [0, 1] (Lemma 3), nats."""
    lo, hi = max(lo, 0.0), min(hi, 1.0)
    f1_lo, f1_hi = neg_xlogx_bounds(lo, hi)
    f0_lo, f0_hi = neg_xlogx_bounds(sub_dn(1.0, hi), sub_up(1.0, lo))
    return max(add_dn(f0_lo, f1_lo), 0.0), min(add_up(f0_hi, f1_hi), LN2[1])


@njit(cache=True)
def _mix_point(p: float, a: float, b: float, upward: bool) -> float:
    """A bound on (1 - p) a + p b at a float p in [0, 1], a, b >= 0: down or up."""
    if upward:
        return add_up(mul_up(sub_up(1.0, p), a), mul_up(p, b))
    return add_dn(mul_dn(max(sub_dn(1.0, p), 0.0), a), mul_dn(p, b))


@njit(cache=True)
def mix_bounds(
    p_lo: float, p_hi: float, a_lo: float, a_hi: float, b_lo: float, b_hi: float
) -> tuple[float, float]:
    """Enclosure of (1 - p) a + p b over p in [p_lo, p_hi] within [0, 1] and a, b >= 0.

    The mix is increasing in a and b and affine in p, so its extremes over the box are
    at p = p_lo or p_hi with a, b at their matching ends.  Used for the rest chains, the
    sensed chain, p(z' | a, b) and the noise term of eq. (2).
    """
    p_lo, p_hi = max(p_lo, 0.0), min(p_hi, 1.0)
    lo = min(_mix_point(p_lo, a_lo, b_lo, False), _mix_point(p_hi, a_lo, b_lo, False))
    hi = max(_mix_point(p_lo, a_hi, b_hi, True), _mix_point(p_hi, a_hi, b_hi, True))
    return max(lo, 0.0), hi
