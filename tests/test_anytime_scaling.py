"""The scaling report (fast/experiments/reports/scaling.py): its rules on a tiny plan."""

from __future__ import annotations

from pathlib import Path

import pytest

from mabsense.fast.experiments.reports import scaling
from mabsense.fast.experiments.reports.scaling import Cell, ScalingPlan
from mabsense.fast.search.planners import Decision

#: Minutes rather than seconds: outside the quick suite (pytest -m "not slow"); CI runs it.
pytestmark = pytest.mark.slow

TINY = ScalingPlan(grids=(3,), horizons=(2, 3, 4), beliefs=2, budget=0.5, seed=1)


def decision(seconds: float, nodes: int = 10, stopped: str | None = None) -> Decision:
    stats = {} if stopped is None else {"stopped": stopped}
    return Decision(0, 0.0, {}, nodes, nodes, seconds, stats=stats)


def test_report_on_a_tiny_plan(tmp_path: Path) -> None:
    path = scaling.write_scaling_report(tmp_path, full=False, command="tiny", plan_=TINY)
    text = path.read_text()
    for name in scaling.PLANNERS:
        assert f"| {name} " in text
    assert "`tiny`" in text and "## 3 x 3" in text
    assert (tmp_path / scaling.TIME_FIGURE).stat().st_size > 0
    assert (tmp_path / scaling.NODES_FIGURE).stat().st_size > 0


def test_growth_rate_and_prediction() -> None:
    cells = {t: Cell([decision(1e-3 * 3.0 ** (t - 2), 10 * 2**t)]) for t in (2, 3, 4)}
    assert scaling.growth_rate(cells, lambda c: c.seconds) == pyapprox(3.0)
    assert scaling.growth_rate(cells, lambda c: c.nodes) == pyapprox(2.0)
    assert scaling._predicted(cells, 6) == pyapprox(9e-3 * 9.0)
    assert scaling._predicted({}, 2) == 0.0


def test_largest_exact() -> None:
    cells = {
        2: Cell([decision(0.1, stopped="closed")]),
        3: Cell([decision(0.5, stopped="closed"), decision(0.2, stopped="time_limit")]),
        4: Cell([], "predicted over budget"),
    }
    assert scaling.largest_exact("anytime gap 0", cells) == 2
    assert scaling.largest_exact("rtbss whittle-k", cells) == 3
    assert scaling.largest_exact("exhaustive", {2: Cell([decision(1.5)])}) is None


def pyapprox(value: float) -> object:
    import pytest

    return pytest.approx(value, rel=1e-9)
