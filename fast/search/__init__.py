"""Searches on factored beliefs: ``exhaustive`` (eq. 3), ``rtbss`` (branch and bound),
``pomcp`` (UCT), their bounds (``bounds``, ``whittle``), search trees (``tree``),
and ``planners`` (settings and :func:`~mabsense.fast.search.planners.plan`)."""
