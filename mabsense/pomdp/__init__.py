"""mabsense problems as pomdp-py models, for pomdp-py's POUCT and POMCP (issue 22).

Needs the ``pomdp`` extra: ``pip install 'mabsense[pomdp]'`` (pomdp-py >= 1.3).

    import numpy as np, pomdp_py, mabsense
    from mabsense.pomdp import make_agent

    problem = mabsense.FactoredProblem.from_file("problem.json")
    agent = make_agent(problem, horizon=4, rng=np.random.default_rng(0))
    planner = pomdp_py.POUCT(max_depth=4, num_sims=2000, discount_factor=problem.gamma,
                             rollout_policy=agent.policy_model)
    action = planner.plan(agent)   # a Sense(cell)

* ``mabsense.pomdp.models`` — the belief-MDP models (the reading is in its docstring),
  :func:`make_agent`, :func:`make_environment`, :func:`update_agent`,
  :func:`replan`;
* ``mabsense.pomdp.compare`` — one root decision of pomdp-py (:func:`decide`), and
  ``python -m mabsense.pomdp.compare``: speed and agreement against mabsense's own POMCP
  at equal simulations, judged by exhaustive search.

Tutorial: docs/tutorials/pomdp_py.md.
"""

try:
    import pomdp_py  # noqa: F401 (only to fail early with the extra's name)
except ImportError as error:  # pragma: no cover - exercised in a subprocess by the tests
    raise ImportError("mabsense.pomdp needs pomdp-py: pip install 'mabsense[pomdp]'") from error

from mabsense.pomdp.models import (
    BeliefState,
    CellPolicy,
    Reading,
    Sense,
    WorldState,
    make_agent,
    make_environment,
    replan,
    root_values,
    update_agent,
)

__all__ = [
    "BeliefState",
    "CellPolicy",
    "Reading",
    "Sense",
    "WorldState",
    "make_agent",
    "make_environment",
    "replan",
    "root_values",
    "update_agent",
]
