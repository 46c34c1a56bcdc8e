"""The experiments: what a run computes and stores, its reports, their checks, benchmarks.

Subpackages, one idea each, for any family of problems (the paper's four
configurations are the first; issue 19 adds others):

* ``runs``: orchestration: ``plan`` (what a run computes: configurations, tasks,
  seeds), ``store`` (the resumable, locked, validated result store), ``runner`` (the one
  task runner: local processes or Dask, progress, interrupts, resume), ``decisions``
  (the decision tasks and their size check) and ``occupancy`` (the exact occupancy
  brackets a run's first instances carry);
* ``paper``: the paper's data and tables: ``numbers`` (its published figures) and
  ``cases`` (reports/case1.md and case2.md, ours beside the paper's);
* ``reports``: report sections from stored records: ``sections`` (agreement, nodes,
  time, tightness, violations), ``coverage`` (what is stored of a plan), ``occupancy``
  (the exact occupancy LP's tightness), ``stats`` (Wilson intervals) and ``scaling``
  (reports/scaling.md);
* ``certify``: certification of stored runs: ``run`` (which decisions, their store, the
  certification), ``report`` (reports/certified.md), ``counterexamples`` (the search at
  the paper's size) and ``cli`` (``certify --results``);
* ``bench``: every benchmark (``mabsense bench``), by kind (``kinds``).

Modules: ``cli`` (``mabsense reproduce``, ``report``, ``bench``) and ``verify`` (CI's
check that the committed reports are the output of the committed code).
"""
