"""Searches on factored beliefs, and the planners as one registry.

* Planners: ``registry`` (the planner protocol, :class:`PlannerEntry`, registration and
  lookup), ``settings`` (the built-in settings: exhaustive search, RTBSS, POMCP, the
  anytime planner, the index policy), ``baselines`` (pi_G and the random policy),
  ``decision`` (the :class:`Decision` every planner returns), ``planners``
  (:func:`~mabsense.fast.search.planners.plan` and ``warm_up``), ``check``
  (``check_planner``), ``limits`` (size checks) and ``cli`` (``mabsense plan``).
* Searches: ``exhaustive`` (eq. 3), ``rtbss`` (branch and bound), ``pomcp`` (UCT),
  ``anytime`` (best-first with a certified gap), ``index`` (the index policy),
  ``certificate`` (the rounding allowance of their brackets), and the tree recorder
  ``tree``.
* Bounds: ``bound_registry`` (the table of bounds), ``search_bounds`` (a search's bound
  state as one bundle), ``bounds`` (the greedy values and ``node_bounds``), ``whittle``
  and ``arms`` (the Lagrangian bound's arm trees), ``arm`` (the one-cell arm model).
"""
