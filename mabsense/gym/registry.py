"""The registered Gymnasium ids: the paper's 6 x 6 instances, and any problem.

* ``mabsense/Monitoring-v0``: ``MonitoringEnv(problem=...)``, any problem file,
  ``Monitoring`` or ``FactoredProblem``;
* ``mabsense/Monitoring-Case1-v0``: Case 1 (r_i = identity);
* ``mabsense/Monitoring-Case2-v0``: Case 2 with the medium dynamics (r_i = w_i);
* ``mabsense/Monitoring-Case2Slow-v0`` and ``mabsense/Monitoring-Case2Fast-v0``: Case 2
  with the slow and the fast dynamics.

The paper's instances (Section VI) are the random ones of
``reference/paper.py``: ``paper_instance(np.random.default_rng(0), case)`` on
the 6 x 6 grid with q_minus = q_plus = 0.05 and gamma = 0.95, case ``"1"``,
``"2-medium"``, ``"2-slow"`` or ``"2-fast"``; with seed 0 the agent starts in cell 30
(row 5, column 0).  They are tests/problems/paper_6x6_case1.json and
paper_6x6_case2_medium.json, written by ``python -m mabsense.reference.paper
1 0 ...`` (and ``2-medium 0``).  ``instance=k`` picks another instance of the same case,
``paper_instance(np.random.default_rng(k), case)`` (it does not seed episodes: that is
``reset(seed=...)``).
Every keyword of :class:`~mabsense.gym.env.MonitoringEnv` passes through
``gymnasium.make``.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np

from mabsense.gym.env import MonitoringEnv
from mabsense.reference.paper import CASES, paper_instance

__all__ = ["PAPER_IDS", "make_paper_env", "register_envs"]

#: Registered id -> the case of ``paper_instance``.
PAPER_IDS = {
    "mabsense/Monitoring-Case1-v0": "1",
    "mabsense/Monitoring-Case2-v0": "2-medium",
    "mabsense/Monitoring-Case2Slow-v0": "2-slow",
    "mabsense/Monitoring-Case2Fast-v0": "2-fast",
}
GENERIC_ID = "mabsense/Monitoring-v0"


def make_paper_env(case: str = "1", instance: int = 0, **kwargs: Any) -> MonitoringEnv:
    """The environment of ``paper_instance(np.random.default_rng(instance), case)`` (6 x 6);
    ``kwargs`` go to :class:`~mabsense.gym.env.MonitoringEnv`."""
    if case not in CASES:
        raise ValueError(f"case: expected one of {sorted(CASES)}, got {case!r}")
    if isinstance(instance, bool) or not isinstance(instance, int) or instance < 0:
        raise ValueError(f"instance: expected an integer >= 0, got {instance!r}")
    return MonitoringEnv(paper_instance(np.random.default_rng(instance), case), **kwargs)


def register_envs() -> None:
    """Register the ids of the module docstring with Gymnasium (once per process)."""
    ids: dict[str, tuple[str, dict[str, Any]]] = {
        GENERIC_ID: ("mabsense.gym.env:MonitoringEnv", {})
    }
    ids.update(
        (name, ("mabsense.gym.registry:make_paper_env", {"case": case}))
        for name, case in PAPER_IDS.items()
    )
    for name, (entry_point, kwargs) in ids.items():
        if name not in gymnasium.registry:
            gymnasium.register(id=name, entry_point=entry_point, kwargs=kwargs)
