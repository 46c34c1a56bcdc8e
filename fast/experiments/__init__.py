"""The paper's experiments (Section VI): ``plan`` (what a run computes), ``store``
(the resumable results), ``runner`` (tasks and workers), ``instances`` and
``paper`` (its domain and numbers), ``reports``, ``stats`` and ``benchmark``."""
