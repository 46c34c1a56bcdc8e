"""Ball arithmetic (python-flint's arb): enclosures of Q*(b0, a) at any precision.

The same recursion as the float kernels (module ``kernels``), evaluated with arb balls
at ``precision`` bits: arb's operations and its ``log`` are rigorous (every ball
contains the exact result of the exact operation on any points of the input balls),
so the ball of Q*(b0, a) contains the exact value, and its radius shrinks like
2^-precision.  It is the proof-grade check of the float kernels
(tests/test_certify.py::test_float_kernel_agrees_with_arb) and the refinement used
where two float enclosures overlap (module ``certificate``).

Inputs are the exact Fractions of the problem (arb(n) / d), so no float enters.
:class:`CellsBallSearch` is the same search for n-state cells and a |Z|-ary sensor (a
distribution per cell; the recursion and its memo are shared, only the per-cell steps
differ); :func:`ball_q_values` picks the search that fits the problem.
Repeated factored beliefs are memoised: the belief at depth d in cell x is a function
of the sensing history of each touched cell (the depths and observations of its
sensings), so (x, d, those histories) keys a value exactly.  In Case 1 (r = identity)
the depths do not matter and are dropped from the key, so transposed histories
(sense i then j, or j then i, ending in the same cell) share one node.
"""

from __future__ import annotations

from collections.abc import Iterable
from fractions import Fraction

from mabsense.core import check_horizon
from mabsense.reference.certify.model import rest_powers, sense_powers
from mabsense.reference.domains import Monitoring, chain_kernel

__all__ = ["BallSearch", "CellsBallSearch", "ball_q_values", "ball_search"]


class BallSearch:
    """Exhaustive search of eq. (3) with arb balls at ``precision`` bits on one problem.

    One instance serves one (problem, horizon, precision); :meth:`q_value` may be
    called for several root actions and shares the memo between them.
    """

    def __init__(self, spec: Monitoring, horizon: int, precision: int) -> None:
        from flint import arb, ctx

        self.spec = spec
        self.horizon = check_horizon(horizon)
        self.precision = precision
        self._ctx = ctx
        old = ctx.prec
        ctx.prec = precision
        try:
            ball = lambda q: arb(Fraction(q).numerator) / Fraction(q).denominator  # noqa: E731
            self._arb = arb
            self.prior = [ball(p) for p in spec.prior]
            self.sensed = [tuple(ball(v) for v in spec.sensed[i]) for i in range(spec.cells)]
            self.rest = [
                [tuple(ball(v) for v in pair) for pair in rest_powers(spec.rest_chain(i), horizon)]
                for i in range(spec.cells)
            ]
            self.like = [
                [ball(1 - spec.q_minus), ball(spec.q_plus)],
                [ball(spec.q_minus), ball(1 - spec.q_plus)],
            ]
            self.noise = [self._entropy(ball(spec.q_minus)), self._entropy(ball(spec.q_plus))]
            self.gamma = ball(spec.gamma)
        finally:
            ctx.prec = old
        self.stationary = all(
            chain_kernel(spec.rest_chain(i)) == ((1, 0), (0, 1)) for i in range(spec.cells)
        )
        self._memo: dict = {}
        self.nodes = 0

    # -- one cell ----------------------------------------------------------------
    def _entropy(self, x: object) -> object:
        zero = self._arb(0)
        terms = [x, 1 - x]
        total = zero
        for t in terms:
            if t.is_zero():
                continue
            total -= t * t.log()
        return total

    @staticmethod
    def _xlogx(x: object) -> object:
        return x * x.log() if not x.is_zero() else x

    def _marginal(self, c: int, p: object, age: int) -> object:
        r0, r1 = self.rest[c][age]
        return (1 - p) * r0 + p * r1

    def _sense(self, c: int, q: object) -> tuple[object, object, list]:
        """(s, R, [(eta_z, posterior_z)]) of sensing cell c whose marginal is q."""
        w01, w11 = self.sensed[c]
        s = (1 - q) * w01 + q * w11
        branches = []
        entropy = self._arb(0)
        for z in (0, 1):
            l0, l1 = self.like[z]
            eta = (1 - s) * l0 + s * l1
            if eta.is_zero():
                continue
            entropy -= self._xlogx(eta)
            branches.append((z, eta, s * l1 / eta))
        noise = (1 - s) * self.noise[0] + s * self.noise[1]
        return s, entropy - noise, branches

    # -- the recursion -------------------------------------------------------------
    def _state_key(self, x: int, d: int, cells: dict) -> tuple:
        if self.stationary:
            hist = tuple(sorted((c, tuple(z for _, z in h)) for c, (_, _, h) in cells.items()))
            return (x, d, hist)
        return (x, d, tuple(sorted((c, h) for c, (_, _, h) in cells.items())))

    def _q(self, x: int, a: int, d: int, cells: dict) -> object:
        """Q*_h(b, a) at the belief given by ``cells`` (touched cell -> (p, t, history))."""
        self.nodes += 1
        if a in cells:
            p, t, history = cells[a]
            q = self._marginal(a, p, d - t)
        else:
            p, history = self.prior[a], ()
            q = self._marginal(a, p, d)
        _, reward, branches = self._sense(a, q)
        h = self.horizon - d
        if h == 1:
            return reward
        future = self._arb(0)
        for z, eta, post in branches:
            child = dict(cells)
            child[a] = (post, d + 1, (*history, (d, z)))
            future += eta * self._value(a, d + 1, child)
        return reward + self.gamma * future

    def _value(self, x: int, d: int, cells: dict) -> object:
        key = self._state_key(x, d, cells)
        found = self._memo.get(key)
        if found is None:
            qs = [self._q(x, a, d, cells) for a in self.spec.actions(x)]
            found = qs[0]
            for q in qs[1:]:
                found = found.max(q)  # arb's max: a ball containing max(x, y)
            self._memo[key] = found
        return found

    def _greedy(self, d: int, h: int, cells: dict, actions: tuple[int, ...]) -> object:
        """V^{pi_G}_h of the relaxation with the fixed action set ``actions`` (arb)."""
        if h == 0:
            return self._arb(0)
        key = ("greedy", actions, h, *self._state_key(-1, d, cells))
        found = self._memo.get(key)
        if found is not None:
            return found
        options = []
        for c in actions:
            if c in cells:
                p, t, history = cells[c]
                q = self._marginal(c, p, d - t)
            else:
                p, history = self.prior[c], ()
                q = self._marginal(c, p, d)
            _, reward, branches = self._sense(c, q)
            options.append((c, reward, branches, history))
        best = max(range(len(options)), key=lambda i: float(options[i][1].mid()))
        top = options[best][1]
        for i, option in enumerate(options):
            if i != best and not option[1].upper() < top.lower():
                raise ArithmeticError(
                    f"greedy choice between cells {options[best][0]} and {option[0]} is not "
                    f"separated at {self.precision} bits"
                )
        c, reward, branches, history = options[best]
        future = self._arb(0)
        for z, eta, post in branches:
            child = dict(cells)
            child[c] = (post, d + 1, (*history, (d, z)))
            future += eta * self._greedy(d + 1, h - 1, child, actions)
        found = reward + self.gamma * future
        self._memo[key] = found
        return found

    def relaxed_greedy_value(self, radius: int | None) -> object:
        """The arb ball of V^{pi_G}_T(b0) of P_u (radius None) or of the relaxation whose
        action set is the cells within graph distance ``radius`` of x0 (P_k, k = radius - 1).

        Every greedy choice must be separated at this precision (ArithmeticError if not).
        """
        import networkx as nx

        x0 = self.spec.x0
        if radius is None:
            actions = tuple(range(self.spec.cells))
        else:
            near = nx.single_source_shortest_path_length(self.spec.graph, x0, cutoff=radius)
            actions = tuple(sorted(near))
        old = self._ctx.prec
        self._ctx.prec = self.precision
        try:
            return self._greedy(0, self.horizon, {}, actions)
        finally:
            self._ctx.prec = old

    def value(self) -> object:
        """The arb ball of V*_T(b0)."""
        old = self._ctx.prec
        self._ctx.prec = self.precision
        try:
            return self._value(self.spec.x0, 0, {})
        finally:
            self._ctx.prec = old

    def q_value(self, action: int) -> object:
        """The arb ball of Q*_T(b0, action)."""
        if action not in self.spec.actions(self.spec.x0):
            raise ValueError(
                f"action {action!r} is not in A(x0) = {self.spec.actions(self.spec.x0)}"
            )
        old = self._ctx.prec
        self._ctx.prec = self.precision
        try:
            return self._q(self.spec.x0, action, 0, {})
        finally:
            self._ctx.prec = old


class CellsBallSearch(BallSearch):
    """:class:`BallSearch` for n-state cells and a |Z|-ary sensor (any ``Monitoring``).

    A cell's marginal is a list of balls; sensing a marginal q set k steps ago gives the
    predictive s = q (r^k w) (the exact product ``model.sense_powers``), then
    eta_z = sum_j s_j p(z | j), R = sum_z -eta_z ln eta_z - sum_j s_j H(Z' | j) (eq. 2)
    and the posterior s_j p(z | j) / eta_z (eq. 1), all in arb.
    """

    def __init__(self, spec: Monitoring, horizon: int, precision: int) -> None:
        from flint import arb, ctx

        self.spec = spec
        self.horizon = check_horizon(horizon)
        self.precision = precision
        self._ctx = ctx
        self._arb = arb
        old = ctx.prec
        ctx.prec = precision
        try:
            ball = lambda q: arb(Fraction(q).numerator) / Fraction(q).denominator  # noqa: E731
            cells = [spec.cell(i) for i in range(spec.cells)]
            self.prior = [[ball(v) for v in c.prior] for c in cells]
            self.powers = [
                [
                    [[ball(v) for v in row] for row in k]
                    for k in sense_powers(c.rest, c.sensed, horizon)
                ]
                for c in cells
            ]
            self.like = [[[ball(v) for v in row] for row in c.likelihood] for c in cells]
            self.noise = [[self._row_entropy(row) for row in like] for like in self.like]
            self.gamma = ball(spec.gamma)
        finally:
            ctx.prec = old
        self.stationary = all(
            all(row[j] == (y == j) for y, row in enumerate(c.rest) for j in range(len(row)))
            for c in cells
        )
        self._memo = {}
        self.nodes = 0

    def _row_entropy(self, row: list) -> object:
        total = self._arb(0)
        for v in row:
            if not v.is_zero():
                total -= v * v.log()
        return total

    def _marginal(self, c: int, p: object, age: int) -> object:
        return (p, age)  # the rest is folded into the sensing (r^age w)

    def _sense(self, c: int, q: object) -> tuple[object, object, list]:
        """(s, R, [(z, eta_z, posterior_z)]) of sensing cell c whose marginal, set
        ``age`` steps ago, is ``p`` (q = (p, age))."""
        p, age = q
        k = self.powers[c][age]
        zero = self._arb(0)
        n = len(p)
        s = [sum((p[y] * k[y][j] for y in range(n)), zero) for j in range(n)]
        like = self.like[c]
        branches = []
        entropy = zero
        for z in range(len(like[0])):
            joint = [s[j] * like[j][z] for j in range(n)]
            eta = sum(joint, zero)
            if eta.is_zero():
                continue
            entropy -= self._xlogx(eta)
            branches.append((z, eta, [v / eta for v in joint]))
        noise = sum((s[j] * self.noise[c][j] for j in range(n)), zero)
        return s, entropy - noise, branches


def ball_search(spec: Monitoring, horizon: int, precision: int) -> BallSearch:
    """The arb search that fits ``spec``: :class:`BallSearch` for binary cells, else
    :class:`CellsBallSearch`."""
    kind = BallSearch if spec.is_binary else CellsBallSearch
    return kind(spec, horizon, precision)


def ball_q_values(
    spec: Monitoring, horizon: int, precision: int, actions: Iterable[int] | None = None
) -> dict[int, object]:
    """{a: arb ball of Q*_T(b0, a)} for the given root actions (default A(x0))."""
    search = ball_search(spec, horizon, precision)
    chosen = spec.actions(spec.x0) if actions is None else tuple(actions)
    return {a: search.q_value(a) for a in chosen}
