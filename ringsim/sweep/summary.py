"""The summary of a finished sweep: per-formation statistics and wins (see
:func:`summarise`).

Runs are grouped by formation — the values of the axis ``formation`` (a named axis), else
``av.formation``, else ``av.ids``, else the formation kind of each run.  Per group: runs,
failed, collided, settled, mean and median settling time (over settled runs) and LQ cost (over
runs that neither failed nor collided).  *Wins*: points that agree on every other axis (for
the paper sweep: the same perturbed vehicle) are compared, and the group with the strictly
lowest settling time (LQ cost) wins; a run that failed, collided or did not settle counts as
+inf; equal lowest values are a tie.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["summarise", "format_summary", "group_axis", "GROUP_AXES"]

#: Axes that name the formation of a run, in order of preference.
GROUP_AXES = ("formation", "av.formation", "av.ids")


def group_axis(sweep):
    """The axis the summary groups by (see the module docstring), or None."""
    for name in GROUP_AXES:
        if name in sweep.axis_keys:
            return name
    return None


def _label(value):
    if isinstance(value, str):
        return value
    if isinstance(value, list):
        return ",".join(str(v) for v in value)
    return str(value)


def _stats(values):
    # None (not NaN) for an empty group: the summary is stored as strict JSON.
    arr = np.asarray(values, dtype=float)
    if arr.size == 0:
        return None, None
    return float(arr.mean()), float(np.median(arr))


def summarise(sweep, records):
    """Per-formation statistics and wins of a finished sweep (see the module docstring).

    Parameters
    ----------
    sweep : Sweep
    records : sequence of dict
        One per point, by index.

    Returns
    -------
    dict
        ``group_by`` (axis, or "formation_kind"), ``compare_over`` (the other axes),
        ``comparisons``, ``ties_settling_time``, ``ties_lq_cost`` and ``groups``: per group
        ``runs``, ``failed``, ``collided``, ``settled``, ``settling_time_mean``,
        ``settling_time_median`` [s], ``lq_cost_mean``, ``lq_cost_median`` (None when the
        group has no such run),
        ``wins_settling_time``, ``wins_lq_cost``.
    """
    axis = group_axis(sweep)
    if axis is not None:
        j = sweep.axis_keys.index(axis)
        labels = [_label(sweep.coords(r["index"])[j][1]) for r in records]
        others = [i for i in range(len(sweep.axes)) if i != j]
    else:
        labels = [r["formation_kind"] for r in records]
        others = None
    order = list(dict.fromkeys(labels))
    groups = {}
    for g in order:
        recs = [r for r, lab in zip(records, labels) if lab == g]
        good = [r for r in recs if r["status"] == "ok"]
        st_mean, st_median = _stats([r["settling_time"] for r in recs
                                     if r["status"] != "failed" and r["settled"]])
        lq_mean, lq_median = _stats([r["lq_cost"] for r in good])
        groups[g] = {"runs": len(recs), "failed": sum(r["status"] == "failed" for r in recs),
                     "collided": sum(r["status"] == "collided" for r in recs),
                     "settled": sum(bool(r["settled"]) for r in recs
                                    if r["status"] != "failed"),
                     "settling_time_mean": st_mean, "settling_time_median": st_median,
                     "lq_cost_mean": lq_mean, "lq_cost_median": lq_median,
                     "wins_settling_time": 0, "wins_lq_cost": 0}
    out = {"group_by": axis or "formation_kind",
           "compare_over": [sweep.axis_keys[i] for i in others] if others is not None else [],
           "comparisons": 0, "ties_settling_time": 0, "ties_lq_cost": 0, "groups": groups}
    if others is None or len(order) < 2:
        return out
    cells = {}
    for r, lab in zip(records, labels):
        coords = sweep.coords(r["index"])
        cell = tuple(repr(coords[i][1]) for i in others)
        cells.setdefault(cell, {})[lab] = r
    for runs in cells.values():
        if len(runs) < 2:
            continue
        out["comparisons"] += 1
        for metric, ok in (("settling_time", lambda r: r["status"] == "ok" and r["settled"]),
                           ("lq_cost", lambda r: r["status"] == "ok")):
            score = {g: (r[metric] if ok(r) else math.inf) for g, r in runs.items()}
            best = min(score.values())
            winners = [g for g, s in score.items() if s == best]
            if len(winners) == 1 and math.isfinite(best):
                groups[winners[0]][f"wins_{metric}"] += 1
            else:
                out[f"ties_{metric}"] += 1
    return out


def format_summary(summary):
    """The summary as a fixed-width text table (one line per group)."""
    head = ("group", "runs", "failed", "collided", "settled", "ts_mean[s]", "ts_median[s]",
            "lq_mean", "lq_median", "wins_ts", "wins_lq")
    rows = [head]
    for g, s in summary["groups"].items():
        rows.append((g, *(str(s[k]) for k in ("runs", "failed", "collided", "settled")),
                     *("-" if s[k] is None else f"{s[k]:.4g}"
                       for k in ("settling_time_mean", "settling_time_median", "lq_cost_mean",
                                 "lq_cost_median")),
                     str(s["wins_settling_time"]), str(s["wins_lq_cost"])))
    widths = [max(len(r[i]) for r in rows) for i in range(len(head))]
    lines = ["  ".join(c.rjust(w) for c, w in zip(r, widths)) for r in rows]
    lines.append(f"grouped by {summary['group_by']}; {summary['comparisons']} comparisons "
                 f"over {', '.join(summary['compare_over']) or '-'}; ties: settling time "
                 f"{summary['ties_settling_time']}, LQ cost {summary['ties_lq_cost']}")
    return "\n".join(lines)
