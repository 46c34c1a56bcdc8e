"""reports/case1.md and reports/case2.md, written from stored records alone.

Every figure comes from the stored records of a run (fast/experiments/runner.py;
``mabsense report`` regenerates both reports from a results folder without
computing anything); the paper's own numbers come from fast/experiments/paper.py.
Percentages carry 95% Wilson intervals (fast/experiments/stats.py).

Conventions (also stated in the reports):

* nodes are *action nodes* (b, a) — the convention whose exhaustive counts
  match the paper's Table I — with belief nodes shown beside them;
* a planner agrees with the optimum when Q*(b, a) >= V*(b) - 1e-9;
* POMCP's loss is V*(b) - Q*(b, a_POMCP); as in the paper, the mean and max
  are taken over the decisions where POMCP's action differed from optimal;
* a bound is *invalid* at an instance when its root value is below V*(b) by
  more than 1e-9 (``bound_gap`` > 1e-9).

Coverage (issue 10).  Given the run's plan, every report states in its header
how many of the plan's tasks are stored ("N of M tasks stored"), and every
figure computed from fewer records than the plan asks for is followed by
"(n of N)", its records and the records planned for it (:func:`_mark`; figures
carry the same in their titles).  A case of the plan with no stored records gets
a report that says so, so no older report of that case stays behind.  Checked by
tests/test_faults_reports.py.
"""

from __future__ import annotations

import os
import statistics
from collections import defaultdict
from collections.abc import Callable, Iterable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from tabulate import tabulate

from mabsense.fast.experiments import paper
from mabsense.fast.experiments.plan import OCCUPANCY
from mabsense.fast.experiments.runner import AGREE_TOL
from mabsense.fast.experiments.stats import wilson_interval
from mabsense.fast.search.bound_registry import BOUNDS
from mabsense.fast.search.registry import label_order

if TYPE_CHECKING:
    from mabsense.fast.experiments.plan import Plan

__all__ = ["Coverage", "coverage", "write_reports"]

#: The reports' name of each bound RTBSS runs with (fast/search/bound_registry.py), in
#: the bounds' order.
BOUND_NAMES = {b.name: b.label for b in BOUNDS if b.experiments}
DYNAMICS = ("slow", "medium", "fast")


#: The mark of a table of wall-clock times: the only tables two runs of the same
#: command may differ in (fast/experiments/verify.py compares every other cell).
WALL_CLOCK = "wall clock"


@dataclass(frozen=True)
class Coverage:
    """How much of a plan the records cover.

    Attributes:
        beliefs: records planned per (configuration, planner, horizon).
        horizons: the plan's horizons.
        configs: the plan's configurations.
        stored: tasks whose records are all stored; per configuration in ``by_config``.
        total: tasks of the plan.
        by_config: {configuration: (stored, planned) tasks}.
        occupancy_beliefs: instances of the occupancy planner (None: all).
    """

    beliefs: int
    horizons: tuple[int, ...]
    configs: tuple[str, ...]
    stored: int
    total: int
    by_config: dict[str, tuple[int, int]]
    occupancy_beliefs: int | None = None

    def planned(self) -> Planned:
        """Records planned per (configuration, planner, horizon)."""
        return Planned(self.beliefs, self.occupancy_beliefs)

    def tasks(self, configs: Iterable[str]) -> tuple[int, int]:
        """(stored, planned) tasks of some configurations."""
        pairs = [self.by_config[c] for c in configs if c in self.by_config]
        return sum(p[0] for p in pairs), sum(p[1] for p in pairs)


@dataclass(frozen=True)
class Planned:
    """Records planned per (configuration, planner, horizon), times ``factor``: ``beliefs``
    for every planner but the occupancy planner, which a plan may run on fewer
    (``occupancy``; fast/experiments/plan.py)."""

    beliefs: int
    occupancy: int | None = None
    factor: int = 1

    def of(self, planner: str) -> int:
        """Records planned for ``planner``."""
        if planner == OCCUPANCY and self.occupancy is not None:
            return min(self.beliefs, self.occupancy) * self.factor
        return self.beliefs * self.factor

    def __mul__(self, factor: int) -> Planned:
        return replace(self, factor=self.factor * factor)


def _of(planned: Planned | None, *planners: str) -> int | None:
    """Records planned for some planners together (None: nothing planned, no mark)."""
    return None if planned is None else sum(planned.of(p) for p in planners)


def coverage(records: Iterable[dict], plan: Plan) -> Coverage:
    """The :class:`Coverage` of ``records`` (already restricted to ``plan``) against ``plan``."""
    from mabsense.fast.experiments.plan import planner_names

    count: dict[tuple[str, int], int] = defaultdict(int)
    for r in records:
        count[(r["config"], r["instance"])] += 1
    by_config = {}
    hs = len(set(plan.horizons))
    for c in plan.configs:
        done = sum(
            1
            for (config, i), n in count.items()
            if config == c and n >= hs * len(set(planner_names(c, plan, i)))
        )
        by_config[c] = (done, plan.beliefs)
    stored = sum(d for d, _ in by_config.values())
    return Coverage(
        beliefs=plan.beliefs,
        horizons=tuple(sorted(set(plan.horizons))),
        configs=tuple(plan.configs),
        stored=stored,
        total=plan.beliefs * len(plan.configs),
        by_config=by_config,
        occupancy_beliefs=plan.occupancy_beliefs,
    )


def _write_text(path: Path, text: str) -> None:
    """Write a report whole or not at all (a temporary file renamed into place)."""
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def _save_figure(fig: plt.Figure, path: Path) -> None:
    """Save a figure whole or not at all."""
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    fig.savefig(tmp, dpi=120)
    os.replace(tmp, path)


def _mark(text: str, n: int, planned: int | None) -> str:
    """A figure computed from n records, followed by "(n of N)" when fewer than the N planned."""
    if planned is None or n >= planned:
        return text
    return f"{text} ({n} of {planned})"


def _group(records: Iterable[dict], *keys: str) -> dict[tuple, list[dict]]:
    out: dict[tuple, list[dict]] = defaultdict(list)
    for r in records:
        out[tuple(r[k] for k in keys)].append(r)
    return out


def _pct(rs: list[dict]) -> str:
    """'k/n = p% [lo, hi]' for the agreeing decisions."""
    k, n = sum(r["agree"] for r in rs), len(rs)
    lo, hi = wilson_interval(k, n)
    return f"{100 * k / n:.1f}% [{100 * lo:.1f}, {100 * hi:.1f}]"


def _table(rows: list, headers: list[str]) -> str:
    return tabulate(rows, headers=headers, tablefmt="github", disable_numparse=True)


def _horizons(records: list[dict], minimum: int = 1) -> list[int]:
    return sorted({r["horizon"] for r in records if r["horizon"] >= minimum})


def _mean(values: Iterable[float]) -> float:
    values = list(values)
    return statistics.fmean(values) if values else float("nan")


# -- sections ---------------------------------------------------------------------


def table_i(records: list[dict], planned: Planned | None = None) -> list[str]:
    """Table I: mean exhaustive nodes per T, ours beside the paper's."""
    by_t = _group([r for r in records if r["planner"] == "exhaustive"], "horizon")
    hs = sorted(t for (t,) in by_t)

    def ours(field: str, t: int) -> str:
        rs = by_t[(t,)]
        return _mark(_num(_mean(r[field] for r in rs)), len(rs), _of(planned, "exhaustive"))

    rows = [
        ["paper (nodes expanded)"] + [_num(paper.TABLE_I_NODES.get(t)) for t in hs],
        ["ours: action nodes (b, a)"] + [ours("action_nodes", t) for t in hs],
        ["ours: belief nodes"] + [ours("belief_nodes", t) for t in hs],
    ]
    return [
        "## Table I: average number of nodes of the exhaustive search",
        "",
        "Mean over the sampled initial beliefs (start cell uniform over the 36 cells). An "
        "*action node* is a pair (b, a) whose Q-value is evaluated; a *belief node* is the root "
        "or a child tau(b, a, z) with p(z | b, a) > 0, leaves included. The paper's counts "
        "match the action-node convention.",
        "",
        _table(rows, ["", *[f"T={t}" for t in hs]]),
        "",
    ]


def _num(x: float | None) -> str:
    if x is None:
        return "-"
    return f"{x:.2e}" if x >= 1000 else f"{x:.1f}"


def agreement(
    records: list[dict],
    planners: list[str],
    label: Callable[[str], str],
    planned: Planned | None = None,
) -> list[str]:
    """Rows: planner; columns: T; cells: % agreeing with the optimum [95% CI]."""
    by = _group(records, "planner", "horizon")
    hs = _horizons(records)
    rows = [
        [label(p)]
        + [
            _mark(_pct(by[(p, t)]), len(by[(p, t)]), _of(planned, p)) if by.get((p, t)) else "-"
            for t in hs
        ]
        for p in planners
    ]
    return [_table(rows, ["", *[f"T={t}" for t in hs]]), ""]


def nodes_and_time(
    records: list[dict], planners: list[str], planned: Planned | None = None
) -> list[str]:
    """Two tables per planner and T: mean action nodes (reproducible), and mean/median
    milliseconds per decision (wall clock, marked so; ``verify`` skips it)."""
    by = _group(records, "planner", "horizon")
    hs = _horizons(records)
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
            n = _of(planned, p)
            node_cells.append(_mark(_num(_mean(r["action_nodes"] for r in rs)), len(rs), n))
            time_cells.append(_mark(f"{_mean(ms):.2f} / {statistics.median(ms):.2f}", len(rs), n))
        nodes.append([p, *node_cells])
        times.append([p, *time_cells])
    headers = ["planner", *[f"T={t}" for t in hs]]
    return [
        "Mean action nodes per decision:",
        "",
        _table(nodes, headers),
        "",
        f"Milliseconds per decision, mean / median ({WALL_CLOCK}):",
        "",
        _table(times, headers),
        "",
    ]


def tightness(records: list[dict], bounds: list[str], planned: Planned | None = None) -> list[str]:
    """Mean and worst root bound / V* per bound and T, and the same gaps U/V* - 1 in
    scientific notation (the occupancy bound's are below the 4 decimals of the first)."""
    by = _group([r for r in records if "root_bound" in r], "planner", "horizon")
    hs = _horizons(records)
    rows, gap_rows = [], []
    for b in bounds:
        cells, gaps = [], []
        for t in hs:
            rs = by.get((f"rtbss-{b}", t), [])
            ratios = [r["root_bound"] / r["v_star"] for r in rs if r["v_star"] > 0]
            text = f"{_mean(ratios):.4f} / {max(ratios):.4f}" if ratios else "-"
            cells.append(_mark(text, len(rs), _of(planned, f"rtbss-{b}")) if rs else text)
            gaps.append(
                f"{_mean(q - 1 for q in ratios):.2e} / {max(ratios) - 1:.2e}" if ratios else "-"
            )
        rows.append([BOUND_NAMES[b], *cells])
        gap_rows.append([BOUND_NAMES[b], *gaps])
    return [
        "Cells: mean / worst (largest) root bound divided by V*; a ratio below 1 is an invalid "
        "bound.",
        "",
        _table(rows, ["bound", *[f"T={t}" for t in hs]]),
        "",
        "Cells: mean / worst of root bound / V* - 1 (a negative mean: the bound is below V* "
        "on average; the counts of the violations section say where).",
        "",
        _table(gap_rows, ["bound", *[f"T={t}" for t in hs]]),
        "",
    ]


def violations(
    records: list[dict],
    bounds: list[str],
    config_label: Callable[[str], str],
    planned: Planned | None = None,
    groups: int = 1,
) -> list[str]:
    """Every (instance, T) where a bound fell below V* or RTBSS lost optimality."""
    bad = [
        r
        for r in records
        if r["planner"].startswith("rtbss-")
        and (r.get("bound_gap", 0) > AGREE_TOL or not r["agree"])
    ]
    counts = _group(bad, "config", "planner", "horizon")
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
                _mark(f"{invalid}/{n}", n, _of(planned, planner)),
                _mark(f"{lost}/{n}", n, _of(planned, planner)),
            ]
        )
    lines = [
        "### Counts",
        "",
        _table(count_rows, ["dynamics", "planner", "T", "bound below V*", "non-optimal action"])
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
            _table(detail, ["dynamics", "instance", "T", "planner", "bound gap", "loss"]),
            "",
        ]
    for b in bounds:
        n_bad = sum(1 for r in bad if r["planner"] == f"rtbss-{b}")
        n = sum(1 for r in records if r["planner"] == f"rtbss-{b}")
        total = _of(None if planned is None else planned * groups, f"rtbss-{b}")
        lines.append(f"- {BOUND_NAMES[b]}: {_mark(str(n_bad), n, total)} violating decisions.")
    lines.append("")
    return lines


def scatter_fig1(records: list[dict], path: Path, partial: str = "") -> None:
    """Fig. 1: RTBSS nodes with the P_u bound (x) against the P_k bound (y), T >= 3."""
    by = _group(records, "instance", "horizon", "planner")
    fig, ax = plt.subplots(figsize=(5, 5))
    for t in _horizons(records, 3):
        xs, ys = [], []
        for (i, h, p), rs in by.items():
            if h == t and p == "rtbss-pu" and (i, h, "rtbss-pk") in by:
                xs.append(rs[0]["action_nodes"])
                ys.append(by[(i, h, "rtbss-pk")][0]["action_nodes"])
        if xs:
            ax.scatter(xs, ys, s=6, label=f"T={t}")
    lim = max(
        [r["action_nodes"] for r in records if r["planner"] in ("rtbss-pu", "rtbss-pk")] + [10]
    )
    ax.plot([1, lim], [1, lim], "k--", linewidth=0.8)
    ax.set(
        xscale="log",
        yscale="log",
        xlabel="action nodes, P_u bound",
        ylabel="action nodes, P_k bound",
        title=f"RTBSS nodes (Case 1){partial}",
    )
    if ax.get_legend_handles_labels()[0]:
        ax.legend()
    fig.tight_layout()
    _save_figure(fig, path)
    plt.close(fig)


def runtime_fig2(records: list[dict], path: Path, planners: list[str], partial: str = "") -> None:
    """Fig. 2: mean runtime per decision (ms) against T, medium dynamics."""
    by = _group(records, "planner", "horizon")
    fig, ax = plt.subplots(figsize=(5, 4))
    hs = _horizons(records)
    for p in planners:
        ax.plot(
            hs,
            [1000 * _mean(r["seconds"] for r in by.get((p, t), [])) for t in hs],
            marker="o",
            label=p,
        )
    ax.set(
        yscale="log",
        xlabel="horizon T",
        ylabel="mean ms per decision",
        title=f"Runtime per decision (Case 2, medium){partial}",
    )
    ax.legend()
    fig.tight_layout()
    _save_figure(fig, path)
    plt.close(fig)


def run_time(
    records: list[dict], label: Callable[[str], str], planned: Planned | None = None
) -> list[str]:
    """Total planner seconds per configuration and planner (wall time of the searches)."""
    by = _group(records, "config", "planner")
    configs = sorted({c for c, _ in by})
    planners = sorted({p for _, p in by}, key=label_order)

    def total(rs: list[dict], names: list[str]) -> str:
        text = f"{sum(r['seconds'] for r in rs):.2f}"
        return _mark(text, len(rs), _of(planned, *names))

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
        _table(rows, ["configuration", *planners, "total"]),
        "",
    ]


# -- the two reports --------------------------------------------------------------------


def _occupancy_note(meta: dict) -> str:
    """Where the plan runs the occupancy bound on fewer beliefs than the others."""
    n = meta.get("occupancy_beliefs")
    return "" if n is None else f" (RTBSS with the occupancy bound on the first {n} of them)"


def _header(
    title: str,
    meta: dict,
    stored: tuple[int, int] | None = None,
    cover: Coverage | None = None,
    partial_note: bool = True,
) -> list[str]:
    lines = [
        f"# {title}",
        "",
        f"Generated by `{meta.get('command', '?')}` (seed {meta.get('seed', '?')}) at git "
        f"revision `{meta.get('revision', '?')}`; {meta.get('beliefs', '?')} initial beliefs per "
        f"configuration{_occupancy_note(meta)}, horizons {meta.get('horizons', '?')}. "
        "Regenerate with `mabsense report`.",
        "",
    ]
    if stored is not None:
        done, total = stored
        whole = "" if cover is None else f" ({cover.stored} of {cover.total} tasks of the plan)"
        lines += [f"Coverage: {done} of {total} tasks of this case stored{whole}.", ""]
        if done < total and partial_note:
            lines += [
                "**Partial results:** the run stopped before its plan was done. A figure "
                "followed by (n of N) is computed from n of the N records planned for it.",
                "",
            ]
    return lines


def _partial(
    rs: list[dict], planned: Planned | None, groups: int, planners: Iterable[str] = ("exhaustive",)
) -> str:
    """A figure title's note when its records (of ``planners``, ``groups`` horizons each)
    are fewer than planned."""
    want = _of(planned, *planners)
    if want is None or len(rs) >= want * groups:
        return ""
    return f" ({len(rs)} of {want * groups} records)"


def _empty(title: str, meta: dict, stored: tuple[int, int], case: str, cover: Coverage) -> str:
    """The report of a case of the plan without any stored record."""
    lines = _header(title, meta, stored, cover, partial_note=False)
    lines += [
        f"No records of {case} are stored yet (0 of {stored[1]} tasks): there is nothing to "
        "report. Rerun the command above to compute them (it resumes where the run stopped).",
        "",
    ]
    return "\n".join(lines)


def case1(records: list[dict], meta: dict, folder: Path, cover: Coverage | None = None) -> str:
    """The Case 1 report (Tables I-III, Fig. 1, agreement, violations, valid bounds)."""
    rs = [r for r in records if r["config"] == "1"]
    title = "Case 1: Properties 1-3 satisfied (r_i stationary)"
    stored = None if cover is None else cover.tasks(["1"])
    if not rs and stored is not None:
        return _empty(title, meta, stored, "Case 1", cover)
    planned = None if cover is None else cover.planned()
    hs = len(cover.horizons) if cover is not None else 1
    bounds = sorted(
        {r["planner"].removeprefix("rtbss-") for r in rs if r["planner"].startswith("rtbss-")},
        key=list(BOUND_NAMES).index,
    )
    pomcp = sorted(
        {r["planner"] for r in rs if r["planner"].startswith("pomcp-")},
        key=lambda p: int(p.split("-")[1]),
    )
    figure = folder / "figures" / "case1_fig1_nodes.png"
    figure.parent.mkdir(parents=True, exist_ok=True)
    pairs = [r for r in rs if r["planner"] == "rtbss-pu" and r["horizon"] >= 3]
    wanted = len([t for t in (cover.horizons if cover else ()) if t >= 3])
    scatter_fig1(rs, figure, _partial(pairs, planned, wanted))
    lines = _header(title, meta, stored, cover)
    lines += table_i(rs, planned)
    lines += [
        "## Fig. 1: RTBSS nodes with the P_u and the P_k bound",
        "",
        f"![Fig. 1]({figure.relative_to(folder).as_posix()})",
        "",
        "## RTBSS agreement with the optimal action",
        "",
        f"The paper says {paper.CASE1_RTBSS_AGREEMENT:.0f}% for both greedy bounds. "
        "95% Wilson intervals in brackets.",
        "",
    ]
    lines += agreement(
        rs, [f"rtbss-{b}" for b in bounds], lambda p: BOUND_NAMES[p.split("-", 1)[1]], planned
    )
    lines += ["## Nodes and time per decision", ""]
    lines += nodes_and_time(rs, ["exhaustive"] + [f"rtbss-{b}" for b in bounds] + pomcp, planned)
    lines += ["## Tightness of the bounds at the root", ""]
    lines += tightness(rs, bounds, planned)
    lines += pomcp_tables(rs, pomcp, planned)
    lines += ["## Bound violations and non-optimal RTBSS actions", ""]
    lines += [
        "Case 1 satisfies Properties 1-3, yet the exact reference shows that the paper's greedy "
        "bounds are not guaranteed there either (reports/theory.md); every violation found in "
        "this run is listed.",
        "",
    ]
    lines += violations(rs, bounds, lambda c: "Case 1", planned, hs)
    lines += run_time(rs, lambda c: "Case 1", None if planned is None else planned * hs)
    return "\n".join(lines)


#: Tables II and III set our POMCP beside the paper's: not the same algorithm.
POMCP_NOTE = (
    "Not like for like: our POMCP is UCT over the belief MDP, each node holding the exact "
    "factored belief and each step scored by the exact reward R(b, a) "
    "(fast/search/pomcp.py); the paper's is Silver and Veness's particle POMCP, whose "
    "belief and reward are estimated from particles. The paper's figures are in brackets."
)


def pomcp_tables(
    records: list[dict], pomcp: list[str], planned: Planned | None = None
) -> list[str]:
    """Tables II and III: POMCP agreement and loss, ours beside the paper's."""
    by = _group(records, "planner", "horizon")
    hs = _horizons(records, 2)
    agree_rows, loss_rows = [], []
    for p in pomcp:
        n = int(p.split("-")[1])
        paper_agree = paper.TABLE_II_POMCP_AGREEMENT.get(n, {})
        agree_rows.append(
            [f"{n}"]
            + [
                f"{_mark(_pct(by[(p, t)]), len(by[(p, t)]), _of(planned, p))} "
                f"(paper {paper_agree.get(t, '-')})"
                if by.get((p, t))
                else "-"
                for t in hs
            ]
        )
        cells = []
        for t in hs:
            if not by.get((p, t)):
                cells.append("-")
                continue
            lost = [r["loss"] for r in by[(p, t)] if not r["agree"]]
            ref = paper.TABLE_III_POMCP_LOSS.get(n, {}).get(t)
            ours = f"{_mean(lost):.4f} / {max(lost):.4f}" if lost else "0 / 0"
            ours = _mark(ours, len(by[(p, t)]), _of(planned, p))
            cells.append(ours + (f" (paper {ref[0]:.4f} / {ref[1]:.4f})" if ref else ""))
        loss_rows.append([f"{n}", *cells])
    return [
        "## Table II: POMCP recommendations agreeing with optimal",
        "",
        POMCP_NOTE,
        "",
        _table(agree_rows, ["simulations", *[f"T={t}" for t in hs]]),
        "",
        "## Table III: POMCP performance loss (mean / max over the disagreeing decisions)",
        "",
        "The same caveat as Table II: UCT on the exact belief, not the paper's particle POMCP.",
        "",
        _table(loss_rows, ["simulations", *[f"T={t}" for t in hs]]),
        "",
    ]


def case2(records: list[dict], meta: dict, folder: Path, cover: Coverage | None = None) -> str:
    """The Case 2 report (Table IV, Fig. 2, violations, valid bounds)."""
    rs = [r for r in records if r["config"].startswith("2-")]
    title = "Case 2: Property 2 not satisfied (r_i = w_i)"
    configs = [c for c in (cover.configs if cover else ()) if c.startswith("2-")]
    stored = None if cover is None else cover.tasks(configs)
    if not rs and stored is not None:
        return _empty(title, meta, stored, "Case 2", cover)
    planned = None if cover is None else cover.planned()
    n_h = len(cover.horizons) if cover is not None else 1
    bounds = sorted(
        {r["planner"].removeprefix("rtbss-") for r in rs if r["planner"].startswith("rtbss-")},
        key=list(BOUND_NAMES).index,
    )
    figure = folder / "figures" / "case2_fig2_runtime.png"
    figure.parent.mkdir(parents=True, exist_ok=True)
    medium = [r for r in rs if r["config"] == "2-medium"]
    fig_planners = ["exhaustive"] + [f"rtbss-{b}" for b in bounds]
    runtime_fig2(medium, figure, fig_planners, _partial(medium, planned, n_h, fig_planners))
    lines = _header(title, meta, stored, cover)
    lines += ["## Table IV: RTBSS agreement with the optimal action", ""]
    hs = _horizons(rs, 2)
    by = _group(rs, "config", "planner", "horizon")
    rows = []
    for d in DYNAMICS:
        for b in bounds:
            ref = paper.TABLE_IV_RTBSS_AGREEMENT.get((d, b), {})
            rows.append(
                [d, BOUND_NAMES[b]]
                + [
                    _mark(
                        _pct(by[(f"2-{d}", f"rtbss-{b}", t)]),
                        len(by[(f"2-{d}", f"rtbss-{b}", t)]),
                        _of(planned, f"rtbss-{b}"),
                    )
                    + (f" (paper {ref[t]:.1f}%)" if t in ref else "")
                    if by.get((f"2-{d}", f"rtbss-{b}", t))
                    else "-"
                    for t in hs
                ]
            )
    lines += [_table(rows, ["dynamics", "bound", *[f"T={t}" for t in hs]]), ""]
    lines += [
        "## Fig. 2: mean runtime per decision (medium dynamics)",
        "",
        f"![Fig. 2]({figure.relative_to(folder).as_posix()})",
        "",
    ]
    for d in DYNAMICS:
        sub = [r for r in rs if r["config"] == f"2-{d}"]
        if sub:
            lines += [f"## Nodes, time and tightness: {d} dynamics", ""]
            lines += nodes_and_time(sub, ["exhaustive"] + [f"rtbss-{b}" for b in bounds], planned)
            lines += tightness(sub, bounds, planned)
    lines += ["## Bound violations and non-optimal RTBSS actions", ""]
    lines += violations(
        rs, bounds, lambda c: c.removeprefix("2-"), planned, n_h * max(len(configs), 1)
    )
    lines += run_time(
        rs, lambda c: f"Case 2, {c.removeprefix('2-')}", None if planned is None else planned * n_h
    )
    return "\n".join(lines)


def write_reports(
    records: list[dict], meta: dict, folder: str | Path = "reports", plan: Plan | None = None
) -> list[Path]:
    """Write case1.md and/or case2.md.

    Without ``plan``: the cases the records hold.  With ``plan``: every case of the
    plan, each with its coverage (module docstring), a case without records
    included.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    cover = None if plan is None else coverage(records, plan)
    if cover is None:
        cases = {
            "1": any(r["config"] == "1" for r in records),
            "2": any(r["config"].startswith("2-") for r in records),
        }
    else:
        cases = {"1": "1" in cover.configs, "2": any(c.startswith("2-") for c in cover.configs)}
    written = []
    for case, make in (("1", case1), ("2", case2)):
        if cases[case]:
            path = folder / f"case{case}.md"
            _write_text(path, make(records, meta, folder, cover))
            written.append(path)
    return written
