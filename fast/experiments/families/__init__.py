"""Experiments on any problem family (issue 19): family files and what runs them.

Modules: ``file`` (the TOML format, its checks, the family's identity and the shipped
families), ``plans`` (the run plans of families: the same tasks, store and runner as the
paper's), ``report`` (the generic report of a family), ``cli`` (``reproduce``, ``report``
and ``verify`` with ``--family``) and ``export`` (``mabsense export``: one instance as a
problem file).  docs/guide/families.md documents the format and the commands.
"""
