"""reports/scaling.md: time and nodes per decision against the horizon, for every planner.

    mabsense reproduce --full     # writes reports/scaling.md (with the case reports)
    mabsense reproduce            # a small version: RESULTS/reports/scaling.md

On the 6 x 6, 10 x 10 and 20 x 20 grids of Section VI (one Case 1 instance each, q = 0.05,
gamma = 0.95) and ``beliefs`` random beliefs per grid (x uniform, P(Y_i = 1) ~ U[0, 1]),
every planner makes one decision per belief at each horizon T:

* exhaustive search, RTBSS with each bound (pu, pk: the paper's greedy bounds, not
  valid; whittle, whittle-k: valid), the anytime planner to gap 0 and to a relative gap
  of 1% (both with ``time_limit`` = the budget), the index policy (its value and
  certificate) and POMCP with a fixed number of simulations.

A planner is measured at T only while it fits: RTBSS and exhaustive search cannot be
interrupted, so one whose median time at the previous horizon times its last growth per
step (10 if unknown) exceeds the budget is not run at T or beyond ("predicted over
budget"); fast/search/whittle.py refuses arm trees above 4e6 nodes ("refused"); the
anytime planner stops at the budget, and is not run further once fewer than half its
decisions reached their gap.  Figures are medians over the beliefs of wall time per
decision (search and its per-decision set-up, no numba compilation: every planner is
warmed up first) and of belief nodes (fast/search/exhaustive.py convention; the anytime
tree's nodes; POMCP's tree nodes).  The growth rate per step is exp of the least-squares
slope of ln(median time) against T, over the horizons where the median is at least
0.1 ms (below that, set-up dominates).  A decision is *solved exactly* by exhaustive
search and RTBSS with a valid bound (by construction, tests/test_fast_whittle.py), and
by the anytime planner when it stopped at gap 0 (closed); the report states the largest
T at which every sampled decision was solved exactly within 1 s.

The measurements are results like the decisions: ``mabsense reproduce`` stores them in
its result store (kind ``scaling``, keyed by the :class:`ScalingPlan`; per decision its
seconds, belief nodes and how the anytime planner stopped) and measures again only
when that plan's measurements are missing, so a rerun whose results are all stored
compiles nothing, and ``mabsense report`` rewrites scaling.md from the store alone.
"""

from __future__ import annotations

import math
import os
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tabulate import tabulate

from mabsense.fast.experiments.bench.common import grid_problem, random_beliefs
from mabsense.fast.experiments.runs.plan import RTBSS_BOUNDS
from mabsense.fast.search.bound_registry import bound_named
from mabsense.fast.search.planners import (
    POMCP,
    RTBSS,
    Anytime,
    Decision,
    Exhaustive,
    Index,
    Planner,
    plan,
    warm_up,
)

__all__ = [
    "KIND",
    "PLANNERS",
    "ScalingPlan",
    "from_data",
    "measure",
    "measure_into",
    "stored_scaling",
    "to_data",
    "write_scaling_report",
    "write_stored_scaling",
]

#: The RTBSS bounds of the report: the experiments' (fast/experiments/runs/plan.py).
SCALED_BOUNDS = tuple(bound_named(name) for name in RTBSS_BOUNDS)
#: The kind of the measurements in a result store (module docstring).
KIND = "scaling"
#: The planners of the report, by name: settings for a per-decision budget (seconds).
PLANNERS: dict[str, Callable[[float], Planner]] = {
    "exhaustive": lambda budget: Exhaustive(),
    **{f"rtbss {b.name}": lambda budget, b=b: RTBSS(b.name) for b in SCALED_BOUNDS},
    "anytime gap 0": lambda budget: Anytime(time_limit=budget),
    "anytime 1%": lambda budget: Anytime(relative_gap=0.01, time_limit=budget),
    "index": lambda budget: Index(),
    "pomcp 1000": lambda budget: POMCP(1000),
}
#: Planners whose every answer is exact (V* and an optimal action): RTBSS with a valid bound.
EXACT = ("exhaustive", *(f"rtbss {b.name}" for b in SCALED_BOUNDS if b.valid))
#: The figures, relative to the report's folder.
TIME_FIGURE, NODES_FIGURE = "figures/scaling_time.png", "figures/scaling_nodes.png"
#: Growth per step assumed before two horizons were measured.
FIRST_GROWTH = 10.0
#: Shortest median time that enters the fitted growth rate (seconds).
FIT_FLOOR = 1e-4


@dataclass(frozen=True)
class ScalingPlan:
    """What the report measures (module docstring).

    Attributes:
        grids: grid sides, default (6, 10, 20).
        horizons: the horizons T, default 2..10.
        beliefs: random beliefs per grid, default 10.
        budget: seconds per decision (module docstring), default 1.0.
        seed: seed of the instances, beliefs and POMCP, default 2015.
    """

    grids: tuple[int, ...] = (6, 10, 20)
    horizons: tuple[int, ...] = tuple(range(2, 11))
    beliefs: int = 10
    budget: float = 1.0
    seed: int = 2015

    @classmethod
    def make(cls, full: bool, seed: int = 2015) -> ScalingPlan:
        """The --full plan, or the quick one (T = 2..5, 2 beliefs, 0.25 s budget)."""
        if full:
            return cls(seed=seed)
        return cls(horizons=tuple(range(2, 6)), beliefs=2, budget=0.25, seed=seed)

    def key(self) -> str:
        """The store key of this plan's measurements (its fields, as JSON)."""
        import json

        return json.dumps(
            {
                "grids": list(self.grids),
                "horizons": list(self.horizons),
                "beliefs": self.beliefs,
                "budget": self.budget,
                "seed": self.seed,
            },
            sort_keys=True,
        )


@dataclass
class Cell:
    """One (grid, planner, T): the decisions, or why there are none."""

    decisions: list[Decision]
    skipped: str = ""

    @property
    def seconds(self) -> float:
        return statistics.median(d.seconds for d in self.decisions)

    @property
    def nodes(self) -> float:
        return statistics.median(d.belief_nodes for d in self.decisions)


def _exact(name: str, d: Decision) -> bool:
    if name in EXACT:
        return True
    return name == "anytime gap 0" and d.stats.get("stopped") in ("closed", "gap")


def _reached(name: str, d: Decision) -> bool:
    """Whether an anytime decision reached its gap before the budget."""
    return d.stats.get("stopped") in ("closed", "gap")


def _warm(plan_: ScalingPlan) -> None:
    """Compile or load every kernel the report times, on the largest grid."""
    warm_up()
    problem = grid_problem(plan_.seed, "1", max(plan_.grids))
    b = random_beliefs(problem, 1, np.random.default_rng(0))[0]
    horizon = max(plan_.horizons)
    for settings in (Anytime(max_nodes=50), Index(lookahead=2)):
        plan(settings, problem, b, min(horizon, 8))  # the compact arm trees at 20 x 20


def measure(plan_: ScalingPlan) -> dict[int, dict[str, dict[int, Cell]]]:
    """{grid: {planner: {T: Cell}}} (module docstring)."""
    _warm(plan_)
    out: dict[int, dict[str, dict[int, Cell]]] = {}
    for size in plan_.grids:
        problem = grid_problem(plan_.seed, "1", size)
        points = random_beliefs(problem, plan_.beliefs, np.random.default_rng([plan_.seed, size]))
        out[size] = {name: {} for name in PLANNERS}
        for name, make in PLANNERS.items():
            cells = out[size][name]
            stop = ""
            for horizon in plan_.horizons:
                if stop:
                    cells[horizon] = Cell([], stop)
                    continue
                predicted = _predicted(cells, horizon)
                if name not in ("anytime gap 0", "anytime 1%") and predicted > plan_.budget:
                    stop = f"predicted over budget ({predicted:.2g} s)"
                    cells[horizon] = Cell([], stop)
                    continue
                try:
                    decisions = [
                        plan(
                            make(plan_.budget),
                            problem,
                            b,
                            horizon,
                            rng=np.random.default_rng([plan_.seed, size, horizon, i]),
                        )
                        for i, b in enumerate(points)
                    ]
                except ValueError as error:
                    stop = "refused: " + str(error).split(";")[0]
                    cells[horizon] = Cell([], stop)
                    continue
                cells[horizon] = Cell(decisions)
                if name.startswith("anytime") and 2 * sum(
                    _reached(name, d) for d in decisions
                ) < len(decisions):
                    stop = "gap not reached within the budget at a smaller T"
    return out


Results = dict[int, dict[str, dict[int, Cell]]]


def to_data(results: Results) -> dict:
    """The measurements as JSON data: per grid, planner and T, the skip reason and per
    decision [seconds, belief nodes, how the anytime planner stopped]."""
    return {
        str(size): {
            name: {
                str(t): {
                    "skipped": cell.skipped,
                    "decisions": [
                        [d.seconds, d.belief_nodes, d.stats.get("stopped")] for d in cell.decisions
                    ],
                }
                for t, cell in cells.items()
            }
            for name, cells in planners.items()
        }
        for size, planners in results.items()
    }


def from_data(data: dict) -> Results:
    """The measurements of :func:`to_data` (each decision as a :class:`Decision` with its
    seconds, belief nodes and ``stats["stopped"]``; nothing else is kept)."""

    def decision(seconds: float, nodes: int, stopped: str | None) -> Decision:
        stats = {} if stopped is None else {"stopped": stopped}
        return Decision(0, 0.0, {}, nodes, 0, seconds, stats=stats)

    return {
        int(size): {
            name: {
                int(t): Cell([decision(*d) for d in cell["decisions"]], cell["skipped"])
                for t, cell in cells.items()
            }
            for name, cells in planners.items()
        }
        for size, planners in data.items()
    }


def stored_scaling(store: object, plan_: ScalingPlan) -> dict | None:
    """The stored measurements of ``plan_`` in a result store (its item), or None."""
    return store.items(KIND).get(plan_.key())


def measure_into(store: object, plan_: ScalingPlan, revision: str | None = None) -> None:
    """Measure ``plan_`` and store the measurements (a result store open for writing),
    unless they are stored already (module docstring)."""
    if stored_scaling(store, plan_) is None:
        store.add_items(KIND, [(plan_.key(), _measurements(plan_, revision))])


def _measurements(plan_: ScalingPlan, revision: str | None) -> dict:
    """The stored item of a measurement: the results, the load at the start, the seconds
    it took and the code's revision."""
    from mabsense.core import git_revision

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    start = time.perf_counter()
    results = measure(plan_)
    return {
        "results": to_data(results),
        "load": load,
        "seconds": time.perf_counter() - start,
        "revision": revision or git_revision(),
    }


def write_stored_scaling(store: object, folder: str | Path, meta: dict) -> list[Path]:
    """``mabsense report``: scaling.md again from the measurements of the stored run's
    scaling plan (its --full and seed), if they are stored; the paths written."""
    plan_ = ScalingPlan.make(bool(meta.get("full")), meta.get("plan", {}).get("seed", 2015))
    if stored_scaling(store, plan_) is None:
        return []
    command = str(meta.get("command", ""))
    return [
        write_scaling_report(
            folder, full=bool(meta.get("full")), command=command, plan_=plan_, store=store
        )
    ]


def _predicted(cells: dict[int, Cell], horizon: int) -> float:
    """The median time at ``horizon`` predicted from the last measured ones."""
    done = [(t, c.seconds) for t, c in sorted(cells.items()) if c.decisions and t < horizon]
    if not done:
        return 0.0
    growth = FIRST_GROWTH
    if len(done) >= 2 and done[-2][1] > 0:
        growth = max(done[-1][1] / done[-2][1], 1.0)
    return done[-1][1] * growth ** (horizon - done[-1][0])


def growth_rate(cells: dict[int, Cell], value: Callable[[Cell], float]) -> float | None:
    """exp(least-squares slope of ln value against T) over the cells above FIT_FLOOR."""
    points = [
        (t, math.log(value(c)))
        for t, c in sorted(cells.items())
        if c.decisions and c.seconds >= FIT_FLOOR and value(c) > 0
    ]
    if len(points) < 2:
        return None
    ts, ys = np.array([p[0] for p in points], float), np.array([p[1] for p in points])
    slope = np.polyfit(ts, ys, 1)[0]
    return float(math.exp(slope))


def largest_exact(name: str, cells: dict[int, Cell], within: float = 1.0) -> int | None:
    """The largest T at which every decision was solved exactly within ``within`` seconds."""
    best = None
    for t, c in sorted(cells.items()):
        if c.decisions and all(_exact(name, d) and d.seconds <= within for d in c.decisions):
            best = t
    return best


def _largest_text(name: str, cells: dict[int, Cell], last: int) -> str:
    if name not in (*EXACT, "anytime gap 0"):
        return "n/a (not exact)"
    exact = largest_exact(name, cells)
    if exact is None:
        return "none"
    return f">= {exact} (the largest measured)" if exact == last else str(exact)


def _figure(
    results: dict[int, dict[str, dict[int, Cell]]],
    value: Callable[[Cell], float],
    ylabel: str,
    path: Path,
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(results), figsize=(5 * len(results), 4), squeeze=False)
    for ax, (size, planners) in zip(axes[0], results.items(), strict=True):
        for name, cells in planners.items():
            ts = [t for t, c in sorted(cells.items()) if c.decisions]
            if ts:
                ax.plot(ts, [value(cells[t]) for t in ts], marker="o", label=name)
        ax.set_yscale("log")
        ax.set_xlabel("horizon T")
        ax.set_ylabel(ylabel)
        ax.set_title(f"{size} x {size}, Case 1")
    axes[0][-1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _table(planners: dict[str, dict[int, Cell]], horizons: tuple[int, ...]) -> str:
    rows = []
    for name, cells in planners.items():
        row = [name]
        for t in horizons:
            c = cells[t]
            if not c.decisions:
                row.append("-")
                continue
            text = f"{1e3 * c.seconds:.3g} ms, {c.nodes:.3g}"
            if name.startswith("anytime"):
                reached = sum(_reached(name, d) for d in c.decisions)
                text += f" ({reached}/{len(c.decisions)} reached)"
            row.append(text)
        rows.append(row)
    return tabulate(rows, headers=["planner", *(f"T={t}" for t in horizons)], tablefmt="github")


def _notes(planners: dict[str, dict[int, Cell]]) -> list[str]:
    out = []
    for name, cells in planners.items():
        reasons = sorted({c.skipped for c in cells.values() if c.skipped})
        if reasons:
            first = min(t for t, c in cells.items() if c.skipped)
            out.append(f"- {name}: from T={first}: {reasons[0]}")
    return out


def write_scaling_report(
    folder: str | Path,
    *,
    full: bool,
    seed: int = 2015,
    command: str = "",
    plan_: ScalingPlan | None = None,
    revision: str | None = None,
    store: object | None = None,
) -> Path:
    """Write ``folder``/scaling.md and its two figures (``folder``/figures/scaling_time.png,
    scaling_nodes.png) from ``plan_``'s measurements: those stored in ``store`` (a result
    store, ``ResultStore``), else measured now (module docstring) and stored there;
    ``revision`` is the code's git revision to name (default: the working tree's now)."""
    plan_ = plan_ or ScalingPlan.make(full, seed)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    found = None if store is None else stored_scaling(store, plan_)
    if found is None:
        found = _measurements(plan_, revision)
        if store is not None:
            store.add_items(KIND, [(plan_.key(), found)])
    results, load, seconds = from_data(found["results"]), found["load"], found["seconds"]
    revision = found["revision"]
    (folder / "figures").mkdir(exist_ok=True)
    _figure(results, lambda c: 1e3 * c.seconds, "median ms per decision", folder / TIME_FIGURE)
    _figure(results, lambda c: c.nodes, "median belief nodes per decision", folder / NODES_FIGURE)
    grids = ", ".join(f"{s}x{s}" for s in plan_.grids)
    lines = [
        "# Scaling with the horizon: time and nodes per decision",
        "",
        f"Generated by `{command or 'mabsense reproduce' + (' --full' if full else '')}` "
        f"(revision {revision}), {'full' if full else 'quick'} version: "
        f"grids {grids}, "
        f"T = {plan_.horizons[0]}..{plan_.horizons[-1]}, "
        f"{plan_.beliefs} random beliefs per grid (seed {plan_.seed}), budget {plan_.budget:g} s "
        f"per decision; measuring took {seconds:.0f} s, with a load average of {load:.1f} at the "
        "start on a shared 2-core machine (absolute times are noisy; compare within a table).",
        "",
        "What is measured and the rules for skipping a planner: "
        "fast/experiments/reports/scaling.py. Cells: median wall time per decision and median "
        "belief nodes; for the anytime planner, how many decisions reached their gap (0, or 1% "
        "of U) within the budget.",
        "",
        f"![time per decision]({TIME_FIGURE})",
        "",
        f"![nodes per decision]({NODES_FIGURE})",
        "",
    ]
    summary = []
    for size, planners in results.items():
        lines += [f"## {size} x {size}", "", _table(planners, plan_.horizons), ""]
        lines += [*_notes(planners), ""]
        for name, cells in planners.items():
            rate_t = growth_rate(cells, lambda c: c.seconds)
            rate_n = growth_rate(cells, lambda c: c.nodes)
            summary.append(
                [
                    f"{size}x{size}",
                    name,
                    "-" if rate_t is None else f"{rate_t:.2f}",
                    "-" if rate_n is None else f"{rate_n:.2f}",
                    _largest_text(name, cells, plan_.horizons[-1]),
                ]
            )
    lines += [
        "## Growth per step and the largest T solved exactly within 1 s",
        "",
        "Growth: exp of the fitted slope of ln(median) against T (medians >= 0.1 ms). Largest T: "
        "every sampled decision exact (exhaustive, RTBSS with a valid bound, anytime closed at "
        f"gap 0) in at most 1 s, among the horizons measured (up to T = {plan_.horizons[-1]}).",
        "",
        tabulate(
            summary,
            headers=["grid", "planner", "time x/step", "nodes x/step", "largest exact T <= 1 s"],
            tablefmt="github",
        ),
        "",
    ]
    path = folder / "scaling.md"
    path.write_text("\n".join(lines))
    return path
