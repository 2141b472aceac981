"""Sweeps (floor 7): the sweep definition (axes, variants, run ids, validation), the record
of a run, the tasks a worker runs, the crash-safe journal, the driver, the summary and the
sweep file.  Executors live in :mod:`ringsim.parallel`.

The names below are imported from their modules on first use (:mod:`ringsim.lazy`): a worker,
whose forkserver imports :mod:`ringsim.sweep.tasks`, does not import the driver, the parsing or
the summary."""

from ..lazy import lazy_exports

_EXPORTS = {
    "axes": ["Axis"],
    "definition": ["Sweep", "SweepPoint"],
    "parsing": ["load_sweep", "sweep_from_text"],
    "driver": ["run_sweep", "SweepOutcome"],
    "summary": ["summarise", "format_summary"],
}

__getattr__, __dir__, __all__ = lazy_exports(__name__, _EXPORTS)
