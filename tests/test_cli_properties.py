"""Random argument vectors for every subcommand: exit code 0 or 2, never 1 (issue 10).

Each vector mixes good and bad values of the subcommand's options (numbers out of
range, huge, negative or not numbers; missing, damaged, foreign or unwritable
paths; ``--option=--``; files with a BOM).  Whatever the mix, the CLI answers with
exit code 0 (it ran) or 2 (bad input, one line under 300 characters, no
traceback), within HANG seconds (an alarm fails the example if not).  The
vectors are kept cheap: tiny problems, small horizons, one or two beliefs; a
vector that would start an expensive valid run (the benchmarks, the full theory
check) always carries at least one bad value.  Runs in-process (``main``).
"""

import json
import signal
import sqlite3
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mabsense.cli import main
from mabsense.options import EXIT_BAD_INPUT

EXAMPLE = Path(__file__).parent / "problems" / "two_cells_case1.json"
#: Seconds after which one CLI call counts as hung.
HANG = 120
NUMBERS = ["1", "2", "0", "-1", "x", "1e30", "", "1000000000", "99999999999999999999", "2.5"]


@pytest.fixture(scope="module")
def paths(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    """Named paths, good and bad, shared by the examples."""
    root = tmp_path_factory.mktemp("argv")
    bom = root / "bom.json"
    bom.write_bytes(b"\xef\xbb\xbf" + EXAMPLE.read_bytes())
    decimals = json.loads(EXAMPLE.read_text())
    decimals.update(prior=[0.1234567, 0.7654321], q_minus=0.0512345)
    (root / "decimals.json").write_text(json.dumps(decimals))
    (root / "garbage.json").write_bytes(b"\x00\xff garbage")
    (root / "afile").write_text("not a folder")
    foreign = root / "foreign"
    foreign.mkdir()
    db = sqlite3.connect(foreign / "results.sqlite")
    db.execute("CREATE TABLE t (x)")
    db.commit()
    db.close()
    return {
        "example": str(EXAMPLE),
        "bom": str(bom),
        "decimals": str(root / "decimals.json"),
        "garbage": str(root / "garbage.json"),
        "missing": str(root / "missing.json"),
        "folder": str(root),
        "afile": str(root / "afile"),
        "under-a-file": str(root / "afile" / "x"),
        "foreign": str(foreign),
        "results": str(root / "results"),
        "results2": str(root / "results2"),
        "tree": str(root / "tree.graphml"),
        "out": str(root / "out" / "theory.md"),
    }


@contextmanager
def hang_detector() -> Iterator[None]:
    def hung(signum: int, frame: object) -> None:
        raise TimeoutError(f"no answer within {HANG} s")

    previous = signal.signal(signal.SIGALRM, hung)
    signal.alarm(HANG)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def check(argv: list[str], capsys: pytest.CaptureFixture) -> int:
    capsys.readouterr()
    with hang_detector():
        try:
            code = main(argv)
        except SystemExit as exit_:
            code = exit_.code
    err = capsys.readouterr().err
    assert code in (0, EXIT_BAD_INPUT), (argv, code, err)
    assert "Traceback" not in err, (argv, err)
    if code == EXIT_BAD_INPUT:
        line = err.strip().splitlines()[-1]
        assert len(line) < 300 and ": error: " in line, (argv, line)
    return code


def options(draw: st.DrawFn, atoms: dict[str, list[str]], flags: list[str] = ()) -> list[str]:
    """Some of ``atoms`` (option -> candidate values) with drawn values, and some flags."""
    argv: list[str] = []
    for option in draw(st.lists(st.sampled_from(sorted(atoms)), unique=True, max_size=5)):
        value = draw(st.sampled_from(atoms[option]))
        if draw(st.booleans()):
            argv += [option, value]
        else:
            argv.append(f"{option}={value}")
    argv += draw(st.lists(st.sampled_from(list(flags)), unique=True, max_size=2)) if flags else []
    return argv


def path_of(paths: dict[str, str], *names: str) -> st.SearchStrategy[str]:
    return st.sampled_from([paths[n] for n in names])


QUICK = settings(
    max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)


@QUICK
@given(data=st.data())
def test_exact(data: st.DataObject, paths: dict[str, str], capsys: pytest.CaptureFixture) -> None:
    problem = data.draw(
        path_of(paths, "example", "bom", "decimals", "garbage", "missing", "folder")
    )
    horizon = data.draw(st.sampled_from(["1", "2", "3", "0", "-1", "x", "500", "1000000000", "--"]))
    argv = ["exact", problem, "-T", horizon]
    argv += data.draw(
        st.composite(
            lambda draw: options(
                draw,
                {
                    "--max-nodes": ["1", "100", "0", "x"],
                    "--max-digits": ["1", "40", "0", "x"],
                    "--max-work": ["1", "1000", "x"],
                    "--max-memory": ["1", "1K", "2G", "x", "-1G"],
                },
                ["--json", "--lagrangian"],
            )
        )()
    )
    check(argv, capsys)


@QUICK
@given(data=st.data())
def test_plan(data: st.DataObject, paths: dict[str, str], capsys: pytest.CaptureFixture) -> None:
    problem = data.draw(path_of(paths, "example", "bom", "garbage", "missing"))
    horizon = data.draw(st.sampled_from(["1", "2", "3", "0", "x", "1000", "1000000000"]))
    planner = data.draw(st.sampled_from(["exhaustive", "rtbss", "pomcp", "greedy"]))
    argv = ["plan", problem, "-T", horizon, "--planner", planner]
    argv += data.draw(
        st.composite(
            lambda draw: options(
                draw,
                {
                    "--bound": ["none", "pk", "whittle-k", "gittins"],
                    "--sims": ["1", "50", "0", "1e30", "1000000000000"],
                    "--seed": ["0", "7", "-1", "x", "99999999999999999999"],
                    "--tree": [paths["tree"], paths["under-a-file"], paths["folder"]],
                    "--max-nodes": ["1", "1000", "x"],
                    "--max-memory": ["1K", "2G", "x"],
                },
                ["--json"],
            )
        )()
    )
    check(argv, capsys)


@settings(
    max_examples=8, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.data())
def test_reproduce_and_report(
    data: st.DataObject, paths: dict[str, str], capsys: pytest.CaptureFixture
) -> None:
    results = data.draw(path_of(paths, "results", "results2", "afile", "foreign"))
    argv = ["reproduce", "--quiet", "--results", results]
    argv += data.draw(
        st.composite(
            lambda draw: options(
                draw,
                {
                    "--case": ["1", "2", "all", "3"],
                    "--seed": ["0", "1", "-1", "x"],
                    "--workers": ["1", "2", "0", "x"],
                    "--reports": [paths["under-a-file"], paths["folder"] + "/rep"],
                    "--max-nodes": ["10", "x"],
                    "--max-memory": ["1K", "x", "4G"],
                    "--wait": ["0", "nan", "-1", "0.5"],
                },
            )
        )()
    )
    beliefs = data.draw(st.sampled_from(["1", "2", "0", "x", "1000000000"]))
    horizons = data.draw(st.sampled_from(["1", "1-2", "2,2", "0-2", "3-1", "--", "1-100000"]))
    argv += ["--beliefs", beliefs, f"--horizons={horizons}"]
    check(argv, capsys)
    report = ["report", "--results", results]
    if data.draw(st.booleans()):
        report += ["--reports", data.draw(path_of(paths, "under-a-file", "folder"))]
    check(report, capsys)


@settings(
    max_examples=8, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.data())
def test_theory_and_bench_with_a_bad_value(
    data: st.DataObject, paths: dict[str, str], capsys: pytest.CaptureFixture
) -> None:
    """Valid ``theory`` and ``bench`` runs take minutes: each vector has one bad value
    (a valid one-instance theory run is the last example, below)."""
    bad_theory = {
        "--instances": ["0", "-3", "x", "1e3"],
        "--seed": ["-1", "x"],
        "--out": [paths["under-a-file"], paths["folder"]],
        "--counterexamples": [paths["afile"]],
    }
    bad_bench = {"--fast": ["nosuchkind"], "--beliefs": ["0", "x", "1000000000000"]}
    command, bad = data.draw(st.sampled_from([("theory", bad_theory), ("bench", bad_bench)]))
    option = data.draw(st.sampled_from(sorted(bad)))
    argv = [command, option, data.draw(st.sampled_from(bad[option]))]
    if command == "theory" and option != "--out":
        argv += ["--out", paths["out"]]  # never the repository's reports/theory.md
    if command == "theory":
        unused = option == "--counterexamples"  # --no-store would make the bad value unused
        argv += (
            ["--quiet", "--no-store"] if data.draw(st.booleans()) and not unused else ["--quiet"]
        )
    else:
        extra = [[], ["--exact"]] + ([["--fast", "warmup"]] if option != "--fast" else [])
        argv += data.draw(st.sampled_from(extra))  # a second --fast would replace the first
    assert check(argv, capsys) == EXIT_BAD_INPUT


def test_theory_one_instance(paths: dict[str, str], capsys: pytest.CaptureFixture) -> None:
    argv = ["theory", "--instances", "1", "--quiet", "--out", paths["out"], "--no-store"]
    assert check(argv, capsys) == 0


@settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    argv=st.lists(
        st.sampled_from(
            ["exact", "plan", "reproduce", "report", "theory", "bench", "--help", "-T", "--x=--"]
        )
        | st.text(max_size=12),
        max_size=4,
    )
)
def test_garbage_argument_vectors(argv: list[str], capsys: pytest.CaptureFixture) -> None:
    """Words in any order: the parser refuses them in one line (or prints help)."""
    if argv[:1] and argv[0] in ("theory", "bench") and not set(argv[1:]) & {"--help", "-h"}:
        argv = [*argv, "--no-such-option"]  # never start a long valid run
    if argv[:1] in (["reproduce"], ["report"]):
        argv = [*argv, "--results", "/proc/mabsense-test"]
    check(argv, capsys)
