"""The closed-form size estimates of reference/limits.py on n-state cells and |Z|-ary sensors.

The tree sizes count |Z| branches per action, the kernel entries count the entries of the
joint kernels actually built, and the digits bound D(T) (with per-cell denominators of the
prior, the chains and the likelihood) bounds every integer the exact numbers take the
logarithm of (as tests/test_faults_limits.py checks for binary cells).
"""

from pathlib import Path

import pytest
from hypothesis import given, settings

from mabsense.cli import main
from mabsense.reference import exact
from mabsense.reference.domains import Monitoring
from mabsense.reference.limits import (
    exact_digits,
    exact_tree_size,
    kernel_entries,
    monitoring_tree_size,
)
from mabsense.reference.problem_file import load
from mabsense.testing.strategies import cell_problems

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@settings(max_examples=20, deadline=None)
@given(cell_problems(max_joint=48))
def test_tree_sizes_and_kernel_entries_match_the_joint_model(spec: Monitoring) -> None:
    problem = spec.to_momdp()
    for horizon in (1, 2, 3):
        assert monitoring_tree_size(spec, horizon) == exact_tree_size(problem, horizon)
    built = [sum(len(row) for row in problem.transition[a]) for a in range(spec.cells)]
    assert all(n <= k for n, k in zip(built, kernel_entries(spec), strict=True))


@pytest.mark.parametrize(
    ("name", "horizon"), [("fire_3x3.json", 2), ("classes_per_cell_sensors.json", 3)]
)
def test_digits_bound_holds(
    name: str, horizon: int, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    """D(T) bounds the digits of every integer whose logarithm an exact value takes."""
    seen: list[int] = []
    original = exact.CoprimeBasis.decompose

    def spy(self: exact.CoprimeBasis, n: int) -> dict:
        seen.append(len(str(n)))
        return original(self, n)

    monkeypatch.setattr(exact.CoprimeBasis, "decompose", spy)
    path = EXAMPLES / name
    assert main(["exact", str(path), "-T", str(horizon), "--json", "--lagrangian"]) == 0
    capsys.readouterr()
    assert seen and max(seen) <= exact_digits(load(path), horizon).digits


def test_joint_mode_refuses_large_joint_spaces_in_one_line(capsys: pytest.CaptureFixture) -> None:
    assert main(["exact", str(EXAMPLES / "fire_3x3.json"), "-T", "2", "--joint"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "9 cells give 19683 joint values" in err[0]
