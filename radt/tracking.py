"""Moved to radt.runs (a package, one module per job). What is left here serves the callers this move
did not reach: lab/cli.py's `radt-lab sweep` and docs/make_lab_screenshots.py; import radt.runs."""

from radt.runs import checkpoints, list_runs, rank_sweep  # noqa: F401
