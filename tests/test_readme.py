"""The README's Python example runs as written (from the repository root)."""

import os
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_the_readme_python_example_runs(capsys) -> None:
    text = (ROOT / "README.md").read_text()
    section = text.split("## Python API", 1)[1]
    (code,) = re.findall(r"```python\n(.*?)```", section.split("\n## ", 1)[0], re.S)
    here = os.getcwd()
    os.chdir(ROOT)
    try:
        exec(compile(code, "README.md", "exec"), {"__name__": "readme"})
    finally:
        os.chdir(here)
    out = capsys.readouterr().out
    assert "nats" in out and "nodes in the search tree" in out


def test_the_readme_opens_with_the_two_setup_commands() -> None:
    blocks = re.findall(r"```sh\n(.*?)```", (ROOT / "README.md").read_text(), re.S)
    main_job, tests = blocks[0].strip(), blocks[1].strip()
    assert main_job.endswith("mabsense reproduce") and "python3 -m venv .venv" in main_job
    assert "python -m pytest tests proofs_check" in tests and "python3 -m venv .venv" in tests


def test_every_public_name_is_documented() -> None:
    """Each name of ``import mabsense`` has a docstring; value-returning ones say nats."""
    import mabsense

    for name in mabsense.__all__:
        doc = getattr(mabsense, name).__doc__ or ""
        assert len(doc.strip()) > 30, name
    for name in ("plan", "Decision", "solve", "bounds", "mutual_information", "lagrangian_minimum"):
        assert "nats" in getattr(mabsense, name).__doc__, name
    for name in ("plan", "solve", "bounds", "update", "load", "loads", "Belief", "compare"):
        assert "Raises" in getattr(mabsense, name).__doc__, name
