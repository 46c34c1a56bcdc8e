"""Test helpers shared by tests/ and proofs_check/ (they need the ``test`` extra).

``strategies``: public hypothesis strategies of small problems and beliefs;
``profiles``: the hypothesis profiles ``ci`` and ``dev``.
"""
