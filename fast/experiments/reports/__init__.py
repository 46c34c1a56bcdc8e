"""Report sections from stored results, for any problem family.

``sections`` (the tables of decision records), ``coverage`` (how much of a plan is
stored, and the "(n of N)" marks), ``occupancy`` (the exact occupancy LP's tightness),
``stats`` (Wilson intervals) and ``scaling`` (reports/scaling.md: time and nodes against
the horizon).
"""
