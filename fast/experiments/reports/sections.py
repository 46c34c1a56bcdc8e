"""The tables of the experiment reports, from stored decision records alone.

Every function here turns records (fast/experiments/runs/decisions.py) into the lines
of one markdown section; none knows which configurations the records come from, so a
report of any problem family can take them (the paper's case reports do,
fast/experiments/paper/cases.py).  Percentages carry 95% Wilson intervals (module
``stats``); a figure from fewer records than planned carries "(n of N)" (module
``coverage``).

Conventions (also stated in the reports):

* nodes are *action nodes* (b, a) — the convention whose exhaustive counts
  match the paper's Table I — with belief nodes shown beside them;
* a planner agrees with the optimum when Q*(b, a) >= V*(b) - 1e-9;
* a bound is *invalid* at an instance when its root value is below V*(b) by
  more than 1e-9 (``bound_gap`` > 1e-9).

Wall-clock tables carry :data:`WALL_CLOCK` in their caption or heading: the only
tables two runs of the same command may differ in (fast/experiments/verify.py
compares every other cell).
"""

from __future__ import annotations

import os
import statistics
from collections import defaultdict
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import TYPE_CHECKING

from tabulate import tabulate

from mabsense.fast.experiments.reports.coverage import mark, planned_for
from mabsense.fast.experiments.reports.stats import wilson_interval
from mabsense.fast.experiments.runs.decisions import AGREE_TOL
from mabsense.fast.experiments.runs.plan import RTBSS_BOUNDS
from mabsense.fast.search.bound_registry import bound_named
from mabsense.fast.search.registry import label_order

if TYPE_CHECKING:
    import matplotlib.pyplot as plt

__all__ = [
    "BOUND_NAMES",
    "WALL_CLOCK",
    "agreement",
    "group",
    "horizons",
    "mean",
    "nodes_and_time",
    "num",
    "pct",
    "run_time",
    "save_figure",
    "table",
    "tightness",
    "violations",
    "write_text",
]

#: The reports' name of each bound RTBSS runs with (fast/experiments/runs/plan.py), in
#: the bounds' order (fast/search/bound_registry.py).
BOUND_NAMES = {name: bound_named(name).label for name in RTBSS_BOUNDS}
#: The mark of a table of wall-clock times (module docstring).
WALL_CLOCK = "wall clock"


def write_text(path: Path, text: str) -> None:
    """Write a report whole or not at all (a temporary file renamed into place)."""
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def save_figure(fig: plt.Figure, path: Path) -> None:
    """Save a figure whole or not at all."""
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    fig.savefig(tmp, dpi=120)
    os.replace(tmp, path)


def group(records: Iterable[dict], *keys: str) -> dict[tuple, list[dict]]:
    """Records grouped by the values of ``keys``."""
    out: dict[tuple, list[dict]] = defaultdict(list)
    for r in records:
        out[tuple(r[k] for k in keys)].append(r)
    return out


def pct(rs: list[dict]) -> str:
    """'p% [lo, hi]' of the agreeing decisions (a 95% Wilson interval)."""
    k, n = sum(r["agree"] for r in rs), len(rs)
    lo, hi = wilson_interval(k, n)
    return f"{100 * k / n:.1f}% [{100 * lo:.1f}, {100 * hi:.1f}]"


def table(rows: list, headers: list[str]) -> str:
    """A github markdown table, cells as given."""
    return tabulate(rows, headers=headers, tablefmt="github", disable_numparse=True)


def horizons(records: list[dict], minimum: int = 1) -> list[int]:
    """The horizons of the records, at least ``minimum``."""
    return sorted({r["horizon"] for r in records if r["horizon"] >= minimum})


def mean(values: Iterable[float]) -> float:
    """The mean (NaN for no values)."""
    values = list(values)
    return statistics.fmean(values) if values else float("nan")


def num(x: float | None) -> str:
    """A count for a table: one decimal below 1000, else three significant digits."""
    if x is None:
        return "-"
    return f"{x:.2e}" if x >= 1000 else f"{x:.1f}"


def agreement(
    records: list[dict],
    planners: list[str],
    label: Callable[[str], str],
    planned: int | None = None,
) -> list[str]:
    """Rows: planner; columns: T; cells: % agreeing with the optimum [95% CI]."""
    by = group(records, "planner", "horizon")
    hs = horizons(records)
    rows = [
        [label(p)]
        + [mark(pct(by[(p, t)]), len(by[(p, t)]), planned) if by.get((p, t)) else "-" for t in hs]
        for p in planners
    ]
    return [table(rows, ["", *[f"T={t}" for t in hs]]), ""]


def nodes_and_time(
    records: list[dict], planners: list[str], planned: int | None = None
) -> list[str]:
    """Two tables per planner and T: mean action nodes (reproducible), and mean/median
    milliseconds per decision (wall clock, marked so; ``verify`` skips it)."""
    by = group(records, "planner", "horizon")
    hs = horizons(records)
    nodes, times = [], []
    for p in planners:
        node_cells, time_cells = [], []
        for t in hs:
            rs = by.get((p, t), [])
            if not rs:
                node_cells.append("-")
                time_cells.append("-")
                continue
            ms = [1000 * r["seconds"] for r in rs]
            node_cells.append(mark(num(mean(r["action_nodes"] for r in rs)), len(rs), planned))
            time_cells.append(
                mark(f"{mean(ms):.2f} / {statistics.median(ms):.2f}", len(rs), planned)
            )
        nodes.append([p, *node_cells])
        times.append([p, *time_cells])
    headers = ["planner", *[f"T={t}" for t in hs]]
    return [
        "Mean action nodes per decision:",
        "",
        table(nodes, headers),
        "",
        f"Milliseconds per decision, mean / median ({WALL_CLOCK}):",
        "",
        table(times, headers),
        "",
    ]


def tightness(records: list[dict], bounds: list[str], planned: int | None = None) -> list[str]:
    """Mean and worst root bound / V* per bound and T, and the same gaps U/V* - 1 in
    scientific notation (small gaps are below the 4 decimals of the first)."""
    by = group([r for r in records if "root_bound" in r], "planner", "horizon")
    hs = horizons(records)
    rows, gap_rows = [], []
    for b in bounds:
        cells, gaps = [], []
        for t in hs:
            rs = by.get((f"rtbss-{b}", t), [])
            ratios = [r["root_bound"] / r["v_star"] for r in rs if r["v_star"] > 0]
            text = f"{mean(ratios):.4f} / {max(ratios):.4f}" if ratios else "-"
            cells.append(mark(text, len(rs), planned) if rs else text)
            gaps.append(
                f"{mean(q - 1 for q in ratios):.2e} / {max(ratios) - 1:.2e}" if ratios else "-"
            )
        rows.append([BOUND_NAMES[b], *cells])
        gap_rows.append([BOUND_NAMES[b], *gaps])
    return [
        "Cells: mean / worst (largest) root bound divided by V*; a ratio below 1 is an invalid "
        "bound.",
        "",
        table(rows, ["bound", *[f"T={t}" for t in hs]]),
        "",
        "Cells: mean / worst of root bound / V* - 1 (a negative mean: the bound is below V* "
        "on average; the counts of the violations section say where).",
        "",
        table(gap_rows, ["bound", *[f"T={t}" for t in hs]]),
        "",
    ]


def violations(
    records: list[dict],
    bounds: list[str],
    config_label: Callable[[str], str],
    planned: int | None = None,
    groups: int = 1,
) -> list[str]:
    """Every (instance, T) where a bound fell below V* or RTBSS lost optimality;
    ``groups``: the (configuration, horizon) groups a bound's count sums over."""
    bad = [
        r
        for r in records
        if r["planner"].startswith("rtbss-")
        and (r.get("bound_gap", 0) > AGREE_TOL or not r["agree"])
    ]
    counts = group(bad, "config", "planner", "horizon")
    count_rows = []
    for (config, planner, t), rs in sorted(counts.items()):
        invalid = sum(r.get("bound_gap", 0) > AGREE_TOL for r in rs)
        lost = sum(not r["agree"] for r in rs)
        n = sum(
            1 for r in records if (r["config"], r["planner"], r["horizon"]) == (config, planner, t)
        )
        count_rows.append(
            [
                config_label(config),
                planner,
                t,
                mark(f"{invalid}/{n}", n, planned),
                mark(f"{lost}/{n}", n, planned),
            ]
        )
    lines = [
        "### Counts",
        "",
        table(count_rows, ["dynamics", "planner", "T", "bound below V*", "non-optimal action"])
        if count_rows
        else "No bound fell below V* and RTBSS always returned an optimal action.",
        "",
    ]
    if bad:
        detail = [
            [
                config_label(r["config"]),
                r["instance"],
                r["horizon"],
                r["planner"],
                f"{r.get('bound_gap', 0):.3e}",
                f"{r['loss']:.3e}",
            ]
            for r in sorted(
                bad, key=lambda r: (r["config"], r["planner"], r["horizon"], r["instance"])
            )
        ]
        lines += [
            "### Every violation",
            "",
            "bound gap = V*(b) - U(b) at the root (> 0: the bound is invalid); "
            "loss = V*(b) - Q*(b, a_RTBSS).",
            "",
            table(detail, ["dynamics", "instance", "T", "planner", "bound gap", "loss"]),
            "",
        ]
    for b in bounds:
        n_bad = sum(1 for r in bad if r["planner"] == f"rtbss-{b}")
        n = sum(1 for r in records if r["planner"] == f"rtbss-{b}")
        total = planned_for(planned, groups)
        lines.append(f"- {BOUND_NAMES[b]}: {mark(str(n_bad), n, total)} violating decisions.")
    lines.append("")
    return lines


def run_time(
    records: list[dict], label: Callable[[str], str], planned: int | None = None
) -> list[str]:
    """Total planner seconds per configuration and planner (wall time of the searches);
    ``planned``: records planned per planner of a configuration."""
    by = group(records, "config", "planner")
    configs = sorted({c for c, _ in by})
    planners = sorted({p for _, p in by}, key=label_order)

    def total(rs: list[dict], names: list[str]) -> str:
        text = f"{sum(r['seconds'] for r in rs):.2f}"
        return mark(text, len(rs), planned_for(planned, len(names)))

    rows = [
        [label(c)]
        + [total(by.get((c, p), []), [p]) for p in planners]
        + [total([r for p in planners for r in by.get((c, p), [])], planners)]
        for c in configs
    ]
    return [
        f"## Run time ({WALL_CLOCK})",
        "",
        "Seconds spent in the searches, summed over every decision of the configuration (the "
        "run's wall time adds instance set-up and storage; see README).",
        "",
        table(rows, ["configuration", *planners, "total"]),
        "",
    ]
