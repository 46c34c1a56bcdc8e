"""Every stored counterexample, recomputed by a plain float recursion written here.

The stored counterexamples (proofs_check/counterexamples/) were found and are
re-verified exactly by reference/theory/counterexamples.py.  This test shares no
code with reference/ or fast/: it reads the JSON itself, builds the joint belief
over all 2^M target configurations, and runs eq. (3) in float64 for the original
problem, the universal relaxation P_u and the k-step relaxation P_k (k = T - 1 at
the root, a fixed action set), with greedy ties to the lowest cell.  Each recorded
violation must show the same sign with a margin far above float noise.
"""

from __future__ import annotations

import itertools
import json
import math
from fractions import Fraction
from pathlib import Path

import pytest

FOLDER = Path(__file__).resolve().parents[1] / "proofs_check" / "counterexamples"
FILES = sorted(FOLDER.glob("*.json"))
#: claim -> (minuend, subtrahend) of its gap (> 0: violated), as the files record them.
GAPS = {
    "greedy_optimal_u": ("V_u_star", "V_u_greedy"),
    "greedy_optimal_k": ("V_k_star", "V_k_greedy"),
    "valid_bound_u": ("V_star", "V_u_greedy"),
    "valid_bound_k": ("V_star", "V_k_greedy"),
}
#: Gaps must exceed this to count as a sign (float64 error here is ~1e-15).
MARGIN = 1e-9


def _num(text: object) -> float:
    return float(Fraction(str(text)))


def _per_cell(value: object, m: int) -> list[float]:
    return [_num(v) for v in value] if isinstance(value, list) else [_num(value)] * m


def _read(path: Path) -> dict:
    data = json.loads(path.read_text())
    if "grid" in data:
        w, h = data["grid"]
        m = w * h
        edges = [(i, i + 1) for i in range(m) if (i + 1) % w]
        edges += [(i, i + w) for i in range(m - w)]
    else:
        m = data["graph"]["nodes"]
        edges = [tuple(e) for e in data["graph"]["edges"]]
    moves = {x: {x} for x in range(m)}
    for i, j in edges:
        moves[i].add(j)
        moves[j].add(i)
    sensed = [
        (p01, p11)
        for p01, p11 in zip(
            _per_cell(data["sensed"]["p01"], m), _per_cell(data["sensed"]["p11"], m), strict=True
        )
    ]
    unsensed = data["unsensed"]
    if unsensed == "stationary":
        rest = [(0.0, 1.0)] * m
    elif unsensed == "same":
        rest = sensed
    else:
        rest = list(zip(_per_cell(unsensed["p01"], m), _per_cell(unsensed["p11"], m), strict=True))
    return {
        "m": m,
        "moves": {x: sorted(a) for x, a in moves.items()},
        "x0": data["x0"],
        "prior": _per_cell(data["prior"], m),
        "sensed": sensed,
        "rest": rest,
        "q": (_num(data["q_minus"]), _num(data["q_plus"])),
        "gamma": _num(data["gamma"]),
        "notes": data["notes"],
    }


def _h(ps: list[float]) -> float:
    return -sum(p * math.log(p) for p in ps if p > 0)


class Joint:
    """The joint belief recursion of one problem (eqs. 1-3), plain Python floats."""

    def __init__(self, spec: dict) -> None:
        self.spec = spec
        self.states = list(itertools.product((0, 1), repeat=spec["m"]))

    def prior(self) -> tuple[float, ...]:
        out = []
        for y in self.states:
            p = 1.0
            for yi, pi in zip(y, self.spec["prior"], strict=True):
                p *= pi if yi else 1 - pi
            out.append(p)
        return tuple(out)

    def predict(self, b: tuple[float, ...], a: int) -> list[float]:
        out = [0.0] * len(self.states)
        for y, p in zip(self.states, b, strict=True):
            if p == 0:
                continue
            for j, y2 in enumerate(self.states):
                t = p
                for i, (yi, yj) in enumerate(zip(y, y2, strict=True)):
                    p01, p11 = self.spec["sensed"][i] if i == a else self.spec["rest"][i]
                    one = p11 if yi else p01
                    t *= one if yj else 1 - one
                out[j] += t
        return out

    def step(self, b: tuple[float, ...], a: int) -> tuple[float, list[tuple[float, tuple]]]:
        """R(b, a) = H(Y') - E_z H(Y' | z) (eq. 2) and the (eta, posterior) pairs."""
        q_minus, q_plus = self.spec["q"]
        pred = self.predict(b, a)
        children, expected = [], 0.0
        for z in (0, 1):
            like = [
                (q_plus if z == 0 else 1 - q_plus) if y[a] else (1 - q_minus if z == 0 else q_minus)
                for y in self.states
            ]
            joint = [p * lk for p, lk in zip(pred, like, strict=True)]
            eta = sum(joint)
            if eta > 0:
                post = tuple(p / eta for p in joint)
                children.append((eta, post))
                expected += eta * _h(list(post))
        return _h(pred) - expected, children

    def value(self, b: tuple, x: int, t: int, actions, greedy: bool, memo: dict) -> float:
        """V_t at (x, b): optimal, or of pi_G; ``actions(x)`` is A(x) (or a relaxed set)."""
        if t == 0:
            return 0.0
        key = (b, x, t, greedy)
        if key not in memo:
            steps = {a: self.step(b, a) for a in actions(x)}
            if greedy:
                best = max(steps[a][0] for a in steps)
                chosen = [min(a for a in steps if steps[a][0] >= best - 1e-12)]
            else:
                chosen = list(steps)
            g = self.spec["gamma"]
            memo[key] = max(
                steps[a][0]
                + g
                * sum(
                    eta * self.value(c, a, t - 1, actions, greedy, memo) for eta, c in steps[a][1]
                )
                for a in chosen
            )
        return memo[key]


def _reach(moves: dict, x: int, k: int) -> set[int]:
    states = {x}
    for _ in range(k):
        states = {a for s in states for a in moves[s]}
    return states


def values(spec: dict, horizon: int) -> dict[str, float]:
    """The six values of eq. (6) and the greedy bounds at b_0, in float64."""
    joint, b0, x0, moves = Joint(spec), None, spec["x0"], spec["moves"]
    b0 = joint.prior()
    every = sorted(moves)
    k_set = sorted({a for i in _reach(moves, x0, horizon - 1) for a in moves[i]})
    original = lambda x: moves[x]  # noqa: E731
    universal = lambda x: every  # noqa: E731
    k_step = lambda x: k_set  # noqa: E731
    memo: dict = {}
    return {
        "V_star": joint.value(b0, x0, horizon, original, False, memo),
        "V_greedy": joint.value(b0, x0, horizon, original, True, memo),
        "V_u_star": joint.value(b0, -1, horizon, universal, False, {}),
        "V_u_greedy": joint.value(b0, -1, horizon, universal, True, {}),
        "V_k_star": joint.value(b0, -2, horizon, k_step, False, {}),
        "V_k_greedy": joint.value(b0, -2, horizon, k_step, True, {}),
    }


def test_there_are_counterexamples() -> None:
    assert len(FILES) >= 20


@pytest.mark.parametrize("path", FILES, ids=[p.name for p in FILES])
def test_counterexample_by_plain_float_recursion(path: Path) -> None:
    spec = _read(path)
    notes = spec["notes"]
    v = values(spec, notes["horizon"])
    assert v["V_greedy"] <= v["V_star"] + 1e-12 <= v["V_k_star"] + 2e-12 <= v["V_u_star"] + 3e-12
    assert notes["violated"], "a stored counterexample violates at least one claim"
    for claim in notes["violated"]:
        minuend, subtrahend = GAPS[claim]
        gap = v[minuend] - v[subtrahend]
        assert gap > MARGIN, (claim, gap)
    for claim in set(GAPS) - set(notes["violated"]):
        minuend, subtrahend = GAPS[claim]
        assert v[minuend] - v[subtrahend] < MARGIN, claim  # not violated: not claimed either
