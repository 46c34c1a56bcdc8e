"""Means with 95% intervals over episodes, and paired differences against a baseline.

The interval of a mean over n episodes is Student's t interval,
mean +- t_{0.975, n-1} s / sqrt(n) with s the sample standard deviation; the
quantile is found by bisection on the t distribution's CDF,
F(t) = 1 - I_{n/(n + t^2)}(n/2, 1/2) / 2 (mpmath's regularized incomplete beta),
checked against tabulated quantiles in tests/test_simulate_report.py.

Paired differences.  Episode e of every planner shares its truth, sensor errors
and initial state (common random numbers, fast/simulate/loop.py), so the
difference of a planner and the baseline is taken episode by episode,
d_e = X_e(planner) - X_e(baseline), and its mean gets the t interval of the
d_e: far narrower than the difference of two independent means when the
episodes' own spread dominates.  A planner gathers *measurably more* than the
baseline when the paired 95% interval of the discounted-reward difference lies
entirely above 0, measurably less when entirely below, and otherwise the
difference is not measurable with these episodes.
"""

from __future__ import annotations

import math
import statistics
from collections import defaultdict
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from mabsense.fast.search.registry import planner_entry

__all__ = [
    "METRICS",
    "Interval",
    "by_planner",
    "display_name",
    "mean_interval",
    "paired",
    "summary",
    "t_quantile",
    "verdict",
]


@lru_cache(maxsize=256)
def t_quantile(df: int, level: float = 0.95) -> float:
    """The two-sided ``level`` quantile t_{(1 + level)/2, df} of Student's t (df >= 1)."""
    import mpmath

    if df < 1:
        raise ValueError(f"df: expected an integer >= 1, got {df}")
    target = mpmath.mpf(1 + level) / 2
    ctx = mpmath.mp.clone()
    ctx.dps = 30

    def cdf(t: mpmath.mpf) -> mpmath.mpf:
        return 1 - ctx.betainc(ctx.mpf(df) / 2, 0.5, 0, df / (df + t * t), regularized=True) / 2

    lo, hi = ctx.mpf(0), ctx.mpf(1)
    while cdf(hi) < target:
        hi *= 2
    for _ in range(200):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if cdf(mid) < target else (lo, mid)
        if hi - lo < ctx.mpf(10) ** -20:
            break
    return float((lo + hi) / 2)


@dataclass(frozen=True)
class Interval:
    """A mean over n values and its 95% t interval [low, high] (None when n = 1)."""

    mean: float
    low: float | None
    high: float | None
    n: int

    def as_dict(self) -> dict:
        """{"mean", "low", "high", "n"} for JSON."""
        return {"mean": self.mean, "low": self.low, "high": self.high, "n": self.n}

    def text(self, digits: int = 4) -> str:
        """'mean [low, high]' (or 'mean' when n = 1)."""
        if self.low is None or self.high is None:
            return f"{self.mean:.{digits}f}"
        return f"{self.mean:.{digits}f} [{self.low:.{digits}f}, {self.high:.{digits}f}]"


def mean_interval(values: Iterable[float], level: float = 0.95) -> Interval:
    """The mean of ``values`` and its ``level`` t interval (module docstring)."""
    xs = [float(v) for v in values]
    if not xs:
        raise ValueError("values: need at least one value")
    mean = statistics.fmean(xs)
    if len(xs) == 1:
        return Interval(mean, None, None, 1)
    half = t_quantile(len(xs) - 1, level) * statistics.stdev(xs) / math.sqrt(len(xs))
    return Interval(mean, mean - half, mean + half, len(xs))


def band(rows: np.ndarray, level: float = 0.95) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Column means of ``rows`` (episodes x steps) and their t interval (for the figures)."""
    rows = np.asarray(rows, dtype=np.float64)
    mean = rows.mean(axis=0)
    n = rows.shape[0]
    if n < 2:
        return mean, mean, mean
    half = t_quantile(n - 1, level) * rows.std(axis=0, ddof=1) / math.sqrt(n)
    return mean, mean - half, mean + half


def _seconds_per_step(rec: dict) -> float:
    return statistics.fmean(s["seconds"] for s in rec["steps"])


#: The per-episode figures summarised: name -> function of a record.
METRICS: dict[str, Callable[[dict], float]] = {
    "discounted_reward": lambda r: r["discounted_reward"],
    "total_reward": lambda r: r["total_reward"],
    "final_entropy": lambda r: r["final_entropy"],
    "seconds_per_step": _seconds_per_step,
}


def display_name(rec: dict) -> str:
    """'label T=h' for a look-ahead planner, the bare label for a planner that ignores the
    horizon (its registry entry's ``lookahead``: pi_G and the random policy)."""
    if not _looks_ahead(rec["planner"]):
        return rec["planner"]
    return f"{rec['planner']} T={rec['horizon']}"


def _looks_ahead(label: str) -> bool:
    """Whether the planner of a label uses the horizon (an unknown planner: yes)."""
    try:
        return planner_entry(label.split("-")[0]).lookahead
    except ValueError:
        return True


def by_planner(records: Iterable[dict]) -> dict[str, list[dict]]:
    """Records grouped by display name, each group in episode order (insertion order kept)."""
    out: dict[str, list[dict]] = defaultdict(list)
    for r in records:
        out[display_name(r)].append(r)
    return {name: sorted(rs, key=lambda r: r["instance"]) for name, rs in out.items()}


def summary(records: Iterable[dict]) -> dict[str, dict]:
    """Per planner: episodes, horizon, and the mean and 95% interval of every metric."""
    out = {}
    for name, rs in by_planner(records).items():
        entry: dict = {
            "planner": rs[0]["planner"],
            "horizon": rs[0]["horizon"],
            "episodes": len(rs),
        }
        for metric, f in METRICS.items():
            entry[metric] = mean_interval(f(r) for r in rs).as_dict()
        out[name] = entry
    return out


def paired(
    records: Sequence[dict], baseline: str, metric: str = "discounted_reward"
) -> dict[str, Interval]:
    """Per planner other than ``baseline`` (a display name): the mean paired difference
    planner - baseline of ``metric`` over the episodes both ran, with its t interval."""
    groups = by_planner(records)
    if baseline not in groups:
        raise ValueError(f"baseline: {baseline!r} is not among the planners {sorted(groups)}")
    f = METRICS[metric]
    base = {r["instance"]: f(r) for r in groups[baseline]}
    out = {}
    for name, rs in groups.items():
        if name == baseline:
            continue
        diffs = [f(r) - base[r["instance"]] for r in rs if r["instance"] in base]
        if diffs:
            out[name] = mean_interval(diffs)
    return out


def verdict(difference: Interval, more: str = "more", less: str = "less") -> str:
    """'measurably more' / 'measurably less' / 'not measurable' (module docstring)."""
    if difference.low is not None and difference.low > 0:
        return f"measurably {more}"
    if difference.high is not None and difference.high < 0:
        return f"measurably {less}"
    return "no measurable difference"
