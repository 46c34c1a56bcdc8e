"""Orchestration of a run: what it computes, where it is stored, how its tasks run.

``plan`` (the plan, its tasks and seeds), ``store`` (the result store: locked,
validated, one plan per kind of record), ``runner`` (the one task runner of
``reproduce``, ``certify --results`` and ``simulate``), ``decisions`` (a decision task's
records, the plan's size check, :func:`~mabsense.fast.experiments.runs.decisions.run_tasks`)
and ``occupancy`` (the exact occupancy bracket of one instance).
"""
