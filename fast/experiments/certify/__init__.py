"""Certification of stored runs (``mabsense certify --results``).

``run`` (which decisions, the certificates store, certifying through the one runner,
the verdicts), ``report`` (reports/certified.md), ``counterexamples`` (the search for
certified greedy-bound counterexamples at the paper's size) and ``cli`` (the
``--results`` half of ``mabsense certify``).
"""
