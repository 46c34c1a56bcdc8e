"""``mabsense certify --results DIR --counterexamples [--out FOLDER]``: the search for
certified greedy-bound counterexamples at the paper's size, on a stored run.

The search itself is the exact side's (reference/theory/paper_size.py ``search``: the
candidates, their certificates, the stored problem files); this command reads the run
it searches (its plan, seed and records, fast/experiments/runs/store.py ``stored_run``),
checks before any work that the output folder can be written (``--out``, default
proofs_check/counterexamples_6x6), and records the run it searched in ``search.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

__all__ = ["cmd_counterexamples"]


def cmd_counterexamples(args: argparse.Namespace) -> int:
    """Search the stored run of ``args.results``; store the counterexamples in ``--out``."""
    from mabsense.fast.experiments.runs.store import stored_run
    from mabsense.options import writable_folder
    from mabsense.reference.theory.paper_size import DEFAULT_FOLDER, search

    plan, records, meta = stored_run(args.results)
    folder = writable_folder(args.out if args.out else DEFAULT_FOLDER, "--out")
    summary = search(
        records, plan.seed, plan.configs, plan.beliefs, folder, progress=not args.quiet
    )
    summary["command"] = "mabsense certify --results RESULTS --counterexamples"
    summary["records"] = {"command": meta.get("command"), "revision": meta.get("revision")}
    (folder / "search.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    for key, counts in sorted(summary["tried"].items()):
        print(f"{key}: {counts['certified']} certified of {counts['tried']} tried", file=sys.stderr)
    print(f"stored {len(summary['stored'])} counterexamples in {Path(folder)}")
    return 0
