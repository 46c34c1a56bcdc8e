"""What an experiment run computes: its configurations, tasks and seeds.

A *configuration* is one of the paper's four instance families ("1" = Case 1,
"2-slow", "2-medium", "2-fast" = Case 2; reference/paper.py); a *task* is one
instance of a configuration solved at every requested horizon by every planner of
that configuration.  Instance i of configuration c is drawn from
``np.random.default_rng([seed, CONFIG_ID[c], i])`` (``reference.paper.instance_rng``).

The first :attr:`Plan.occupancy` instances of every configuration also carry the exact
occupancy LP bracket at every horizon of the plan up to :data:`OCCUPANCY_UP_TO`
(module ``occupancy``; the case reports' occupancy table): the LP is the exact
reference's (reference/occupancy.py), seconds per belief at T = 4, so a plan brackets
a fixed, small subset.  The fast occupancy bound is not run (issue 17: slower than
exhaustive search everywhere it was measured).

Importing this module is cheap (no numpy, no numba): the command line reads it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from mabsense.fast.search.bound_registry import BOUNDS
from mabsense.fast.search.registry import planner_label
from mabsense.fast.search.settings import POMCP, RTBSS, Exhaustive
from mabsense.reference.paper import CONFIGS

__all__ = [
    "CONFIGS",
    "FULL_OCCUPANCY",
    "OCCUPANCY_UP_TO",
    "QUICK_OCCUPANCY",
    "RTBSS_BOUNDS",
    "Plan",
    "Task",
    "describe",
    "from_description",
    "planner_names",
    "tasks",
]

#: The bounds RTBSS runs with (fast/search/bound_registry.py, ``Bound.experiments``): the
#: paper's greedy bounds and the valid Lagrangian bounds (issue 5).  The fast occupancy
#: bound is retired from the experiments (issue 17 item 7; the exact occupancy LP
#: brackets a subset instead, module docstring); the name test goes with its registry
#: entry.
RTBSS_BOUNDS = tuple(b.name for b in BOUNDS if b.experiments and b.name != "occupancy")
#: Instances per configuration with the exact occupancy bracket: the ``--full`` plan's and
#: the reduced plans'.  Measured: 1-3 s per instance at T = 4 on the 6 x 6 grid, so 10
#: instances of each of the four configurations add about a minute of two workers to the
#: full run (and to CI's rerun of it, fast/experiments/verify.py).
FULL_OCCUPANCY = 10
QUICK_OCCUPANCY = 2
#: The largest horizon bracketed exactly (the LP's columns grow about 3x per step).
OCCUPANCY_UP_TO = 4


@dataclass(frozen=True)
class Plan:
    """What a run computes: the paper's sizes with ``full``, a reduced default otherwise.

    ``occupancy``: the first instances of each configuration whose exact occupancy
    bracket is computed (module docstring; at most ``beliefs``).
    """

    configs: tuple[str, ...]
    horizons: tuple[int, ...]
    beliefs: int
    pomcp_budgets: tuple[int, ...]
    seed: int
    occupancy: int = 0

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
    ) -> Plan:
        """The reduced default (100 beliefs, T = 1..5, POMCP 10..10^3, the occupancy
        bracket on the first :data:`QUICK_OCCUPANCY` instances) or ``full`` (1000 beliefs,
        T = 1..6, POMCP 10..10^4, the bracket on the first :data:`FULL_OCCUPANCY`);
        explicit options override."""
        configs = {"1": ("1",), "2": CONFIGS[1:], "all": CONFIGS}.get(case)
        if configs is None:
            raise ValueError(f"case: expected 1, 2 or all, got {case!r}")
        default_h = tuple(range(1, 7)) if full else tuple(range(1, 6))
        default_n = (10, 100, 1000, 10000) if full else (10, 100, 1000)
        n = beliefs if beliefs is not None else (1000 if full else 100)
        plan = cls(
            configs=configs,
            horizons=tuple(horizons) if horizons else default_h,
            beliefs=n,
            pomcp_budgets=tuple(pomcp_budgets) if pomcp_budgets else default_n,
            seed=seed,
            occupancy=min(n, FULL_OCCUPANCY if full else QUICK_OCCUPANCY),
        )
        if not plan.horizons or min(plan.horizons) < 1:
            raise ValueError(f"horizons: must be integers >= 1, got {plan.horizons}")
        if plan.beliefs < 1:
            raise ValueError(f"beliefs: must be at least 1, got {plan.beliefs}")
        return plan

    @property
    def occupancy_horizons(self) -> tuple[int, ...]:
        """The horizons of the exact occupancy bracket (those up to OCCUPANCY_UP_TO)."""
        return tuple(sorted(t for t in set(self.horizons) if t <= OCCUPANCY_UP_TO))

    def bracketed(self, instance: int) -> tuple[int, ...]:
        """The horizons at which ``instance`` carries the exact occupancy bracket."""
        return self.occupancy_horizons if instance < self.occupancy else ()


def describe(plan: Plan) -> dict:
    """The JSON description of a plan, stored with its records."""
    return {
        "configs": list(plan.configs),
        "horizons": list(plan.horizons),
        "beliefs": plan.beliefs,
        "pomcp_budgets": list(plan.pomcp_budgets),
        "seed": plan.seed,
        "occupancy": plan.occupancy,
    }


def from_description(data: dict) -> Plan:
    """The plan of a stored description (inverse of :func:`describe`)."""
    return Plan(
        configs=tuple(data["configs"]),
        horizons=tuple(data["horizons"]),
        beliefs=data["beliefs"],
        pomcp_budgets=tuple(data["pomcp_budgets"]),
        seed=data["seed"],
        occupancy=data.get("occupancy", 0),
    )


def planner_names(config: str, plan: Plan) -> list[str]:
    """The planners run on a configuration, by their labels (fast/search/registry.py), in
    record order (exhaustive first)."""
    settings = [Exhaustive(), *(RTBSS(b) for b in RTBSS_BOUNDS)]
    if config == "1":
        settings += [POMCP(n) for n in plan.pomcp_budgets]
    return [planner_label(s) for s in settings]


@dataclass(frozen=True)
class Task:
    """One instance of one configuration, at every horizon of the plan; ``occupancy``: the
    horizons at which it also computes the exact occupancy bracket."""

    config: str
    instance: int
    horizons: tuple[int, ...]
    planners: tuple[str, ...]
    seed: int
    occupancy: tuple[int, ...] = ()


def tasks(plan: Plan) -> list[Task]:
    """Every task of a plan, configuration by configuration."""
    return [
        Task(c, i, plan.horizons, tuple(planner_names(c, plan)), plan.seed, plan.bracketed(i))
        for c in plan.configs
        for i in range(plan.beliefs)
    ]
