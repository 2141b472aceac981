"""The record of one sweep run: the one definition of what a worker returns, the journal
stores and the sweep file's table holds (one column per field)."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["METRICS", "TEXT_FIELDS", "empty_metrics", "check_record", "run_record",
           "failed_record"]

#: Metric columns: name, units, kind ("float", "bool", "int") and a description.
METRICS = (
    ("settling_time", "s", "float", "settling time after the first perturbation (NaN: not "
     "settled), a multiple of the log interval"),
    ("settled", "1", "bool", "1 if the ring is back in its band (speed spread and mean "
     "speed) before the horizon"),
    ("lq_cost", "1", "float", "LQ cost accumulated at every integration step"),
    ("collided", "1", "bool", "1 if a collision happened"),
    ("min_spacing", "m", "float", "smallest spacing of the run"),
    ("min_speed", "m/s", "float", "smallest speed of the run"),
    ("final_mean_speed", "m/s", "float", "mean speed of the last logged state"),
    ("emergency_braking_steps", "1", "int", "integration steps in emergency braking (all "
     "vehicles)"),
    ("events", "1", "int", "recorded events (emergency-braking onsets, collisions)"),
    ("steps", "1", "int", "integration steps done"),
)

#: Text fields of a record besides the metrics, with their descriptions.
TEXT_FIELDS = (("avs", "AV ids of the run, \"3,8,13\""),
               ("formation_kind", "uniform, platoon, abnormal or none (spec §6)"),
               ("status", "ok, collided or failed"),
               ("error", "error of a failed run (\"\" otherwise)"))

_FILL = {"float": math.nan, "bool": False, "int": -1}
_TYPES = {"float": (int, float), "bool": (bool,), "int": (int,)}


def empty_metrics():
    """The metric values of a failed run: NaN, false and -1."""
    return {name: _FILL[kind] for name, _, kind, _ in METRICS}


def check_record(rec):
    """Whether ``rec`` has every metric and text field with the right type."""
    for name, _, kind, _ in METRICS:
        value = rec.get(name)
        if not isinstance(value, _TYPES[kind]) or (kind != "bool" and isinstance(value, bool)):
            return False
    return all(isinstance(rec.get(name), str) for name, _ in TEXT_FIELDS)


def _plain(value):
    """numpy scalars to Python, for JSON."""
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return float(value)
    return value


def _formation(scenario):
    from ..model.formation import classify

    avs = scenario.avs
    return ",".join(map(str, avs)), (classify(scenario.n, avs) if avs else "none")


def run_record(index, run_id, run, sim_time):
    """The record of a finished run."""
    metrics = {name: _plain(run.metrics[name]) for name, _, _, _ in METRICS}
    avs, kind = _formation(run.scenario)
    return {"index": index, "run_id": run_id, "status": run.status, "error": "",
            "sim_time": sim_time, "avs": avs, "formation_kind": kind, **metrics}


def failed_record(index, run_id, error, scenario=None, sim_time=0.0):
    """The record of a run that failed with ``error`` (an exception)."""
    avs, kind = ("", "none")
    if scenario is not None:
        try:
            avs, kind = _formation(scenario)
        except Exception:  # the formation itself may be what failed
            pass
    return {"index": index, "run_id": run_id, "status": "failed",
            "error": f"{type(error).__name__}: {error}", "sim_time": sim_time, "avs": avs,
            "formation_kind": kind, **empty_metrics()}
