"""Experiments at scale: a grid of scenario overrides x seeds, run locally or on Ray, stored
as a resumable table, reported with confidence intervals and plots."""

from .driver import EXECUTORS, Outcome, run_sweep
from .results import Results, read_manifest, read_table
from .spec import Run, Sweep, is_sweep_file, load_sweep, sweep_of_scenario

__all__ = ["EXECUTORS", "Outcome", "Results", "Run", "Sweep", "is_sweep_file", "load_sweep",
           "read_manifest", "read_table", "run_sweep", "sweep_of_scenario"]
