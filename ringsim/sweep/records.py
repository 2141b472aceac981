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
    ("settling_applicable", "1", "bool", "0 under noise: the settling time does not apply"),
    ("lq_cost", "1", "float", "LQ cost accumulated at every integration step"),
    ("lq_cost_rate", "1/s", "float", "LQ cost after the burn-in divided by its duration"),
    ("speed_std", "m/s", "float", "time average after the burn-in of the standard deviation "
     "of the speeds"),
    ("mean_speed", "m/s", "float", "time average after the burn-in of the mean speed"),
    ("collided", "1", "bool", "1 if a collision happened"),
    ("min_spacing", "m", "float", "smallest spacing of the run"),
    ("min_speed", "m/s", "float", "smallest speed of the run"),
    ("final_mean_speed", "m/s", "float", "mean speed of the last logged state"),
    ("emergency_braking_steps", "1", "int", "integration steps in emergency braking (all "
     "vehicles)"),
    ("events", "1", "int", "recorded events (emergency-braking onsets, collisions)"),
    ("steps", "1", "int", "integration steps done"),
    ("formation_J", "s^3/m^2", "float", "J2 of a searched (optimal or worst) formation, NaN "
     "otherwise"),
)

#: Text fields of a record besides the metrics, with their descriptions.
TEXT_FIELDS = (("avs", "AV ids of the run, \"3,8,13\""),
               ("formation_kind", "uniform, platoon, abnormal or none (spec §6)"),
               ("formation_method", "how the AV ids were chosen: ids, uniform, platoon, "
                                    "random, or the search exhaustive | greedy"),
               ("status", "ok, collided or failed"),
               ("error", "error of a failed run (\"\" otherwise)"))

_FILL = {"float": math.nan, "bool": False, "int": -1}
_NOT_FROM_RUN = ("formation_J",)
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
    """The formation fields of a record: ``avs``, ``formation_kind``, ``formation_method``,
    ``formation_J``."""
    from ..model.formation import classify

    f = scenario.formation
    avs = f["avs"]
    return {"avs": ",".join(map(str, avs)),
            "formation_kind": classify(scenario.n, avs) if avs else "none",
            "formation_method": f["method"], "formation_J": float(f["J"])}


def run_record(index, run_id, run, sim_time):
    """The record of a finished run."""
    metrics = {name: _plain(run.metrics[name]) for name, _, _, _ in METRICS
               if name not in _NOT_FROM_RUN}
    return {"index": index, "run_id": run_id, "status": run.status, "error": "",
            "sim_time": sim_time, **metrics, **_formation(run.scenario)}


def failed_record(index, run_id, error, scenario=None, sim_time=0.0):
    """The record of a run that failed with ``error`` (an exception)."""
    formation = {"avs": "", "formation_kind": "none", "formation_method": "",
                 "formation_J": math.nan}
    if scenario is not None:
        try:
            formation = _formation(scenario)
        except Exception:  # the formation itself may be what failed
            pass
    return {"index": index, "run_id": run_id, "status": "failed",
            "error": f"{type(error).__name__}: {error}", "sim_time": sim_time,
            **empty_metrics(), **formation}
