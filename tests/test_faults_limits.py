"""Limits before work, and messages (issue 10, reproductions 6-8).

Every size is refused in closed form before allocation or search, with one line
naming the field, the estimate and how to raise the limit; the estimates are
checked against the definitions they bound (tree sizes against the recursion,
digits against every integer the exact reference factors, memory against what
is allocated).  Each CLI call runs under a hang detector (HANG seconds).
"""

import json
import signal
import tracemalloc
from collections.abc import Iterator
from contextlib import contextmanager
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mabsense.cli import main
from mabsense.core import LimitError
from mabsense.fast.experiments.bench.exact import instance
from mabsense.fast.experiments.bench.faults import DECIMALS  # the 7-digit example
from mabsense.fast.model.problem import FactoredProblem
from mabsense.fast.search import pomcp
from mabsense.fast.search.limits import MAX_DEPTH, check_search, search_memory
from mabsense.fast.search.planners import POMCP, RTBSS, Exhaustive, plan
from mabsense.reference import exact
from mabsense.reference.limits import (
    belief_tree_size,
    exact_digits,
    exact_memory,
    exact_tree_size,
    monitoring_tree_size,
)
from mabsense.reference.problem_file import dump, load
from mabsense.reference.relaxations import bounds

EXAMPLE = Path(__file__).parent / "problems" / "two_cells_case1.json"
#: Seconds after which a CLI call counts as hung.
HANG = 120


@contextmanager
def hang_detector(seconds: int = HANG) -> Iterator[None]:
    def hung(signum: int, frame: object) -> None:
        raise TimeoutError(f"no answer within {seconds} s")

    previous = signal.signal(signal.SIGALRM, hung)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def cli(capsys: pytest.CaptureFixture, *argv: str) -> tuple[int, str]:
    """Exit code and stderr of one in-process CLI call (an argparse exit included)."""
    with hang_detector():
        try:
            code = main(list(argv))
        except SystemExit as exit_:
            code = exit_.code
    err = capsys.readouterr().err
    return code, err


def refused(capsys: pytest.CaptureFixture, *argv: str, field: str, says: str = "") -> str:
    code, err = cli(capsys, *argv)
    line = err.strip().splitlines()[-1] if err.strip() else ""
    assert code == 2, err
    assert "Traceback" not in err and "usage:" not in err
    assert len(line) < 300 and f"{field}" in line and says in line, line
    return line


@pytest.fixture(scope="module")
def decimals(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("dec") / "decimals.json"
    path.write_text(json.dumps(DECIMALS))
    return path


# -- the estimates against what they bound ------------------------------------------


def recursive_size(succ: list[list[int]], z: int, x: int, h: int) -> int:
    return 1 if h == 0 else 1 + sum(z * recursive_size(succ, z, y, h - 1) for y in succ[x])


@given(
    st.integers(1, 4).flatmap(
        lambda n: st.lists(
            st.lists(st.integers(0, n - 1), min_size=1, max_size=3), min_size=n, max_size=n
        )
    ),
    st.integers(1, 3),
    st.integers(0, 5),
    st.integers(1, 10**4),
)
def test_tree_size_matches_the_recursive_definition(
    succ: list[list[int]], z: int, horizon: int, cap: int
) -> None:
    exact_n = recursive_size(succ, z, 0, horizon)
    assert belief_tree_size(0, succ.__getitem__, z, horizon) == exact_n
    assert belief_tree_size(0, succ.__getitem__, z, horizon, cap) == min(exact_n, cap + 1)


def test_huge_horizons_are_counted_without_recursion() -> None:
    """Reproduction 6: the count was recursive (RecursionError at T=500, a hang at 1e9)."""
    spec = load(EXAMPLE)
    problem = spec.to_momdp()
    for horizon in (500, 10**9):
        assert exact_tree_size(problem, horizon, cap=200_000) == 200_001
        assert monitoring_tree_size(spec, horizon, cap=200_000) == 200_001
    for horizon in (1, 2, 3):
        assert monitoring_tree_size(spec, horizon) == exact_tree_size(problem, horizon)


def factored_digits(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """Digits of every integer whose logarithm the exact numbers take (each goes through
    the coprime basis of reference/exact.py)."""
    seen: list[int] = []
    original = exact.CoprimeBasis.decompose

    def spy(self: exact.CoprimeBasis, n: int) -> dict:
        seen.append(len(str(n)))
        return original(self, n)

    monkeypatch.setattr(exact.CoprimeBasis, "decompose", spy)
    return seen


@pytest.mark.parametrize(
    ("which", "horizon", "extra"),
    [
        ("example", 1, ()),
        ("example", 3, ()),
        ("example", 2, ("--lagrangian",)),
        ("decimals", 2, ()),
    ],
)
def test_digits_bound_holds(
    which: str,
    horizon: int,
    extra: tuple,
    decimals: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture,
) -> None:
    """D(T) of reference/limits.py bounds the digits of every integer factored."""
    path = EXAMPLE if which == "example" else decimals
    seen = factored_digits(monkeypatch)
    code, err = cli(capsys, "exact", str(path), "-T", str(horizon), "--json", *extra)
    assert code == 0, err
    bound = exact_digits(load(path), horizon).digits
    assert seen and max(seen) <= bound
    assert max(seen) >= bound - 3  # and it is not loose


def test_exact_memory_estimate_covers_a_run() -> None:
    spec = instance(2, 2, "same")
    horizon = 2
    nodes = monitoring_tree_size(spec, horizon)
    estimate = exact_memory(spec, nodes, exact_digits(spec, horizon).digits)
    tracemalloc.start()
    try:
        bounds(spec.to_momdp(), horizon=horizon)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak <= estimate


def test_search_memory_estimates_cover_the_arrays() -> None:
    problem = FactoredProblem.from_file(EXAMPLE)
    horizon, sims = 5, 300
    parts = search_memory(problem, POMCP(sims), horizon).parts
    model = problem.search_model(horizon)
    arrays = [getattr(model, f) for f in model._fields]
    assert sum(a.nbytes for a in arrays if isinstance(a, np.ndarray)) <= parts["reach tables"]
    tree = pomcp.new_tree(sims + 1, problem.actions.shape[1], problem.x0)
    assert sum(a.nbytes for a in tree) <= parts["POMCP tree"]


def test_depth_limit_of_the_recursive_searches() -> None:
    """A one-cell problem whose observations are certain: a path-shaped tree, the
    deepest recursion; T = MAX_DEPTH runs and T = MAX_DEPTH + 1 is refused."""
    path = FactoredProblem(
        prior=[0.0],
        sensed=[[0.0, 1.0]],
        rest=[[0.0, 1.0]],
        q_minus=0.0,
        q_plus=0.0,
        gamma=0.95,
        actions=[[0]],
        x0=0,
    )
    for settings in (Exhaustive(), RTBSS("none")):
        assert plan(settings, path, None, MAX_DEPTH).belief_nodes == MAX_DEPTH + 1
        with pytest.raises(LimitError, match=r"horizon: .* T <= 1000"):
            check_search(path, settings, MAX_DEPTH + 1, max_nodes=10**300)


# -- reproduction 6: limits checked after the work, or never ------------------------


@pytest.mark.parametrize(
    ("argv", "field", "says"),
    [
        (["exact", str(EXAMPLE), "-T", "500"], "horizon", "--max-nodes"),
        (["exact", str(EXAMPLE), "-T", "1000000000"], "horizon", "at least 10^"),
        (["plan", str(EXAMPLE), "-T", "1000", "--planner", "exhaustive"], "horizon", "--max-nodes"),
        (["plan", str(EXAMPLE), "-T", "1000000000", "--planner", "rtbss"], "horizon", "T <= 1000"),
        (["plan", str(EXAMPLE), "-T", "40", "--planner", "rtbss"], "horizon", "worst case"),
        (["plan", str(EXAMPLE), "-T", "1000000000", "--planner", "pomcp"], "horizon", "memory"),
        (
            ["plan", str(EXAMPLE), "-T", "4", "--planner", "pomcp", "--sims", "1000000000000"],
            "sims",
            "POMCP tree",
        ),
        (
            ["plan", str(EXAMPLE), "-T", "20", "--planner", "rtbss", "--max-nodes", "1e300"],
            "max-nodes",
            "expected an integer",
        ),
        (["reproduce", "--beliefs", "1000000000", "--results", "UNUSED"], "beliefs", "memory"),
    ],
    ids=lambda v: " ".join(v)[:60] if isinstance(v, list) else None,
)
def test_sizes_are_refused_before_work(
    argv: list[str], field: str, says: str, capsys: pytest.CaptureFixture, tmp_path: Path
) -> None:
    argv = [str(tmp_path / "r") if a == "UNUSED" else a for a in argv]
    refused(capsys, *argv, field=field, says=says)
    assert not (tmp_path / "r").exists()


def test_a_large_grid_is_refused_by_memory(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """Reproduction 6: a 100x100 grid made POMCP pass 4 GB (reach tables grow as M^2 T)."""
    data = json.loads(EXAMPLE.read_text())
    data.update(grid=[100, 100], prior="1/2", sensed={"p01": "1/5", "p11": "4/5"})
    path = tmp_path / "big.json"
    path.write_text(json.dumps(data))
    argv = ["plan", str(path), "-T", "4", "--planner", "pomcp", "--sims", "10"]
    refused(capsys, *argv, field="grid", says="reach tables")
    refused(capsys, *argv, "--max-memory", "1G", field="grid", says="limit 1.0 GiB")


def test_exact_on_short_decimals_is_answered_or_refused_at_once_with_the_reason(
    decimals: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    """Reproduction 7: 38 s at T=3, minutes at T=4, a hang for a prior of 1e-9999.

    The factored mode takes no prime factors (a coprime basis) and answers T = 3 and
    4 (its time is the ``faults`` benchmark's); the joint reference, which factors
    with sympy, refuses them by the digits bound with the reason."""
    for horizon in ("3", "4"):
        code, err = cli(capsys, "exact", str(decimals), "-T", horizon, "--json")
        assert code == 0, err
        line = refused(
            capsys, "exact", str(decimals), "-T", horizon, "--joint", field="horizon", says="digits"
        )
        assert "--max-digits" in line
    tiny = dict(DECIMALS, prior=["1e-9999", "1/2"])
    path = tmp_path / "tiny.json"
    path.write_text(json.dumps(tiny))
    refused(capsys, "exact", str(path), "-T", "1", field="horizon", says="10013 digits")
    refused(capsys, "exact", str(path), "-T", "1", "--joint", field="horizon", says="10013 digits")
    assert load(path).prior[0] == Fraction(1, 10**9999)  # read exactly, refused by size


def test_exact_work_and_joint_space_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    """A 3x3 Case 2 grid took minutes and 1.5 GB at T = 1 in the joint reference; 4x4 has
    too many joint values for it (the factored mode answers both)."""
    dump(instance(3, 3, "same"), tmp_path / "g33.json")
    g33 = ["exact", str(tmp_path / "g33.json"), "-T", "1"]
    refused(capsys, *g33, "--joint", field="horizon", says="--max-work")
    dump(instance(4, 4, "stationary"), tmp_path / "g44.json")
    g44 = ["exact", str(tmp_path / "g44.json"), "-T", "1"]
    refused(capsys, *g44, "--joint", field="graph", says="12 cells")
    for argv in (g33, g44):
        code, err = cli(capsys, *argv, "--json")
        assert code == 0, err


def test_output_paths_are_checked_before_the_work(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    """Reproduction 6: --tree, --reports or --out on an unwritable path failed after the work."""
    afile = tmp_path / "file"
    afile.write_text("x")
    tree = ["plan", str(EXAMPLE), "-T", "2", "--planner", "rtbss"]
    refused(capsys, *tree, "--tree", str(tmp_path / "no" / "t.graphml"), field="--tree")
    refused(capsys, *tree, "--tree", str(afile / "t.graphml"), field="--tree", says="is a file")
    refused(capsys, *tree, "--tree", str(tmp_path), field="--tree", says="is a folder")
    refused(capsys, "theory", "--out", str(afile / "t.md"), field="--out")
    repro = ["reproduce", "--beliefs", "1", "--horizons", "1", "--results", str(tmp_path / "r")]
    refused(capsys, *repro, "--reports", str(afile / "rep"), field="--reports")


# -- reproduction 8: messages ---------------------------------------------------------


@pytest.mark.parametrize(
    ("argv", "field"),
    [
        (["reproduce", "--horizons=--"], "--horizons"),
        (["reproduce", "--seed", "-1"], "--seed"),
        (["theory", "--seed", "-1"], "--seed"),
        (["plan", str(EXAMPLE), "-T", "2", "--planner", "pomcp", "--seed", "-1"], "--seed"),
        (["plan", str(EXAMPLE), "-T", "2", "--planner", "pomcp", "--sims", "1e30"], "--sims"),
        (["reproduce", "--horizons", "3-1"], "--horizons"),
        (["reproduce", "--wait", "nan"], "--wait"),
        (["plan", str(EXAMPLE), "-T", "2", "--planner", "nonsense"], "--planner"),
        (["exact"], "required"),
        (["nosuchcommand"], "invalid choice"),
        (["bench", "--fast", "nosuchkind"], "--fast"),
        (["exact", str(EXAMPLE), "-T", "9" * 5000], "--horizon"),
    ],
)
def test_bad_options_are_one_line_naming_the_field(
    argv: list[str], field: str, capsys: pytest.CaptureFixture
) -> None:
    refused(capsys, *argv, field=field)


def test_long_values_give_short_messages(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    data = json.loads(EXAMPLE.read_text())
    for key, value in (
        ("x" * 100_000, 1),
        ("domain", "d" * 100_000),
        ("unsensed", "u" * 100_000),
        ("q_minus", "0." + "1" * 100_000),
        ("x0", 10**4000),
        ("gamma", "1" * 3000 + "/2"),
    ):
        path = tmp_path / "long.json"
        path.write_text(json.dumps({**data, key: value}))
        refused(capsys, "exact", str(path), "-T", "1", field="")
    refused(capsys, "exact", str(tmp_path / ("n" * 250)), "-T", "1", field="file")


def test_a_utf8_byte_order_mark_is_read(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    path = tmp_path / "bom.json"
    path.write_bytes(b"\xef\xbb\xbf" + EXAMPLE.read_bytes())
    assert load(path) == load(EXAMPLE)
    assert cli(capsys, "exact", str(path), "-T", "1")[0] == 0
    assert cli(capsys, "plan", str(path), "-T", "2", "--planner", "exhaustive")[0] == 0


def test_oversized_and_endless_files_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    big = tmp_path / "big.json"
    with big.open("wb") as f:
        f.truncate(17 * 2**20)
    refused(capsys, "exact", str(big), "-T", "1", field="file", says="MAX_FILE_BYTES")
    refused(capsys, "exact", "/dev/zero", "-T", "1", field="file", says="MAX_FILE_BYTES")


@pytest.mark.parametrize("planner", ["exhaustive", "rtbss", "pomcp"])
def test_tree_exports_are_sized_before_they_are_built(
    planner: str, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    """Exhaustive search and POMCP by their bound, RTBSS by a first search."""
    out = tmp_path / "t.graphml"
    argv = ["plan", str(EXAMPLE), "-T", "3", "--planner", planner, "--tree", str(out)]
    refused(capsys, *argv, "--max-memory", "10K", field="tree", says="limit 10.0 KiB")
    assert not out.exists()
    assert cli(capsys, *argv)[0] == 0
    assert out.stat().st_size > 0
