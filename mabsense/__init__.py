"""mabsense: optimal sensing in mixed-observability POMDPs, exact and fast.

The workflow (values are in nats)::

    import mabsense

    spec = mabsense.load("tests/problems/two_cells_case1.json")  # exact problem file
    problem = mabsense.FactoredProblem.from_monitoring(spec)      # float64, per cell
    belief = problem.initial_belief()
    decision = mabsense.plan(mabsense.RTBSS(), problem, belief, horizon=3, tree=True)
    decision.action, decision.value, decision.tree                # networkx DiGraph
    belief = mabsense.update(problem, belief, decision.action, z=1)
    exact = mabsense.solve(spec.to_momdp(), horizon=3)            # exact V*, optimal set
    mission = mabsense.simulate(mabsense.RTBSS(), problem, steps=20, horizon=3, rng=7)
    mission.discounted_reward, mission.entropy, mission.step(0)   # closed loop, nats

A planner of your own is frozen settings with ``search(problem, belief, horizon, *, rng,
tree) -> Decision``, registered with ``mabsense.register_planner(mabsense.PlannerEntry(
"name", Settings, "summary"))`` (or an entry point of the group ``mabsense.planners``);
``plan``, ``simulate`` and both commands then take it, and ``mabsense.check_planner``
checks it (docs/developer/extending.md).

Subpackages: ``mabsense.reference`` (the exact oracle), ``mabsense.fast`` (float64
and numba planners, experiments), ``gym`` (a Gymnasium environment), ``pomdp``
(pomdp-py models), ``interop`` (what both bridges share) and ``testing`` (hypothesis
strategies and profiles).  Modules: ``cli`` (the ``mabsense`` command), ``options``
(its option types and exit codes), ``core`` (provenance, limits and validation that
both halves use), ``numba_cache`` (the kernels' cache folder).  Names are loaded on
first use.
"""

from mabsense._lazy import lazy_exports

#: The version, in one place: pyproject.toml reads it (``[tool.setuptools.dynamic]``).
__version__ = "0.2.0"

_EXPORTS = {
    # problem files and problems
    "load": "mabsense.reference.problem_file",
    "loads": "mabsense.reference.problem_file",
    "Monitoring": "mabsense.reference.domains",
    "MOMDP": "mabsense.reference.model",
    "ProblemError": "mabsense.reference.model",
    "FactoredProblem": "mabsense.fast.model.problem",
    # beliefs and information (fast, per cell)
    "Belief": "mabsense.fast.model.belief",
    "update": "mabsense.fast.model.belief",
    "successors": "mabsense.fast.model.belief",
    "mutual_information": "mabsense.fast.model.information",
    # planning
    "plan": "mabsense.fast.search.planners",
    "Decision": "mabsense.fast.search.decision",
    "Exhaustive": "mabsense.fast.search.settings",
    "RTBSS": "mabsense.fast.search.settings",
    "POMCP": "mabsense.fast.search.settings",
    "Anytime": "mabsense.fast.search.settings",
    "Index": "mabsense.fast.search.settings",
    "Greedy": "mabsense.fast.search.baselines",
    "Random": "mabsense.fast.search.baselines",
    "warm_up": "mabsense.fast.search.planners",
    # the planner registry (fast/search/registry.py) and its checker
    "PlannerEntry": "mabsense.fast.search.registry",
    "option": "mabsense.fast.search.registry",
    "register_planner": "mabsense.fast.search.registry",
    "unregister_planner": "mabsense.fast.search.registry",
    "registered_planners": "mabsense.fast.search.registry",
    "planner_entry": "mabsense.fast.search.registry",
    "planner_label": "mabsense.fast.search.registry",
    "check_planner": "mabsense.fast.search.check",
    # the closed loop
    "simulate": "mabsense.fast.simulate.loop",
    "Trajectory": "mabsense.fast.simulate.loop",
    # exact values
    "solve": "mabsense.reference.value_iteration",
    "bounds": "mabsense.reference.relaxations",
    "lagrangian_minimum": "mabsense.reference.whittle",
    "InfoNumber": "mabsense.reference.exact",
    "compare": "mabsense.reference.exact",
}
__all__ = sorted(_EXPORTS)

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
