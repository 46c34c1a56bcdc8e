"""What an experiment run computes: the paper's configurations, tasks and seeds.

A *configuration* is one of the paper's four instance families ("1" = Case 1,
"2-slow", "2-medium", "2-fast" = Case 2); a *task* is one instance of a
configuration solved at every requested horizon by every planner of that
configuration.  Instance i of configuration c is drawn from
``np.random.default_rng([seed, CONFIG_ID[c], i])`` (:func:`instance_rng`).

The occupancy bound (``rtbss-occupancy``) costs 10-25x the other planners together at
T = 6 (README, "The occupancy bound"), so a plan may run it on its first
``occupancy_beliefs`` instances of each configuration only (the same instances as the
others: instance i is the same belief for every planner); ``--full`` runs it on the
first :data:`FULL_OCCUPANCY_BELIEFS`, which keeps ``mabsense reproduce --full``, and the
CI check that reruns it, within minutes.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from mabsense.fast.search.bound_registry import BOUNDS
from mabsense.fast.search.registry import planner_label
from mabsense.fast.search.settings import POMCP, RTBSS, Exhaustive

__all__ = [
    "CONFIGS",
    "CONFIG_ID",
    "FULL_OCCUPANCY_BELIEFS",
    "OCCUPANCY",
    "RTBSS_BOUNDS",
    "Plan",
    "Task",
    "describe",
    "from_description",
    "instance_rng",
    "planner_names",
    "tasks",
]

CONFIGS = ("1", "2-slow", "2-medium", "2-fast")
CONFIG_ID = {c: i + 1 for i, c in enumerate(CONFIGS)}
#: The bounds RTBSS runs with (fast/search/bound_registry.py, ``Bound.experiments``): the
#: paper's greedy bounds, the valid Lagrangian bounds (issue 5) and the valid occupancy
#: bound (issue 12).
RTBSS_BOUNDS = tuple(b.name for b in BOUNDS if b.experiments)
#: The occupancy planner's instances per configuration in the ``--full`` plan.
FULL_OCCUPANCY_BELIEFS = 250
OCCUPANCY = planner_label(RTBSS("occupancy"))


@dataclass(frozen=True)
class Plan:
    """What a run computes: the paper's sizes with ``full``, a reduced default otherwise."""

    configs: tuple[str, ...]
    horizons: tuple[int, ...]
    beliefs: int
    pomcp_budgets: tuple[int, ...]
    seed: int
    occupancy_beliefs: int | None = None

    @classmethod
    def make(
        cls,
        *,
        full: bool = False,
        case: str = "all",
        horizons: Sequence[int] | None = None,
        beliefs: int | None = None,
        seed: int = 2015,
        pomcp_budgets: Sequence[int] | None = None,
        occupancy_beliefs: int | None = None,
    ) -> Plan:
        """The reduced default (100 beliefs, T = 1..5, POMCP 10..10^3, the occupancy bound
        on every belief) or ``full`` (1000 beliefs, T = 1..6, POMCP 10..10^4, the occupancy
        bound on the first :data:`FULL_OCCUPANCY_BELIEFS`); explicit options override."""
        configs = {"1": ("1",), "2": CONFIGS[1:], "all": CONFIGS}.get(case)
        if configs is None:
            raise ValueError(f"case: expected 1, 2 or all, got {case!r}")
        default_h = tuple(range(1, 7)) if full else tuple(range(1, 6))
        default_n = (10, 100, 1000, 10000) if full else (10, 100, 1000)
        plan = cls(
            configs=configs,
            horizons=tuple(horizons) if horizons else default_h,
            beliefs=beliefs if beliefs is not None else (1000 if full else 100),
            pomcp_budgets=tuple(pomcp_budgets) if pomcp_budgets else default_n,
            seed=seed,
            occupancy_beliefs=occupancy_beliefs
            if occupancy_beliefs is not None
            else (FULL_OCCUPANCY_BELIEFS if full else None),
        )
        if not plan.horizons or min(plan.horizons) < 1:
            raise ValueError(f"horizons: must be integers >= 1, got {plan.horizons}")
        if plan.beliefs < 1:
            raise ValueError(f"beliefs: must be at least 1, got {plan.beliefs}")
        if plan.occupancy_beliefs is not None:
            if plan.occupancy_beliefs < 0:
                raise ValueError(
                    f"occupancy_beliefs: must be at least 0, got {plan.occupancy_beliefs}"
                )
            if plan.occupancy_beliefs >= plan.beliefs:
                plan = replace(plan, occupancy_beliefs=None)  # every belief: one plan, one form
        return plan

    def runs(self, name: str, instance: int) -> bool:
        """Whether planner ``name`` runs on ``instance`` (all but the occupancy planner do)."""
        return (
            name != OCCUPANCY
            or self.occupancy_beliefs is None
            or (instance < self.occupancy_beliefs)
        )

    def planned(self, name: str) -> int:
        """Instances per configuration that planner ``name`` runs on."""
        if name == OCCUPANCY and self.occupancy_beliefs is not None:
            return min(self.beliefs, self.occupancy_beliefs)
        return self.beliefs


def describe(plan: Plan) -> dict:
    """The JSON description of a plan, stored with its records."""
    return {
        "configs": list(plan.configs),
        "horizons": list(plan.horizons),
        "beliefs": plan.beliefs,
        "pomcp_budgets": list(plan.pomcp_budgets),
        "seed": plan.seed,
        "occupancy_beliefs": plan.occupancy_beliefs,
    }


def from_description(data: dict) -> Plan:
    """The plan of a stored description (inverse of :func:`describe`)."""
    return Plan(
        configs=tuple(data["configs"]),
        horizons=tuple(data["horizons"]),
        beliefs=data["beliefs"],
        pomcp_budgets=tuple(data["pomcp_budgets"]),
        seed=data["seed"],
        occupancy_beliefs=data.get("occupancy_beliefs"),
    )


def planner_names(config: str, plan: Plan, instance: int | None = None) -> list[str]:
    """The planners run on a configuration (on one of its instances, if given), by their
    labels (fast/search/registry.py), in record order (exhaustive first)."""
    settings = [Exhaustive(), *(RTBSS(b) for b in RTBSS_BOUNDS)]
    if config == "1":
        settings += [POMCP(n) for n in plan.pomcp_budgets]
    names = [planner_label(s) for s in settings]
    if instance is not None:
        names = [n for n in names if plan.runs(n, instance)]
    return names


@dataclass(frozen=True)
class Task:
    """One instance of one configuration, at every horizon of the plan."""

    config: str
    instance: int
    horizons: tuple[int, ...]
    planners: tuple[str, ...]
    seed: int


def tasks(plan: Plan) -> list[Task]:
    """Every task of a plan, configuration by configuration."""
    return [
        Task(c, i, plan.horizons, tuple(planner_names(c, plan, i)), plan.seed)
        for c in plan.configs
        for i in range(plan.beliefs)
    ]


def instance_rng(seed: int, config: str, instance: int) -> np.random.Generator:
    """The generator of instance ``instance`` of ``config``."""
    return np.random.default_rng([seed, CONFIG_ID[config], instance])
