"""`mabsense exact`: output, JSON keys, and exit code 2 on bad input."""

import json
from pathlib import Path

import pytest

from mabsense.cli import main
from mabsense.reference.exact import InfoNumber
from mabsense.reference.problem_file import load
from mabsense.reference.relaxations import bounds

EXAMPLE = str(Path(__file__).parent / "problems" / "two_cells_case1.json")
KEYS = ["V_star", "V_greedy", "V_k_star", "V_u_star", "V_k_greedy", "V_u_greedy"]


def test_json_output(capsys: pytest.CaptureFixture) -> None:
    assert main(["exact", EXAMPLE, "--horizon", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    expected = bounds(load(EXAMPLE).to_momdp(), horizon=2)
    for key in KEYS:
        assert set(out[key]) == {"exact", "float"}
        assert InfoNumber.parse(out[key]["exact"]) == getattr(expected, key)
        assert out[key]["float"] == pytest.approx(float(getattr(expected, key)), abs=1e-15)
    assert out["optimal_actions"] == [1]
    assert out["greedy_action"] == 0
    assert out["inequalities"]["V_star <= V_u_greedy"] is False


def test_text_output(capsys: pytest.CaptureFixture) -> None:
    assert main(["exact", EXAMPLE, "-T", "2"]) == 0
    out = capsys.readouterr().out
    assert "V_star <= V_u_greedy    FAILS" in out
    assert "optimal actions: [1]" in out


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["exact", EXAMPLE, "--horizon", "-1"], "must be at least 1"),
        (["exact", EXAMPLE, "--horizon", "x"], "expected an integer"),
        (["exact", EXAMPLE], "required"),
        (["exact", EXAMPLE, "-T", "3", "--max-nodes", "10"], "too large for the exact reference"),
    ],
)
def test_bad_options_exit_2(argv: list[str], message: str, capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as info:
        code = main(argv)
        raise SystemExit(code)
    assert info.value.code == 2
    assert message in capsys.readouterr().err


def test_malformed_file_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text('{"domain": "monitoring", "grid": [2, 1], "x0": 9}')
    assert main(["exact", str(bad), "-T", "1"]) == 2
    err = capsys.readouterr().err
    assert "error:" in err
    assert "Traceback" not in err


def test_too_many_cells_for_the_joint_reference(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    data = json.loads(Path(EXAMPLE).read_text())
    data["grid"] = [4, 4]
    data["prior"] = "1/2"
    data["sensed"] = {"p01": "1/5", "p11": "4/5"}
    path = tmp_path / "big.json"
    path.write_text(json.dumps(data))
    assert main(["exact", str(path), "-T", "1", "--joint"]) == 2
    assert "exact reference handles at most" in capsys.readouterr().err
    # The factored mode (the default for problem files) has no such limit.
    assert main(["exact", str(path), "-T", "1"]) == 0
    assert "factored mode" in capsys.readouterr().out


def test_lagrangian_bounds(capsys: pytest.CaptureFixture) -> None:
    """--lagrangian adds the valid bounds; on the issue's example they hold where the
    greedy bounds fail, and they are the reference's certified minima."""
    from fractions import Fraction

    from mabsense.reference.whittle import lagrangian_bound, lagrangian_minimum

    assert main(["exact", EXAMPLE, "-T", "2", "--json", "--lagrangian"]) == 0
    out = json.loads(capsys.readouterr().out)
    spec = load(EXAMPLE)
    for key, variant in (("B_lagrangian", "plain"), ("B_lagrangian_k", "k")):
        minimum = lagrangian_minimum(spec, None, 2, variant)
        assert InfoNumber.parse(out[key]["exact"]) == minimum.value
        lam = Fraction(out["lagrangian_lambda"][key])
        assert lagrangian_bound(spec, None, 2, lam, variant) == InfoNumber.parse(out[key]["exact"])
        assert out["inequalities"][f"V_star <= {key}"] is True
    assert out["inequalities"]["V_star <= V_u_greedy"] is False
    assert main(["exact", EXAMPLE, "-T", "2", "--lagrangian"]) == 0
    assert "V_star <= B_lagrangian_k  holds" in capsys.readouterr().out
