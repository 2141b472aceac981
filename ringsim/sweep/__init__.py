"""Sweeps (floor 7): the sweep definition (axes, variants, run ids, validation), the record
of a run, the tasks a worker runs, the crash-safe journal, the driver, the summary and the
sweep file.  Executors live in :mod:`ringsim.parallel`."""

from .axes import Axis
from .definition import Sweep, SweepPoint
from .parsing import load_sweep, sweep_from_text
from .driver import SweepOutcome, run_sweep
from .summary import format_summary, summarise

__all__ = ["Sweep", "Axis", "SweepPoint", "load_sweep", "sweep_from_text", "run_sweep",
           "SweepOutcome", "summarise", "format_summary"]
