"""Hypothesis profiles (see proofs_check/profiles.py)."""

from proofs_check import profiles

profiles.load()
