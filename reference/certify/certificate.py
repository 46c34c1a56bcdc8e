"""Certificates of one decision: enclosures of V*(b0) and every Q*(b0, a), the certified
optimal set, and the verdicts of the RTBSS root bounds.

How a certificate is made (:func:`certify`):

1. The float interval kernels (module ``kernels``) enclose V*_T(b0) and every root
   Q*_T(b0, a); each enclosure must be at most :data:`MAX_WIDTH` = 1e-12 nats wide,
   else it is recomputed with arb balls (module ``balls``) at 128 bits.
2. The optimal set.  An action a is *certifiably suboptimal* when its upper end is
   below the largest lower end; the others are *candidates*, and the exact optimum
   is among them.  One candidate: it is the certified optimal action.  Several: their
   Q* are recomputed with arb balls at each precision of :data:`BALL_PRECISIONS`
   (certified separations only, in arb's exact endpoint comparisons).  Candidates
   that no precision separates go to the exact mode (module ``exact_mode``), which
   decides them: ``ties_resolved_exactly`` lists them, and the exact optimal set may
   hold several actions (an exact tie, reported as a tie).  The exact mode is the exact
   factored mode (module ``exact_mode``; a 6 x 6 grid at T = 4 is within it).  When it
   cannot solve the instance the candidates are reported ``undecided``, with the
   reason (``undecided_reason``), the certificate is not ``complete``, and
   ``optimal_actions`` lists the candidates: a set certified to hold every optimal
   action, never empty, not certified to be all optimal.  Nothing is guessed.
3. Bounds (optional).  The enclosure of each RTBSS root bound U(b0) (module
   ``bounds``) against V*'s, in this order: ``below`` (upper end of U below the lower
   end of V*: a certified violation) or ``above`` (certified U > V*) by the enclosures;
   ``equal`` by construction (T = 1 for every bound, where U(b0, a) = R(b0, a) = Q*_1;
   ``pk`` at T = 2, where U_1 at a child in cell a is the greedy value over A(a), which
   is V*_1); for ``pu`` and ``pk``, the enclosure of U(b0) - V*(b0) with the steps the
   greedy and the optimal policy share cancelled exactly (``bounds.root_difference``):
   ``above``/``below`` when it excludes 0, ``equal`` when it is exactly [0, 0]
   (identical policy trees); ``valid`` when U >= V* is a theorem (the Lagrangian
   bounds always, reference/whittle.py; ``pu`` at T = 2, whose U_1 = max over every cell
   >= V*_1); else the exact mode decides (``below``/``above``/``equal``) or the verdict is
   ``undecided``.

Tests: tests/test_certify.py.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from fractions import Fraction

from mabsense.core import check_horizon
from mabsense.reference.certify.exact_mode import (
    BOUND_NAMES,
    ExactModeUnavailable,
    ExactRoot,
    exact_root,
    exact_root_bound,
)
from mabsense.reference.certify.model import IntervalModel, interval_model
from mabsense.reference.certify.rounding import arb_bounds
from mabsense.reference.domains import Monitoring
from mabsense.reference.exact import InfoNumber, compare

__all__ = [
    "BALL_PRECISIONS",
    "MAX_WIDTH",
    "VERDICTS",
    "BoundVerdict",
    "Certificate",
    "Enclosure",
    "certify",
    "check_bounds_apply",
    "warm_up",
]

#: The widest enclosure a certificate reports, nats.
MAX_WIDTH = 1e-12
#: Precisions (bits) of the arb refinement of overlapping candidates.
BALL_PRECISIONS = (128, 256)
#: Bound verdicts (module docstring).
VERDICTS = ("below", "above", "equal", "valid", "undecided")


@dataclass(frozen=True)
class Enclosure:
    """A rigorous enclosure lo <= value <= hi with float ends (nats)."""

    lo: float
    hi: float

    def __post_init__(self) -> None:
        if not self.lo <= self.hi:
            raise ValueError(f"enclosure: lo = {self.lo!r} > hi = {self.hi!r}")

    @property
    def width(self) -> float:
        """hi - lo (a float view)."""
        return self.hi - self.lo

    def contains(self, value: InfoNumber | Fraction) -> bool:
        """Whether the exact ``value`` lies in [lo, hi] (certified comparisons)."""
        return compare(value, Fraction(self.lo)) >= 0 and compare(value, Fraction(self.hi)) <= 0

    def to_json(self) -> dict[str, float]:
        """{"lo": lo, "hi": hi}: the floats print exactly (repr round-trips)."""
        return {"lo": self.lo, "hi": self.hi}

    @classmethod
    def from_json(cls, data: dict) -> Enclosure:
        """The inverse of :meth:`to_json`."""
        return cls(float(data["lo"]), float(data["hi"]))

    @classmethod
    def of(cls, pair: Iterable[float]) -> Enclosure:
        """From a (lo, hi) pair of floats."""
        lo, hi = (float(v) for v in pair)
        return cls(lo, hi)


@dataclass(frozen=True)
class BoundVerdict:
    """A root bound's enclosure and its certified position relative to V* (VERDICTS)."""

    name: str
    value: Enclosure
    verdict: str
    how: str
    uncertified_choices: int = 0

    def to_json(self) -> dict:
        """JSON view."""
        return {
            **self.value.to_json(),
            "verdict": self.verdict,
            "how": self.how,
            "uncertified_choices": self.uncertified_choices,
        }

    @classmethod
    def from_json(cls, name: str, data: dict) -> BoundVerdict:
        """The inverse of :meth:`to_json`."""
        return cls(
            name,
            Enclosure.from_json(data),
            data["verdict"],
            data["how"],
            int(data.get("uncertified_choices", 0)),
        )


@dataclass(frozen=True)
class Certificate:
    """The certified answer at b0 = (x0, prior) for T decisions (module docstring).

    Attributes:
        horizon: T.
        x0: the start cell.
        v_star: enclosure of V*_T(b0).
        q_values: {a: enclosure of Q*_T(b0, a)} for a in A(x0).
        optimal_actions: the certified optimal set (several actions: an exact tie);
            when ``complete`` is False, the candidates (every optimal action is among
            them); never empty.
        ties_resolved_exactly: the candidates the exact mode decided (enclosures
            could not separate them at any precision tried).
        undecided: candidates no enclosure and no exact mode could decide (then
            ``complete`` is False).
        method: ``interval`` (float kernels) or ``arb-<bits>`` (the last precision used).
        bounds: {name: BoundVerdict} of the root bounds asked for.
        seconds: wall time.
        undecided_reason: why the exact mode could not decide ``undecided`` ("" when
            complete).
    """

    horizon: int
    x0: int
    v_star: Enclosure
    q_values: dict[int, Enclosure]
    optimal_actions: tuple[int, ...]
    ties_resolved_exactly: tuple[int, ...] = ()
    undecided: tuple[int, ...] = ()
    method: str = "interval"
    bounds: dict[str, BoundVerdict] = field(default_factory=dict)
    seconds: float = 0.0
    undecided_reason: str = ""

    @property
    def complete(self) -> bool:
        """Whether the optimal set is certified (nothing undecided)."""
        return not self.undecided

    @property
    def width(self) -> float:
        """The widest enclosure of V* and the Q* (nats)."""
        return max([self.v_star.width, *(e.width for e in self.q_values.values())])

    def to_json(self) -> dict:
        """The JSON object of ``mabsense certify --json`` (module ``cli``)."""
        out = {
            "horizon": self.horizon,
            "x0": self.x0,
            "V_star": self.v_star.to_json(),
            "q_values": {str(a): e.to_json() for a, e in self.q_values.items()},
            "optimal_actions": list(self.optimal_actions),
            "ties_resolved_exactly": list(self.ties_resolved_exactly),
            "undecided": list(self.undecided),
            "undecided_reason": self.undecided_reason,
            "complete": self.complete,
            "method": self.method,
            "seconds": self.seconds,
        }
        if self.bounds:
            out["bounds"] = {n: b.to_json() for n, b in self.bounds.items()}
        return out

    @classmethod
    def from_json(cls, data: dict) -> Certificate:
        """The inverse of :meth:`to_json`."""
        return cls(
            horizon=int(data["horizon"]),
            x0=int(data["x0"]),
            v_star=Enclosure.from_json(data["V_star"]),
            q_values={int(a): Enclosure.from_json(e) for a, e in data["q_values"].items()},
            optimal_actions=tuple(data["optimal_actions"]),
            ties_resolved_exactly=tuple(data["ties_resolved_exactly"]),
            undecided=tuple(data["undecided"]),
            method=data["method"],
            bounds={n: BoundVerdict.from_json(n, b) for n, b in data.get("bounds", {}).items()},
            seconds=float(data["seconds"]),
            undecided_reason=str(data.get("undecided_reason", "")),
        )


def _candidates(q: dict[int, Enclosure]) -> tuple[int, ...]:
    """Actions whose upper end reaches the best lower end (the exact optimum is among them)."""
    best = max(e.lo for e in q.values())
    return tuple(a for a, e in q.items() if e.hi >= best)


def _ball_refine(
    spec: Monitoring, horizon: int, actions: tuple[int, ...], precision: int
) -> tuple[tuple[int, ...], dict[int, Enclosure]]:
    """Recompute Q* of ``actions`` with arb at ``precision``; the remaining candidates
    (decided in arb's endpoint comparisons) and the float enclosures (outward)."""
    from mabsense.reference.certify.balls import ball_q_values

    balls = ball_q_values(spec, horizon, precision, actions)
    best = None
    for ball in balls.values():
        low = ball.lower()
        if best is None or low > best:
            best = low
    remaining = tuple(a for a, ball in balls.items() if not ball.upper() < best)
    return remaining, {a: Enclosure.of(arb_bounds(ball)) for a, ball in balls.items()}


def _interval_root(spec: Monitoring, horizon: int, model: IntervalModel | None):
    """The float enclosures of V* and the root Q* (module ``kernels`` for binary cells,
    ``cells`` for n-state cells or a |Z|-ary sensor)."""
    if spec.is_binary:
        from mabsense.reference.certify.kernels import exhaustive_root
    else:
        from mabsense.reference.certify.cells import exhaustive_root

    if model is None or model.spec is not spec:
        model = interval_model(spec, horizon)
    else:
        model = model.with_horizon(horizon)
    v, q, _ = exhaustive_root(model.kernel, model.kernel.prior, spec.x0)
    actions = spec.actions(spec.x0)
    return model, Enclosure.of(v), {a: Enclosure.of(q[j]) for j, a in enumerate(actions)}


def _bound_verdict(
    spec: Monitoring,
    horizon: int,
    model: IntervalModel,
    name: str,
    v_star: Enclosure,
    q: dict[int, Enclosure],
    optimal: tuple[int, ...],
    exact_v: Callable[[], InfoNumber | None],
    exact_bound: Callable[[Monitoring, int, str], InfoNumber],
) -> BoundVerdict:
    """The verdict of one root bound (module docstring, step 3)."""
    from mabsense.reference.certify.bounds import root_bound, root_difference

    found = root_bound(model, name)
    value = Enclosure.of(found.value)

    def verdict(kind: str, how: str) -> BoundVerdict:
        return BoundVerdict(name, value, kind, how, found.uncertified_choices)

    if value.hi < v_star.lo:
        return verdict("below", "enclosures")
    if value.lo > v_star.hi:
        return verdict("above", "enclosures")
    if horizon == 1 or (name == "pk" and horizon == 2):
        return verdict("equal", "construction")
    if name in ("pu", "pk") and len(optimal) == 1:
        pairs = {a: (e.lo, e.hi) for a, e in q.items()}
        lo, hi = root_difference(model, name, optimal[0], pairs)
        if lo > 0.0:
            return verdict("above", "difference")
        if hi < 0.0:
            return verdict("below", "difference")
        if lo == 0.0 and hi == 0.0:
            return verdict("equal", "identical policy trees")
    if name.startswith("whittle") or horizon == 2:
        return verdict("valid", "theorem")
    v = exact_v()
    if v is None:
        return verdict("undecided", "no exact mode")
    try:
        bound = exact_bound(spec, horizon, name)
    except ExactModeUnavailable:
        return verdict("undecided", "no exact mode")
    if not value.contains(bound):
        raise ArithmeticError(f"{name}: the exact root bound {bound} lies outside {value}")
    c = compare(bound, v)
    return verdict("below" if c < 0 else "above" if c > 0 else "equal", "exact")


def check_bounds_apply(spec: Monitoring) -> None:
    """Refuse (a ``ProblemError`` naming the field) the root bounds of a problem that is
    not binary: their interval kernels (modules ``kernels``, ``arms``, ``bounds``) take
    one number per cell; V* and Q* are certified for any cells (module ``cells``)."""
    spec.require_binary(
        "the certified RTBSS root bounds (--bounds)",
        "certify V* and Q* without --bounds, or use mabsense exact --lagrangian",
    )


def certify(
    spec: Monitoring,
    horizon: int,
    bounds: Iterable[str] = (),
    *,
    exact: Callable[[Monitoring, int], ExactRoot] = exact_root,
    exact_bound: Callable[[Monitoring, int, str], InfoNumber] = exact_root_bound,
    max_width: float = MAX_WIDTH,
    model: IntervalModel | None = None,
) -> Certificate:
    """Certify the decision at b0 = (spec.x0, spec.prior) for ``horizon`` decisions.

    See the module docstring.  ``exact`` and ``exact_bound`` are the exact mode (module
    ``exact_mode``; tests pass stand-ins).  ``model`` may be an interval model of
    ``spec`` built for at least ``horizon`` decisions, to reuse it.  Raises ValueError
    for a bad horizon or bound name, ArithmeticError if an exact value ever fell outside
    its enclosure.
    """
    start = time.perf_counter()
    horizon = check_horizon(horizon)
    bounds = tuple(bounds)
    for name in bounds:
        if name not in BOUND_NAMES:
            raise ValueError(f"bound: expected one of {list(BOUND_NAMES)}, got {name!r}")
    if bounds:
        check_bounds_apply(spec)
    model, v_star, q = _interval_root(spec, horizon, model)
    method = "interval"
    if max(v_star.width, *(e.width for e in q.values())) > max_width:
        _, q = _ball_refine(spec, horizon, tuple(q), BALL_PRECISIONS[0])
        v_star = Enclosure(max(e.lo for e in q.values()), max(e.hi for e in q.values()))
        method = f"arb-{BALL_PRECISIONS[0]}"
    candidates = _candidates(q)
    for precision in BALL_PRECISIONS:
        if len(candidates) < 2:
            break
        candidates, refined = _ball_refine(spec, horizon, candidates, precision)
        q = {**q, **refined}
        v_star = Enclosure(max(e.lo for e in q.values()), max(e.hi for e in q.values()))
        method = f"arb-{precision}"
    exact_cache: list = []
    reasons: list[str] = []

    def exact_value() -> InfoNumber | None:
        if not exact_cache:
            try:
                found = exact(spec, horizon)
            except ExactModeUnavailable as error:
                found = None
                reasons.append(str(error))
            if found is not None:
                for a, value in found.q_values.items():
                    if not q[a].contains(value):
                        raise ArithmeticError(f"Q*(b0, {a}) = {value} lies outside {q[a]}")
            exact_cache.append(found)
        return None if exact_cache[0] is None else exact_cache[0].value

    optimal, resolved, undecided = candidates, (), ()
    if len(candidates) > 1:
        if exact_value() is None:
            undecided = candidates
        else:
            optimal, resolved = exact_cache[0].optimal_actions, candidates
            if not set(optimal) <= set(candidates):
                raise ArithmeticError(f"exact optimal set {optimal} is not within {candidates}")
    verdicts = {
        name: _bound_verdict(
            spec, horizon, model, name, v_star, q, tuple(optimal), exact_value, exact_bound
        )
        for name in bounds
    }
    return Certificate(
        horizon=horizon,
        x0=spec.x0,
        v_star=v_star,
        q_values=q,
        optimal_actions=tuple(optimal),
        ties_resolved_exactly=tuple(resolved),
        undecided=tuple(undecided),
        method=method,
        bounds=verdicts,
        seconds=time.perf_counter() - start,
        undecided_reason=reasons[0] if undecided else "",
    )


def warm_up(general: bool = False) -> float:
    """Compile (or load from numba's cache) the certification kernels; returns seconds.

    Certifies a two-cell Case 2 problem at T = 3 with every bound, so a later
    certification times the certification alone; with ``general``, also a two-cell
    problem with three-state cells and a three-level sensor (module ``cells``).
    """
    from mabsense.reference.domains import grid_graph

    start = time.perf_counter()
    tiny = Monitoring.from_graph(
        grid_graph(2, 1),
        x0=0,
        prior=[Fraction(3, 10), Fraction(3, 5)],
        sensed=[(Fraction(1, 10), Fraction(9, 10)), (Fraction(1, 5), Fraction(4, 5))],
        unsensed="same",
        grid=(2, 1),
    )
    certify(tiny, 3, BOUND_NAMES)
    if general:
        third, tenth, most = Fraction(1, 3), Fraction(1, 10), Fraction(4, 5)
        like = [[most, tenth, tenth], [tenth, most, tenth], [tenth, tenth, most]]
        cells = Monitoring.general(
            grid_graph(2, 1),
            x0=0,
            prior=[[Fraction(1, 2), Fraction(1, 4), Fraction(1, 4)], [third, third, third]],
            sensed=[[most, tenth, tenth], [0, 1 - tenth, tenth], [0, 0, 1]],
            likelihood=like,
            unsensed="same",
            grid=(2, 1),
        )
        certify(cells, 3)
    return time.perf_counter() - start
