"""The planner and bound registries (fast/search/registry.py, fast/search/bound_registry.py).

* ``test_every_registered_planner_keeps_the_protocol``: ``check_planner`` on every variant
  ``warm_up`` runs of every registered planner, on small named cases.
* A planner defined here, outside the package ("always the first action of A(x)"), is
  registered through the public API and runs through ``mabsense.plan``, the closed loop,
  and, as an entry point of a throw-away distribution on PYTHONPATH, through
  ``mabsense plan --planner first`` and ``mabsense simulate --planner first`` in
  subprocesses, its own flag included.
* The registry's errors: a name or settings class registered twice, an entry point that
  fails to load, an unknown planner or label, malformed entries, a flag read two ways.
* Labels read back as the same settings and sort in the reports' order; every list of
  planners or bounds (the CLIs, the experiments, the reports) is the registry's.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from dataclasses import dataclass
from pathlib import Path

import pytest

import mabsense
from mabsense.cli import _parser
from mabsense.fast.experiments.reports.sections import BOUND_NAMES
from mabsense.fast.experiments.runs import plan as experiment_plan
from mabsense.fast.model.problem import FactoredProblem
from mabsense.fast.search import bounds, index
from mabsense.fast.search.bound_registry import BOUND_CODES, BOUNDS, VALID_BOUNDS, bound_named
from mabsense.fast.search.cli import planner_flags
from mabsense.fast.search.decision import Decision
from mabsense.fast.search.registry import (
    Option,
    PlannerEntry,
    RegistryError,
    entry_for,
    label_order,
    option,
    planner_entry,
    planner_label,
    register_planner,
    registered_planners,
    settings_for_label,
    unregister_planner,
)
from mabsense.fast.search.search_bounds import search_bounds
from mabsense.fast.search.settings import POMCP, RTBSS, Anytime
from mabsense.fast.search.whittle import WhittleState
from mabsense.options import nonnegative_int
from tests.cases import CASES

ROOT = Path(__file__).resolve().parents[1]
PROBLEM = ROOT / "tests" / "problems" / "two_cells_case1.json"
BUILTIN = ("exhaustive", "rtbss", "pomcp", "anytime", "index", "greedy", "random")


@dataclass(frozen=True)
class First:
    """Always the first action of A(x) (or the one ``skip`` places later, mod |A(x)|).

    Attributes:
        skip: actions of A(x) to pass over, default 0.
    """

    skip: int = option(0, flag="--skip", type=nonnegative_int, help="actions to pass over (0)")

    def search(
        self, problem: FactoredProblem, belief: object, horizon: int, *, rng: object, tree: bool
    ) -> Decision:
        actions = problem.action_set(belief.x)
        action = actions[self.skip % len(actions)]
        return Decision(action, 0.0, {action: 0.0}, 1, 1, 0.0)


FIRST = PlannerEntry("first", First, "the first action of A(x)")


@pytest.fixture
def first() -> PlannerEntry:
    """The test's planner, registered in this process for one test."""
    entry = mabsense.register_planner(FIRST)
    yield entry
    mabsense.unregister_planner("first")


def _problem(name: str = "2x2-case1") -> FactoredProblem:
    return FactoredProblem.from_monitoring(CASES[name])


# -- every planner keeps the protocol ---------------------------------------------------


@pytest.mark.parametrize("name", BUILTIN)
@pytest.mark.parametrize("case", ["2x2-case1", "3x1-own-chains"])
def test_every_registered_planner_keeps_the_protocol(name: str, case: str) -> None:
    problem = _problem(case)
    entry = planner_entry(name)
    for settings in entry.warm_settings(None):
        for horizon in (1, 3):
            d = mabsense.check_planner(settings, problem, None, horizon, seed=3)
            assert d.action in problem.action_set(problem.x0)


def test_check_planner_catches_a_broken_planner(first: PlannerEntry) -> None:
    """An action outside A(x) is reported, naming the planner."""
    problem = _problem()

    @dataclass(frozen=True)
    class Outside:
        def search(self, problem, belief, horizon, *, rng, tree) -> Decision:
            return Decision(problem.cells, 0.0, {}, 1, 1, 0.0)

    register_planner(PlannerEntry("outside", Outside, "an action outside A(x)"))
    try:
        with pytest.raises(AssertionError, match=r"planner outside: action 4 is not in A\(x\)"):
            mabsense.check_planner(Outside(), problem)
    finally:
        unregister_planner("outside")
    assert mabsense.check_planner(First(), problem).action == problem.action_set(problem.x0)[0]


# -- a planner from outside the package -------------------------------------------------


def test_the_outside_planner_plans_and_runs_the_closed_loop(first: PlannerEntry) -> None:
    problem = _problem("3x1-own-chains")
    belief = problem.initial_belief()
    assert mabsense.registered_planners()[-1] is first
    d = mabsense.plan(First(), problem, belief, 3)
    assert d.action == problem.action_set(belief.x)[0]
    assert (
        mabsense.plan(First(skip=1), problem, belief, 3).action == problem.action_set(belief.x)[1]
    )
    mission = mabsense.simulate(First(), problem, steps=6, horizon=2, rng=5)
    assert mission.planner == "first-0"
    for t in range(mission.steps):
        assert mission.action[t] == problem.action_set(int(mission.x[t]))[0]
    assert mabsense.planner_label(First(skip=2)) == "first-2"
    assert settings_for_label("first-2") == First(skip=2)


PLUGIN = '''
"""A mabsense planner plugin outside the package (tests/test_registry.py)."""
from dataclasses import dataclass

from mabsense.fast.search.decision import Decision
from mabsense.fast.search.registry import PlannerEntry, option
from mabsense.options import nonnegative_int


@dataclass(frozen=True)
class First:
    skip: int = option(0, flag="--skip", type=nonnegative_int, help="actions to pass over (0)")

    def search(self, problem, belief, horizon, *, rng, tree):
        actions = problem.action_set(belief.x)
        action = actions[self.skip % len(actions)]
        return Decision(action, 0.0, {action: 0.0}, 1, 1, 0.0)


ENTRY = PlannerEntry("first", First, "the first action of A(x)")
'''


def _distribution(folder: Path, name: str, points: str, module: str = "") -> dict[str, str]:
    """A throw-away installed distribution in ``folder`` (a ``*.dist-info`` with its entry
    points, and the plugin module): importlib.metadata finds it on PYTHONPATH."""
    info = folder / f"{name}-0.1.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[mabsense.planners]\n{points}\n")
    if module:
        (folder / f"{name}.py").write_text(textwrap.dedent(module))
    return {"PYTHONPATH": str(folder), "PATH": "/usr/bin:/bin", "HOME": str(folder)}


def _run(argv: list[str], env: dict[str, str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "mabsense", *argv],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )


def test_the_outside_planner_runs_from_the_command_line(tmp_path: Path) -> None:
    env = _distribution(tmp_path / "site", "first_plugin", "first = first_plugin:ENTRY", PLUGIN)
    path = str(PROBLEM)
    problem = FactoredProblem.from_file(PROBLEM)
    actions = problem.action_set(problem.x0)
    done = _run(["plan", path, "-T", "2", "--planner", "first", "--json"], env, tmp_path)
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout)
    assert (out["action"], out["planner"], out["settings"]) == (actions[0], "first", {"skip": 0})
    argv = ["plan", path, "-T", "2", "--planner", "first", "--skip", "1", "--json"]
    done = _run(argv, env, tmp_path)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["action"] == actions[1]
    done = _run(["plan", path, "-T", "2", "--planner", "rtbss", "--skip", "1"], env, tmp_path)
    assert done.returncode == 2
    assert "--skip applies to --planner first, not rtbss" in done.stderr
    argv = ["simulate", path, "-T", "1", "--steps", "3", "--planner", "first", "--json"]
    argv += ["--quiet", "--results", str(tmp_path / "results")]
    done = _run(argv, env, tmp_path)
    assert done.returncode == 0, done.stderr
    (episode,) = json.loads(done.stdout)["episodes"]
    assert episode["planner"] == "first-0"
    assert len(episode["steps"]) == 3


def test_a_plugin_that_fails_to_load_is_named_in_one_line(tmp_path: Path) -> None:
    env = _distribution(tmp_path / "site", "broken_plugin", "broken = no_such_module:ENTRY")
    done = _run(["plan", str(PROBLEM), "-T", "1", "--planner", "exhaustive"], env, tmp_path)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert "entry point 'broken' (no_such_module:ENTRY)" in lines[0]
    assert "failed to load: ModuleNotFoundError" in lines[0]


# -- the registry's errors ----------------------------------------------------------------


def test_a_name_or_settings_class_registered_twice_is_refused(first: PlannerEntry) -> None:
    with pytest.raises(RegistryError, match="planner 'first' is registered twice"):
        register_planner(FIRST)
    with pytest.raises(RegistryError, match="First is registered twice, as 'first' and 'again'"):
        register_planner(PlannerEntry("again", First, "the same class"))
    with pytest.raises(RegistryError, match="planner 'rtbss' is registered twice"):
        register_planner(PlannerEntry("rtbss", type("X", (First,), {}), "a clash"))


def test_unknown_planners_and_labels_list_the_known_ones() -> None:
    with pytest.raises(RegistryError, match="unknown planner 'nonsense'; known: exhaustive, rtbss"):
        planner_entry("nonsense")
    with pytest.raises(RegistryError, match="unknown planner label 'nonsense-3'"):
        settings_for_label("nonsense-3")
    with pytest.raises(RegistryError, match="planner label 'rtbss-gittins'"):
        settings_for_label("rtbss-gittins")
    with pytest.raises(ValueError, match="settings: expected one of Exhaustive, RTBSS"):
        mabsense.plan(First(), _problem(), None, 2)
    with pytest.raises(ValueError, match="settings: expected one of"):
        entry_for("rtbss")
    with pytest.raises(ValueError, match="Random needs rng"):
        mabsense.plan(mabsense.Random(), _problem(), None, 2)


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: PlannerEntry("First", First, "s"), "planner name: expected lower-case"),
        (lambda: PlannerEntry("fir-st", First, "s"), "planner name"),
        (lambda: PlannerEntry("x", dataclass(type("X", (), {"search": 0})), "s"), "frozen"),
        (lambda: PlannerEntry("x", dataclass(frozen=True)(type("X", (), {})), "s"), "no search"),
        (
            lambda: PlannerEntry("x", First, "s", command_options=(Option("--y", "h", field="y"),)),
            "--y sets a field",
        ),
        (
            lambda: PlannerEntry("x", First, "s", command_options=(Option("-y", "h"),)),
            "must start with --",
        ),
    ],
)
def test_malformed_entries_are_refused(make: object, message: str) -> None:
    with pytest.raises(RegistryError, match=message):
        make()


def test_a_flag_shared_by_two_planners_must_read_its_value_alike() -> None:
    @dataclass(frozen=True)
    class Many:
        sims: str = option("a", flag="--sims", help="a string, unlike POMCP's")

        def search(self, problem, belief, horizon, *, rng, tree) -> Decision:
            raise AssertionError("never run")

    with pytest.raises(RegistryError, match="--sims reads its value differently"):
        register_planner(PlannerEntry("many", Many, "a clash of flags"))
    assert "many" not in [e.name for e in registered_planners()]


# -- labels and the lists that read the registry ------------------------------------------


@pytest.mark.parametrize(
    ("settings", "label"),
    [
        (RTBSS(), "rtbss-whittle-k"),
        (RTBSS("pk", "none"), "rtbss-pk-lower=none"),
        (POMCP(100, rollout="greedy"), "pomcp-100-rollout=greedy"),
        (POMCP(10, exploration=0.5), "pomcp-10-exploration=0.5"),
        (
            Anytime(relative_gap=0.01, time_limit=0.25),
            "anytime-whittle-k-relative_gap=0.01-time_limit=0.25",
        ),
        (Anytime(bound="whittle", policy="index"), "anytime-whittle-policy=index"),
        (mabsense.Greedy(), "greedy"),
    ],
)
def test_labels_read_back_as_the_same_settings(settings: object, label: str) -> None:
    assert planner_label(settings) == label
    assert settings_for_label(label) == settings


def test_labels_sort_in_the_reports_order() -> None:
    names = ["pomcp-100", "rtbss-whittle", "exhaustive", "pomcp-10", "rtbss-pu", "rtbss-pk"]
    assert sorted(names, key=label_order) == [
        "exhaustive",
        "rtbss-pu",
        "rtbss-pk",
        "rtbss-whittle",
        "pomcp-10",
        "pomcp-100",
    ]
    assert sorted(["zzz-1", "greedy"], key=label_order) == ["greedy", "zzz-1"]


def test_the_command_lines_offer_the_registry() -> None:
    parser = _parser()
    commands = parser._subparsers._group_actions[0].choices
    plan_cli, simulate_cli = commands["plan"], commands["simulate"]
    planner = next(a for a in plan_cli._actions if a.dest == "planner")
    assert tuple(planner.choices) == BUILTIN == tuple(e.name for e in registered_planners())
    flags = set(planner_flags())
    assert flags <= set(plan_cli._option_string_actions)
    fields = set(planner_flags(fields_only=True)) - {"--max-nodes"}  # simulate's own
    assert fields <= set(simulate_cli._option_string_actions)
    bound = plan_cli._option_string_actions["--bound"]
    assert tuple(bound.choices) == tuple(BOUND_CODES) == tuple(b.name for b in BOUNDS)


def test_the_lists_of_bounds_are_the_registry() -> None:
    assert len({b.name for b in BOUNDS}) == len({b.code for b in BOUNDS}) == len(BOUNDS)
    for b in BOUNDS:
        assert getattr(bounds, "BOUND_" + b.name.upper().replace("-", "_")) == b.code
    assert index.VALID_BOUNDS == VALID_BOUNDS == ("whittle", "whittle-k")
    assert experiment_plan.RTBSS_BOUNDS == ("pu", "pk", "whittle", "whittle-k")
    assert list(BOUND_NAMES) == list(experiment_plan.RTBSS_BOUNDS)
    assert BOUND_NAMES["whittle-k"] == "Lagrangian k-step (valid)"
    assert bound_named("whittle").needs and not bound_named("pu").needs


def test_a_search_gets_its_bound_state_as_one_bundle() -> None:
    problem = _problem()
    belief = problem.initial_belief()
    for b in BOUNDS:
        for lower in (True, False):
            sb = search_bounds(problem, belief, 3, b.name, lower)
            assert (sb.code, sb.lower) == (b.code, lower)
            assert isinstance(sb.whittle, WhittleState)


def test_simulate_applies_only_the_planner_flags_it_offers(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    """simulate's own --max-nodes (the exhaustive refusal) is not the anytime planner's
    field of that name; the anytime planner's --gap is."""
    from mabsense.cli import main

    argv = ["simulate", str(PROBLEM), "-T", "2", "--steps", "2", "--planner", "anytime"]
    argv += ["--gap", "0.01", "--max-nodes", "1000", "--json", "--quiet"]
    assert main([*argv, "--results", str(tmp_path)]) == 0
    (episode,) = json.loads(capsys.readouterr().out)["episodes"]
    assert episode["planner"] == planner_label(Anytime(gap=0.01)) == "anytime-whittle-k-gap=0.01"
