"""Exact numbers: rationals read without float, and information numbers.

An *information number* is an exact real of the form

    q_0 + sum_b c_b * ln b        (q_0 and every c_b rational)

over a *coprime basis*: the integers b > 1 are pairwise coprime and none is a
perfect power.  Entropies and mutual informations of rational distributions
(eq. 2 of the paper) live in this set: ln(n/d) = ln n - ln d, and n and d are
written over the basis.

The basis (:class:`CoprimeBasis`: the process's :data:`BASIS`, or a fresh one
for a block of work, :func:`fresh_basis`, so that a long-running process does
not keep every integer it ever met).  Every
integer n that enters (through :func:`ln` or the constructor) is split into its
part over the primes below :data:`SMALL_PRIME_BOUND` (found by one gcd with their
product, then trial division of that gcd) and a cofactor m with no such prime
factor.  No factoring beyond that: m is refined against the large elements
already in the basis by gcds only.  If m shares a factor with elements e_1,
..., e_r, the set {e_1, ..., e_r, m} is replaced by its gcd-free refinement
(repeatedly replace a pair x, y with g = gcd(x, y) > 1 by x/g, g, y/g; the
product xy drops to xy/g, so this ends, and what is left is pairwise coprime
and generates every number it started from), each piece that is a perfect
power r^k is replaced by r, and each e_i that was split is *retired*: it is
recorded with its expression over the new elements, and every number that
still uses it is rewritten on its next use (the value does not change).  So
small integers are still written over primes (ln(9/4) = 2 ln 3 - 2 ln 2), and a
large non-smooth numerator costs a few gcds instead of a factorisation
(sympy.factorint stalls on such numbers; tests/test_exact_basis.py
``test_large_non_smooth_numbers_are_not_factored``).  The small primes and the
large elements together are pairwise coprime (a large element has no small
prime factor), and they are the only keys of a number written over the basis.

A number remembers the basis and refinement it was written over; used under
another basis it is rewritten over that one (its integers are decomposed again),
so numbers from different blocks mix freely and exactly.

Why this is enough (the proof the canonical form and the signs rest on).
(a) Independence: if b_1, ..., b_n > 1 are pairwise coprime, then ln b_1, ...,
    ln b_n are linearly independent over Q.  Suppose sum c_i ln b_i = 0 with
    rational c_i; multiply by a common denominator to make them integers.  Then
    prod_{c_i > 0} b_i^{c_i} = prod_{c_j < 0} b_j^{-c_j}.  The two sides are
    products over disjoint sets of pairwise coprime integers, so they are
    coprime; being equal, both are 1; as every b_i > 1, no c_i is positive and
    none is negative: all are 0.
(b) Canonical form: by (a) a number has exactly one coefficient vector over a
    given basis, so once two numbers are written over the current basis
    (stale elements rewritten), they are equal iff their rational parts and
    coefficients are equal.  The rational part alone is also unique: if
    q_0 + L = q_0' + L' with log parts L, L', then q_0 - q_0' = L' - L, and a
    log part that is rational is 0 by (c).
(c) Non-zero log parts are non-zero numbers: let x = q_0 + sum c_i ln b_i with
    some c_i != 0, and N a common denominator of the c_i.  If x = 0 then
    e^{-N q_0} = prod b_i^{N c_i}, a rational number.  For q_0 != 0 that
    contradicts Lindemann's theorem (e^a is transcendental for algebraic
    a != 0); for q_0 = 0 the product is 1, which (a) forbids.  So x != 0, an
    enclosure of x at precision P has width -> 0 as P grows, and evaluating it
    at 64, 128, 256, ... bits until the interval excludes 0 terminates:
    certified signs.  Exact zero is read off the coefficients (b).
(d) Hash: equal values must hash equal even when one was written before a
    basis refinement and one after (or over another basis).  The hash
    therefore uses invariants of the value only.  Write L for the log part.
    Let D be the least positive integer with D * L = ln r for a rational r;
    D is the lcm of the denominators of the c_b, because every basis element
    is a product of primes whose exponents have gcd 1 (no perfect powers), so
    D * c_b * (exponent of p in b) is an integer for every p exactly when
    D * c_b is.  Then r = u/v in lowest terms, with u (v) the product of
    b^{D c_b} over the positive (negative) c_b, coprime because the b are.
    The hash is that of (q_0, D, u mod 2^61 - 1, v mod 2^61 - 1), computed with
    modular powers; a rational InfoNumber hashes like its Fraction.
Checked by tests/test_exact.py (``test_sign_*``, ``test_hash_*``) and
tests/test_exact_basis.py (``test_hash_is_invariant_under_refinement``,
``test_coprime_basis_stays_gcd_free``, ``test_near_tie_*``).

Enclosures.  Every number carries an integer bracket [lo, hi] * 2^-BRACKET_BITS
containing it, propagated through the arithmetic with floor and ceiling
divisions (outward rounding in integers, no float anywhere).  A comparison
whose brackets are disjoint is decided at once; otherwise the exact difference
is evaluated from its coefficients in mpmath interval arithmetic at doubling
precision.  The bracket only ever decides a sign it certifies.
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
    "BASIS",
    "CoprimeBasis",
    "ExactValueError",
    "InfoNumber",
    "as_fraction",
    "compare",
    "current_basis",
    "entropy",
    "fresh_basis",
    "linear_combination",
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
#: Brackets are integers in units of 2^-BRACKET_BITS.
BRACKET_BITS = 64
#: Primes below this are split off every integer by trial division.
SMALL_PRIME_BOUND = 1 << 12
#: Large basis elements are kept in buckets of this size, each with its product,
#: so that the elements sharing a factor with a new integer are found by few gcds.
BUCKET = 64
#: The prime modulus of the hash of a log part (module docstring, (d)).
HASH_MODULUS = (1 << 61) - 1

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


# -- the coprime basis ----------------------------------------------------------

Exponents = tuple[tuple[int, int], ...]


# sympy may compute with python-flint integers (its ground types when flint is
# installed); every integer taken from sympy is made a Python int (Fraction and the
# basis need them; tests/test_certify.py::test_exact_numbers_under_flint_ground_types).
@lru_cache(maxsize=1)
def _small_exponents() -> tuple[int, ...]:
    return tuple(int(p) for p in sympy.primerange(2, 1 << 12))


def _prime_exponents() -> Iterator[int]:
    """2, 3, 5, 7, ... (a table, then sympy.nextprime)."""
    yield from _small_exponents()
    k = _small_exponents()[-1]
    while True:
        k = int(sympy.nextprime(k))
        yield k


def _power_root(n: int, least: int = 2) -> tuple[int, int]:
    """(r, k) with n = r^k and r not a perfect power (n > 1, every root of n >= least).

    Tries prime exponents k with least^k <= n (a large cofactor has no prime factor
    below SMALL_PRIME_BOUND, so its roots are at least that).
    """
    root, power = n, 1
    step = least.bit_length() - 1
    for k in _prime_exponents():
        if k * step > root.bit_length():
            break
        while True:
            if k == 2:
                r = math.isqrt(root)
                exact = r * r == root
            else:
                r, exact = sympy.integer_nthroot(root, k)
                r, exact = int(r), bool(exact)
            if not exact:
                break
            root, power = r, power * k
    return root, power


def _refine(numbers: list[int]) -> list[int]:
    """A gcd-free basis of ``numbers`` (integers > 1 without a prime factor below
    SMALL_PRIME_BOUND): pairwise coprime, no perfect powers.

    Every input is a product of powers of the result (module docstring).
    """
    base: list[int] = []
    todo = list(numbers)
    while todo:
        x = todo.pop()
        if x == 1:
            continue
        for i, b in enumerate(base):
            g = math.gcd(x, b)
            if g > 1:
                del base[i]
                todo.extend((g, b // g, x // g))
                break
        else:
            base.append(x)
    return sorted({_power_root(b, SMALL_PRIME_BOUND)[0] for b in base})


def _express(n: int, base: Iterable[int]) -> Exponents:
    """The exponents of n over a coprime ``base`` that generates it."""
    out = []
    for b in base:
        k = 0
        while n % b == 0:
            n //= b
            k += 1
        if k:
            out.append((b, k))
    if n != 1:
        raise ArithmeticError("internal error: the coprime basis does not generate an integer")
    return tuple(out)


class CoprimeBasis:
    """A process-wide gcd-free basis of every integer written so far (module docstring).

    Elements are the primes below SMALL_PRIME_BOUND and pairwise coprime
    larger integers with no such prime factor and no perfect powers.  An element
    split by a later integer is retired with its expression over the new ones;
    ``epoch`` counts the refinements that retired something.
    """

    def __init__(self) -> None:
        self.small_primes: tuple[int, ...] = tuple(
            int(p) for p in sympy.primerange(2, SMALL_PRIME_BOUND)
        )
        self._primorial = math.prod(self.small_primes)
        self._buckets: list[list[int]] = []
        self._products: list[int] = []
        self._bucket_of: dict[int, int] = {}
        self.retired: dict[int, Exponents] = {}
        self.epoch = 0
        self._cache: dict[int, Exponents] = {}

    @property
    def large_elements(self) -> tuple[int, ...]:
        """The current large elements (sorted)."""
        return tuple(sorted(self._bucket_of))

    def decompose(self, n: int) -> dict[int, int]:
        """Exponents of the positive integer n over the current basis ({} for 1)."""
        if n < 1:
            raise ValueError(f"only positive integers have a decomposition, got {n}")
        out: dict[int, int] = {}
        g = math.gcd(n, self._primorial)
        if g > 1:
            for p in self.small_primes:
                if g % p == 0:
                    g //= p
                    k = 0
                    while n % p == 0:
                        n //= p
                        k += 1
                    out[p] = k
                    if g == 1:
                        break
        if n > 1:
            for e, k in self._large(n):
                out[e] = out.get(e, 0) + k
        return out

    def expand(self, element: int) -> Exponents:
        """The current expression of an element or a retired element."""
        parts = self.retired.get(element)
        if parts is None:
            return ((element, 1),)
        out: dict[int, int] = {}
        for e, k in parts:
            for f, j in self.expand(e):
                out[f] = out.get(f, 0) + k * j
        resolved = tuple(out.items())
        self.retired[element] = resolved  # path compression
        return resolved

    def _current(self, exponents: Exponents) -> Exponents:
        if not any(e in self.retired for e, _ in exponents):
            return exponents
        out: dict[int, int] = {}
        for e, k in exponents:
            for f, j in self.expand(e):
                out[f] = out.get(f, 0) + k * j
        return tuple(out.items())

    def _large(self, m: int) -> Exponents:
        """Exponents of m > 1 (no small prime factor) over the large elements."""
        if m in self._bucket_of:
            return ((m, 1),)
        cached = self._cache.get(m)
        if cached is not None:
            current = self._current(cached)
            if current is not cached:
                self._cache[m] = current
            return current
        hits = self._sharing(m)
        if not hits:
            root, power = _power_root(m, SMALL_PRIME_BOUND)
            self._add(root)
            out: Exponents = ((root, power),)
        else:
            base = _refine([*hits, m])
            fresh = set(base)
            retired = False
            for e in hits:
                if e not in fresh:
                    self._remove(e)
                    self.retired[e] = _express(e, base)
                    retired = True
            for f in base:
                if f not in self._bucket_of:
                    self._add(f)
            if retired:
                self.epoch += 1
            out = _express(m, base)
        self._cache[m] = out
        return out

    def _sharing(self, m: int) -> list[int]:
        hits = []
        for bucket, product in zip(self._buckets, self._products, strict=True):
            if math.gcd(m, product) > 1:
                hits += [e for e in bucket if math.gcd(m, e) > 1]
        return hits

    def _add(self, e: int) -> None:
        if not self._buckets or len(self._buckets[-1]) >= BUCKET:
            self._buckets.append([])
            self._products.append(1)
        self._buckets[-1].append(e)
        self._products[-1] *= e
        self._bucket_of[e] = len(self._buckets) - 1

    def _remove(self, e: int) -> None:
        i = self._bucket_of.pop(e)
        self._buckets[i].remove(e)
        self._products[i] = math.prod(self._buckets[i])


#: The basis of this process.  Numbers from another process (pickles) are
#: rewritten over it when they are loaded (``InfoNumber.__reduce__``).
BASIS = CoprimeBasis()
#: The stack of active bases; the last one is current (:func:`fresh_basis`).
_ACTIVE: list[CoprimeBasis] = [BASIS]


def current_basis() -> CoprimeBasis:
    """The basis new numbers are written over (:data:`BASIS` outside :func:`fresh_basis`)."""
    return _ACTIVE[-1]


@contextmanager
def fresh_basis() -> Iterator[CoprimeBasis]:
    """Write the numbers of a block over a new, empty basis (restored afterwards).

    The values computed are the same; a number of the block used after it is
    rewritten over the basis then current.  The factored solver's ``solve`` and
    ``bounds`` run in one, so that the integers of one solve are not scanned by
    the next.
    """
    basis = CoprimeBasis()
    _ACTIVE.append(basis)
    try:
        yield basis
    finally:
        _ACTIVE.remove(basis)


def _exact(value: object) -> Fraction:
    if isinstance(value, Fraction):
        return value
    if isinstance(value, int) and not isinstance(value, bool):
        return Fraction(value)
    raise TypeError(f"expected an exact rational, got {type(value).__name__}")


# -- integer brackets -----------------------------------------------------------


def _floor_scaled(q: Fraction) -> int:
    return (q.numerator << BRACKET_BITS) // q.denominator


def _ceil_scaled(q: Fraction) -> int:
    return -((-q.numerator << BRACKET_BITS) // q.denominator)


def _scale(lo: int, hi: int, k: Fraction) -> tuple[int, int]:
    """The bracket of k * x from the bracket [lo, hi] of x (outward rounding)."""
    u, v = k.numerator, k.denominator
    if u >= 0:
        return (lo * u) // v, -((-hi * u) // v)
    return (hi * u) // v, -((-lo * u) // v)


def _mpf_scaled(value: tuple, ceiling: bool) -> int:
    """floor (or ceil) of an mpf tuple's exact value times 2^BRACKET_BITS."""
    sign_, man, exp, _ = value
    if sign_:
        man = -man
    shift = exp + BRACKET_BITS
    if shift >= 0:
        return man << shift
    return -((-man) >> -shift) if ceiling else man >> -shift


@lru_cache(maxsize=1 << 16)
def _log_bracket(n: int) -> tuple[int, int]:
    """An integer bracket of ln n (n > 1 an integer)."""
    with _iv_precision(BRACKET_BITS + n.bit_length().bit_length() + 16):
        lo, hi = IV.log(IV.mpf(n))._mpi_
    return _mpf_scaled(lo, False), _mpf_scaled(hi, True)


# -- information numbers --------------------------------------------------------


class InfoNumber:
    """An exact real ``rational + sum_b logs[b] * ln b`` over the coprime basis.

    Immutable and hashable.  Arithmetic with other InfoNumbers and with
    rationals (Fraction, int) stays exact; multiplication is by rationals only.
    Floats are refused: they are a view (``float(x)``), never an operand.
    Ordering is certified (see the module docstring).

    ``logs`` keys must be pairwise coprime integers > 1 that are not perfect
    powers (primes, for instance); the number is stored over the current
    basis (:func:`current_basis`), which may split a key (6 becomes 2 and 3).
    The stored representation of a number may be refined later (a retired
    basis element is rewritten over its pieces); its value, ``rational``,
    equality and hash never change.
    """

    __slots__ = ("_basis", "_epoch", "_hash", "_hi", "_lo", "_logs", "_rational")

    _rational: Fraction
    _logs: dict[int, Fraction]

    def __init__(self, rational: Rational = 0, logs: Mapping[int, Rational] | None = None) -> None:
        keys = []
        for b in logs or {}:
            if not isinstance(b, int) or isinstance(b, bool) or b < 2:
                raise ValueError(f"log coefficient key {b!r} is not an integer > 1")
            if _power_root(b)[1] > 1:
                raise ValueError(f"log coefficient key {b} is a perfect power; write its root")
            for other in keys:
                if math.gcd(b, other) > 1:
                    raise ValueError(f"log coefficient keys {other} and {b} are not coprime")
            keys.append(b)
        basis = _ACTIVE[-1]
        items: dict[int, Fraction] = {}
        for b, c in (logs or {}).items():
            c = _exact(c)
            if c:
                for e, k in basis.decompose(b).items():
                    items[e] = items.get(e, 0) + c * k
        self._rational = _exact(rational)
        self._logs = {e: c for e, c in items.items() if c}
        self._basis = basis
        self._epoch = basis.epoch
        self._hash: int | None = None
        self._lo: int | None = None
        self._hi: int | None = None

    @classmethod
    def _make(
        cls,
        rational: Fraction,
        logs: dict[int, Fraction],
        bracket: tuple[int, int] | None = None,
        like: InfoNumber | None = None,
    ) -> InfoNumber:
        """Internal constructor: ``logs`` has keys of the current basis (or of ``like``'s
        basis and refinement) and non-zero values."""
        self = object.__new__(cls)
        self._rational = rational
        self._logs = logs
        if like is None:
            self._basis = _ACTIVE[-1]
            self._epoch = self._basis.epoch
        else:
            self._basis, self._epoch = like._basis, like._epoch
        self._hash = None
        self._lo, self._hi = bracket if bracket is not None else (None, None)
        return self

    def __reduce__(self) -> tuple:
        # Another process has another basis: rebuild over it from plain integers.
        return (_from_logs, (self._rational, tuple(self._current().items())))

    def _current(self) -> dict[int, Fraction]:
        """The coefficients over the current basis (retired keys rewritten)."""
        basis = _ACTIVE[-1]
        if self._basis is basis:
            if self._epoch == basis.epoch:
                return self._logs
            retired = basis.retired
            if any(b in retired for b in self._logs):
                out: dict[int, Fraction] = {}
                for b, c in self._logs.items():
                    for e, k in basis.expand(b):
                        out[e] = out.get(e, 0) + c * k
                self._logs = {e: c for e, c in out.items() if c}
        else:  # written over another basis: decompose its integers over this one
            out = {}
            for b, c in self._logs.items():
                for e, k in basis.decompose(b).items():
                    out[e] = out.get(e, 0) + c * k
            self._logs = {e: c for e, c in out.items() if c}
            self._basis = basis
        self._epoch = basis.epoch
        return self._logs

    # -- views ---------------------------------------------------------------
    @property
    def rational(self) -> Fraction:
        """The rational part q_0."""
        return self._rational

    @property
    def logs(self) -> dict[int, Fraction]:
        """The coefficients c_b of ln b over the current basis (non-zero entries only).

        Over primes for integers whose prime factors are all below
        SMALL_PRIME_BOUND (ln(9/4) gives {2: -2, 3: 2}).
        """
        return dict(sorted(self._current().items()))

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
            for b, c in self._logs.items():
                total += _iv_rational(c) * _iv_log(b, precision)
            return total

    def bracket(self) -> tuple[int, int]:
        """Integers (lo, hi) with lo <= value * 2^BRACKET_BITS <= hi (a certified enclosure)."""
        if self._lo is None:
            lo = _floor_scaled(self._rational)
            hi = _ceil_scaled(self._rational)
            for b, c in self._logs.items():
                blo, bhi = _scale(*_log_bracket(b), c)
                lo, hi = lo + blo, hi + bhi
            self._lo, self._hi = lo, hi
        return self._lo, self._hi

    @property
    def box(self) -> mpmath.ctx_iv.ivmpf:
        """An mpmath ``iv`` interval containing the value (from :meth:`bracket`)."""
        lo, hi = self.bracket()
        bits = max(lo.bit_length(), hi.bit_length(), START_PRECISION) + 8
        with MP.workprec(bits), _iv_precision(bits):
            return IV.mpf(
                [MP.ldexp(MP.mpf(lo), -BRACKET_BITS), MP.ldexp(MP.mpf(hi), -BRACKET_BITS)]
            )

    def __float__(self) -> float:
        """The nearest float (a display view; never used to decide anything)."""
        with MP.workprec(80):
            total = MP.mpf(self._rational.numerator) / self._rational.denominator
            for b, c in self._logs.items():
                total += MP.mpf(c.numerator) / c.denominator * MP.log(b)
            return float(total)

    def bits(self) -> float:
        """The value in bits (float view): value / ln 2."""
        return float(self) / math.log(2)

    def __repr__(self) -> str:
        logs = ", ".join(
            f"{b}: Fraction({c.numerator}, {c.denominator})" for b, c in self.logs.items()
        )
        r = self._rational
        return f"InfoNumber(Fraction({r.numerator}, {r.denominator}), {{{logs}}})"

    def __str__(self) -> str:
        terms = []
        if self._rational or not self._logs:
            terms.append(str(self._rational))
        for b, c in self.logs.items():
            if c == 1:
                terms.append(f"ln {b}")
            elif c == -1:
                terms.append(f"-ln {b}")
            else:
                terms.append(f"{c}*ln {b}")
        return " + ".join(terms).replace("+ -", "- ")

    # -- arithmetic ------------------------------------------------------------
    @staticmethod
    def _coerce(other: object) -> InfoNumber | None:
        if isinstance(other, InfoNumber):
            return other
        if isinstance(other, Fraction) or (isinstance(other, int) and not isinstance(other, bool)):
            q = Fraction(other)
            return InfoNumber._make(q, {}, (_floor_scaled(q), _ceil_scaled(q)))
        return None

    def __add__(self, other: object) -> InfoNumber:
        o = self._coerce(other)
        if o is None:
            return NotImplemented
        mine, theirs = self._current(), o._current()
        if not theirs:
            logs = mine
        elif not mine:
            logs = theirs
        else:
            if len(mine) < len(theirs):
                mine, theirs = theirs, mine
            logs = dict(mine)
            for b, c in theirs.items():
                s = logs.get(b, 0) + c
                if s:
                    logs[b] = s
                else:
                    del logs[b]
        bracket = None
        if self._lo is not None and o._lo is not None:
            bracket = (self._lo + o._lo, self._hi + o._hi)
        return InfoNumber._make(self._rational + o._rational, logs, bracket)

    __radd__ = __add__

    def __neg__(self) -> InfoNumber:
        bracket = None if self._lo is None else (-self._hi, -self._lo)
        logs = {b: -c for b, c in self._logs.items()}
        return InfoNumber._make(-self._rational, logs, bracket, self)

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
        bracket = None if self._lo is None else _scale(self._lo, self._hi, k)
        logs = {b: c * k for b, c in self._logs.items()}
        return InfoNumber._make(self._rational * k, logs, bracket, self)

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
        return self._rational == o._rational and self._current() == o._current()

    def __hash__(self) -> int:
        # Equal values hash equal, before and after any basis refinement, and a
        # rational InfoNumber hashes like its Fraction (module docstring, (d);
        # tests/test_exact.py::test_hash_*).
        if self._hash is None:
            logs = self._current()
            if not logs:
                self._hash = hash(self._rational)
            else:
                d = math.lcm(*(c.denominator for c in logs.values()))
                num = den = 1
                for b, c in logs.items():
                    e = c.numerator * (d // c.denominator)
                    r = b % HASH_MODULUS
                    t = pow(r, abs(e) % (HASH_MODULUS - 1), HASH_MODULUS) if r else 0
                    if e > 0:
                        num = num * t % HASH_MODULUS
                    else:
                        den = den * t % HASH_MODULUS
                self._hash = hash((self._rational, d, num, den))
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

    @classmethod
    def parse(cls, text: str) -> InfoNumber:
        """The number ``str(x)`` printed: "q + c*ln b - ln b' ..." (any integers b > 1).

        The exact strings of ``mabsense exact --json`` read back exactly; raises
        ValueError naming the term that is not of that form.
        """
        if not isinstance(text, str) or not text.strip():
            raise ValueError(f"not an information number: {text!r}")
        rational = Fraction(0)
        logs: list[tuple[int, Fraction]] = []
        for term in text.strip().replace(" - ", " + -").split(" + "):
            coefficient, sep, base = term.partition("ln ")
            try:
                if not sep:
                    rational += Fraction(coefficient)
                    continue
                coefficient = coefficient.removesuffix("*")
                c = {"": Fraction(1), "-": Fraction(-1)}.get(coefficient)
                c = Fraction(coefficient) if c is None else c
                b = int(base)
            except (ValueError, ZeroDivisionError):
                raise ValueError(f"not an information number: term {term!r} of {text!r}") from None
            if b < 2:
                raise ValueError(f"not an information number: ln {b} in {text!r}")
            logs.append((b, c))
        return _from_logs(rational, tuple(logs))


def _from_logs(rational: Fraction, logs: tuple[tuple[int, Fraction], ...]) -> InfoNumber:
    """rational + sum c ln b for any integers b > 1 (pairwise coprime or not)."""
    basis = _ACTIVE[-1]
    items: dict[int, Fraction] = {}
    for b, c in logs:
        for e, k in basis.decompose(b).items():
            items[e] = items.get(e, 0) + c * k
    return InfoNumber._make(Fraction(rational), {e: c for e, c in items.items() if c})


ZERO = InfoNumber._make(Fraction(0), {}, (0, 0))


def linear_combination(
    terms: Iterable[tuple[Rational, InfoNumber]], constant: Rational = 0
) -> InfoNumber:
    """constant + sum_i c_i x_i exactly, in one pass (one dict, one bracket).

    The same number as the chain of ``+`` and ``*``, built without the
    intermediate numbers (the hot loop of value iteration): the coefficients
    are summed as integers over one common denominator and reduced once.
    """
    q = _exact(constant)
    rational = q
    lo, hi = _floor_scaled(q), _ceil_scaled(q)
    parts = []
    common = 1
    for c, x in terms:
        c = _exact(c)
        if not c:
            continue
        rational += x._rational * c
        logs = x._current()
        if logs:
            d = math.lcm(*(v.denominator for v in logs.values()))
            parts.append((c, logs, d))
            common = math.lcm(common, c.denominator * d)
        if lo is not None:
            if x._lo is None:
                lo = hi = None
            else:
                xlo, xhi = _scale(x._lo, x._hi, c)
                lo, hi = lo + xlo, hi + xhi
    sums: dict[int, int] = {}
    for c, logs, d in parts:
        scale = c.numerator * (common // (c.denominator * d))
        get = sums.get
        for b, v in logs.items():
            sums[b] = get(b, 0) + v.numerator * (d // v.denominator) * scale
    out = {b: Fraction(n, common) for b, n in sums.items() if n}
    return InfoNumber._make(rational, out, None if lo is None else (lo, hi))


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


@lru_cache(maxsize=1 << 16)
def _iv_log(b: int, precision: int) -> mpmath.ctx_iv.ivmpf:
    with _iv_precision(precision):
        return IV.log(b)


def ln(q: object) -> InfoNumber:
    """ln q of a positive rational, exactly, over the coprime basis."""
    q = _exact(q)
    if q <= 0:
        raise ValueError(f"ln of a non-positive number {q}")
    basis = _ACTIVE[-1]
    logs: dict[int, Fraction] = {}
    lo = hi = 0
    for b, k in basis.decompose(q.numerator).items():
        blo, bhi = _log_bracket(b)
        logs[b] = Fraction(k)
        lo, hi = lo + k * blo, hi + k * bhi
    for b, k in basis.decompose(q.denominator).items():
        blo, bhi = _log_bracket(b)
        logs[b] = Fraction(-k)
        lo, hi = lo - k * bhi, hi - k * blo
    return InfoNumber._make(Fraction(0), logs, (lo, hi))


def xlnx(q: Fraction) -> InfoNumber:
    """q * ln q with the convention 0 * ln 0 = 0 (entropy's summand)."""
    return ZERO if q == 0 else ln(q) * q


def entropy(distribution: Iterable[Fraction]) -> InfoNumber:
    """H(p) = -sum_i p_i ln p_i in nats, exactly (0 ln 0 = 0).

    Raises ValueError for a negative probability.
    """
    terms = []
    for p in distribution:
        if p < 0:
            raise ValueError(f"negative probability {p}")
        if p:
            terms.append((-p, ln(p)))
    return linear_combination(terms)


def sign(x: InfoNumber | Rational) -> int:
    """Certified sign of an exact number: -1, 0 or 1.

    Exact zero is read off the coefficients; otherwise the bracket decides when
    it excludes 0, else the value is enclosed in an mpmath ``iv`` interval at
    128, 256, ... bits until the interval excludes 0, which terminates (module
    docstring, (c)).
    """
    if not isinstance(x, InfoNumber):
        q = _exact(x)
        return (q > 0) - (q < 0)
    if not x._logs:
        return (x._rational > 0) - (x._rational < 0)
    lo, hi = x.bracket()
    if lo > 0:
        return 1
    if hi < 0:
        return -1
    precision = 2 * START_PRECISION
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

    ``a`` and ``b`` are InfoNumbers or rationals (Fraction, int); disjoint enclosures
    decide at once.  Raises TypeError for a float (floats are a view, never an operand).
    """
    a = InfoNumber._coerce(a) if not isinstance(a, InfoNumber) else a
    if a is None:
        raise TypeError("compare: expected exact numbers")
    o = InfoNumber._coerce(b)
    if o is None:
        raise TypeError(f"expected an exact rational, got {type(b).__name__}")
    alo, ahi = a.bracket()
    blo, bhi = o.bracket()
    if ahi < blo:
        return -1
    if alo > bhi:
        return 1
    return sign(a - o)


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
