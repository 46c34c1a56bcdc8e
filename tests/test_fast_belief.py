"""Factored beliefs against the exact joint belief; MI against the exact reward."""

import math
from fractions import Fraction as F

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mabsense.fast.model import belief as fb
from mabsense.fast.model.information import mutual_information
from mabsense.fast.model.problem import FactoredProblem
from mabsense.reference import belief as rb
from mabsense.reference.domains import Monitoring, grid_graph
from mabsense.reference.information import mutual_information as exact_mi
from mabsense.testing.strategies import monitoring_problems


def h(p: float) -> float:
    return -p * math.log(p) - (1 - p) * math.log(1 - p)


def test_one_cell_one_step_by_hand() -> None:
    """s = 1/2, q = 1/10: p(z = 1) = 1/2, I = ln 2 - h(1/10); posterior 9/10 or 1/10."""
    spec = Monitoring.from_graph(
        grid_graph(1, 1),
        x0=0,
        prior=[F(1, 2)],
        sensed=[(F(1, 5), F(4, 5))],
        q_minus=F(1, 10),
        q_plus=F(1, 10),
    )
    fp = FactoredProblem.from_monitoring(spec)
    b = fb.initial_belief(fp)
    assert fb.predict(fp, b, 0).tolist() == [0.5]
    assert fb.observation_probabilities(fp, b, 0).tolist() == pytest.approx([0.5, 0.5])
    assert mutual_information(fp, b, 0) == pytest.approx(math.log(2) - h(0.1), abs=1e-15)
    assert fb.update(fp, b, 0, 1).p.tolist() == pytest.approx([0.9])
    assert fb.update(fp, b, 0, 0).p.tolist() == pytest.approx([0.1])


def test_unsensed_cells_move_by_their_rest_chain() -> None:
    spec = Monitoring.from_graph(
        grid_graph(2, 1),
        x0=0,
        prior=[F(1, 2), F(1, 4)],
        sensed=[(F(1, 5), F(4, 5))] * 2,
        unsensed="same",
    )
    fp = FactoredProblem.from_monitoring(spec)
    child = fb.update(fp, fb.initial_belief(fp), 0, 1)
    assert child.x == 0
    assert child.p[1] == pytest.approx(0.75 * 0.2 + 0.25 * 0.8)


def test_a_zero_probability_observation_is_refused() -> None:
    spec = Monitoring.from_graph(
        grid_graph(1, 1), x0=0, prior=[F(0)], sensed=[(F(0), F(1))], q_minus=F(0)
    )
    fp = FactoredProblem.from_monitoring(spec)
    b = fb.initial_belief(fp)
    assert [z for z, _, _ in fb.successors(fp, b, 0)] == [0]
    with pytest.raises(fb.ZeroProbabilityObservation, match="z=1 has probability 0"):
        fb.update(fp, b, 0, 1)


def test_bad_beliefs_and_actions() -> None:
    fp = FactoredProblem.from_monitoring(
        Monitoring.from_graph(
            grid_graph(3, 1), x0=0, prior=[F(1, 2)] * 3, sensed=[(F(1, 5), F(4, 5))] * 3
        )
    )
    with pytest.raises(ValueError, match="marginals must be finite"):
        fb.Belief(0, [0.5, float("nan"), 0.5])
    with pytest.raises(ValueError, match="2 marginals, the problem has 3"):
        fb.predict(fp, fb.Belief(0, [0.5, 0.5]), 0)
    with pytest.raises(ValueError, match="not in A"):
        fb.predict(fp, fb.Belief(0, [0.5] * 3), 2)


def exact_marginals(belief: rb.Belief) -> list[float]:
    return fb.from_reference(belief).p.tolist()


@settings(max_examples=30, deadline=None)
@given(monitoring_problems(cells=(1, 4)), st.lists(st.integers(0, 7), min_size=3, max_size=3))
def test_factored_filter_tracks_the_exact_joint_filter(spec: Monitoring, picks: list[int]) -> None:
    """Along a random history: marginals, p(z | b, a) and MI agree with the reference."""
    momdp, fp = spec.to_momdp(), FactoredProblem.from_monitoring(spec)
    exact, fast = rb.initial_belief(momdp), fb.initial_belief(fp)
    for pick in picks:
        actions = spec.actions(exact.x)
        a = actions[pick % len(actions)]
        assert mutual_information(fp, fast, a) == pytest.approx(
            float(exact_mi(momdp, exact, a)), abs=1e-12
        )
        etas = [float(e) for e in rb.observation_probabilities(momdp, exact, a)]
        assert fb.observation_probabilities(fp, fast, a).tolist() == pytest.approx(etas, abs=1e-12)
        exact_children = rb.successors(momdp, exact, a)
        fast_children = fb.successors(fp, fast, a)
        assert [z for z, _, _ in fast_children] == [z for z, _, _ in exact_children]
        z, _, exact = exact_children[pick % len(exact_children)]
        fast = dict((z2, child) for z2, _, child in fast_children)[z]
        assert fast.x == exact.x
        assert fast.p.tolist() == pytest.approx(exact_marginals(exact), abs=1e-12)


def test_lazy_rest_powers_equal_step_by_step_prediction() -> None:
    """rest_power[i, n] is r_i applied n times to 0 and to 1 (the O(1) lazy advance)."""
    spec = Monitoring.from_graph(
        grid_graph(2, 1),
        x0=0,
        prior=[F(1, 3), F(2, 3)],
        sensed=[(F(1, 5), F(4, 5)), (F(1, 10), F(1, 2))],
        unsensed="same",
    )
    fp = FactoredProblem.from_monitoring(spec)
    power = fp.search_model(5).rest_power
    for i in range(2):
        p01, p11 = fp.rest[i]
        for start in (0.0, 1.0, 0.3):
            q = start
            for n in range(6):
                lazy = (1 - start) * power[i, n, 0] + start * power[i, n, 1]
                assert lazy == pytest.approx(q, abs=1e-15)
                q = (1 - q) * p01 + q * p11
    assert np.array_equal(
        FactoredProblem.from_monitoring(
            Monitoring.from_graph(
                grid_graph(2, 1), x0=0, prior=[F(1, 3)] * 2, sensed=[(F(1, 5), F(4, 5))] * 2
            )
        )
        .search_model(3)
        .rest_power[:, :, 1],
        np.ones((2, 4)),
    )
