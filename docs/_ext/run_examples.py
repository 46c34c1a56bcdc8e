"""Run the examples of one documentation page, in order, in one folder.

    python docs/_ext/run_examples.py docs/tutorials/plan.md WORKDIR

The rules (docs/developer/testing.md):

- every ```` ```python ```` block runs, in the order of the page, in one namespace;
- a ```` ```bash ```` or ```` ```console ```` block runs when the line before it is the MyST
  comment ``% runnable``: each line is one command for ``bash -c``;
- a Python block preceded by ``% not-run`` (and a reason) is a fragment and is skipped;
- a page whose text has ``% requires: NAME`` needs the module NAME (exit code 3 if it is
  missing, so the caller can skip the page).

WORKDIR, created if need be, receives links to the repository's ``tests/``, ``examples/``
and ``proofs_check/`` and is the working directory of every block, so files a page writes
stay there.  The first failing block is printed with its line number and the exit code is
1.  Everything runs in this process (``bash`` lines in child processes), so a page that
registers a planner changes nothing outside its own run.
"""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
import traceback
import types
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
#: The repository folders a page may read, linked into the working folder.
LINKED = ("tests", "examples", "proofs_check")
#: An opening fence: its backticks and its language (``{include}`` for a directive).
FENCE = re.compile(r"^(`{3,})(\S*)")
SHELLS = ("bash", "console", "sh")


@dataclass(frozen=True)
class Block:
    """One fenced block: its language, first line (1-based), text and mark."""

    language: str
    line: int
    text: str
    mark: str  # "runnable", "not-run" or ""


def blocks(text: str) -> list[Block]:
    """The fenced blocks of a MyST page (a directive's language is its ``{name}``)."""
    found: list[Block] = []
    lines = text.splitlines()
    i = 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if m is None:
            i += 1
            continue
        ticks, language = m.groups()
        before = lines[i - 1].strip() if i > 0 else ""
        mark = before[2:].split()[0].rstrip(":") if before.startswith("% ") and before[2:] else ""
        j = i + 1
        while j < len(lines) and lines[j].rstrip() != ticks:
            j += 1
        found.append(Block(language, i + 2, "\n".join(lines[i + 1 : j]), mark))
        i = j + 1
    return found


def requirements(text: str) -> list[str]:
    """The modules named by ``% requires: NAME`` lines."""
    return re.findall(r"^% requires: (\S+)\s*$", text, re.M)


def prepare(workdir: Path) -> None:
    """The working folder, with the repository's data folders linked in."""
    workdir.mkdir(parents=True, exist_ok=True)
    for name in LINKED:
        link = workdir / name
        if not link.exists():
            link.symlink_to(ROOT / name, target_is_directory=True)


def run(page: Path, workdir: Path) -> int:
    """Run every example of ``page`` in ``workdir``; 0 if all pass, 3 if a module is
    missing, 1 at the first failure (printed)."""
    text = page.read_text()
    missing = [m for m in requirements(text) if importlib.util.find_spec(m) is None]
    if missing:
        print(f"{page}: needs {', '.join(missing)}")
        return 3
    prepare(workdir)
    os.chdir(workdir)
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}")
    page_module = types.ModuleType("__docs__")  # a real module: dataclasses look it up
    sys.modules[page_module.__name__] = page_module
    namespace = page_module.__dict__
    for block in blocks(text):
        where = f"{page}:{block.line}"
        if block.language == "python" and block.mark != "not-run":
            try:
                exec(compile(block.text, where, "exec"), namespace)
            except Exception:
                traceback.print_exc()
                print(f"{where}: the python block failed")
                return 1
        elif block.language in SHELLS and block.mark == "runnable":
            for command in block.text.splitlines():
                if not command.strip() or command.lstrip().startswith("#"):
                    continue
                done = subprocess.run(
                    ["bash", "-c", command], env=env, capture_output=True, text=True
                )
                if done.returncode != 0:
                    print(done.stdout[-3000:], done.stderr[-3000:], sep="\n")
                    print(f"{where}: `{command}` exited with {done.returncode}")
                    return 1
    return 0


if __name__ == "__main__":
    sys.exit(run(Path(sys.argv[1]).resolve(), Path(sys.argv[2]).resolve()))
