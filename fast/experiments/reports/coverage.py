"""How much of a run's plan its stored records cover, and the marks that say so.

Given the run's plan, every report states in its header how many of the plan's tasks
are stored ("N of M tasks stored"), and every figure computed from fewer records than
the plan asks for is followed by "(n of N)", its records and the records planned for
it (:func:`mark`; figures carry the same in their titles, :func:`partial`).  A case
of the plan with no stored records gets a report that says so, so no older report of
that case stays behind.  Checked by tests/test_faults_reports.py (issue 10).
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from mabsense.fast.experiments.runs.plan import Plan

__all__ = ["Coverage", "coverage", "mark", "partial", "planned_for"]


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
    """

    beliefs: int
    horizons: tuple[int, ...]
    configs: tuple[str, ...]
    stored: int
    total: int
    by_config: dict[str, tuple[int, int]]

    def tasks(self, configs: Iterable[str]) -> tuple[int, int]:
        """(stored, planned) tasks of some configurations."""
        pairs = [self.by_config[c] for c in configs if c in self.by_config]
        return sum(p[0] for p in pairs), sum(p[1] for p in pairs)


def coverage(records: Iterable[dict], plan: Plan) -> Coverage:
    """The :class:`Coverage` of ``records`` (already restricted to ``plan``) against ``plan``."""
    from mabsense.fast.experiments.runs.plan import planner_names

    count: dict[tuple[str, int], int] = defaultdict(int)
    for r in records:
        count[(r["config"], r["instance"])] += 1
    by_config = {}
    hs = len(set(plan.horizons))
    for c in plan.configs:
        want = hs * len(set(planner_names(c, plan)))
        done = sum(1 for (config, _), n in count.items() if config == c and n >= want)
        by_config[c] = (done, plan.beliefs)
    return Coverage(
        beliefs=plan.beliefs,
        horizons=tuple(sorted(set(plan.horizons))),
        configs=tuple(plan.configs),
        stored=sum(d for d, _ in by_config.values()),
        total=plan.beliefs * len(plan.configs),
        by_config=by_config,
    )


def planned_for(planned: int | None, planners: int = 1) -> int | None:
    """Records planned for ``planners`` planners together, ``planned`` each (None:
    nothing planned, no mark)."""
    return None if planned is None else planned * planners


def mark(text: str, n: int, planned: int | None) -> str:
    """A figure computed from n records, followed by "(n of N)" when fewer than the N planned."""
    if planned is None or n >= planned:
        return text
    return f"{text} ({n} of {planned})"


def partial(records: list[dict], planned: int | None) -> str:
    """A figure title's note when its records are fewer than the ``planned``."""
    if planned is None or len(records) >= planned:
        return ""
    return f" ({len(records)} of {planned} records)"
