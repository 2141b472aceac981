"""The summary of a finished sweep: per-formation statistics, wins and paired comparisons
(see :func:`summarise`).

Runs are grouped by formation — the values of the axis ``formation`` (a named axis), else
``av.formation``, else ``av.ids``, else the formation kind of each run.  Per group: runs,
failed, collided, settled, mean and median settling time (over settled runs) and LQ cost (over
runs that neither failed nor collided).  *Wins*: points that agree on every other axis (for
the paper sweep: the same perturbed vehicle) are compared, and the group with the strictly
lowest settling time (LQ cost) wins; a run that failed, collided or did not settle counts as
+inf; equal lowest values are a tie.

**Statistics** (spec §8a, :mod:`ringsim.sweep.statistics`): for every metric of
:data:`STAT_METRICS`, per group the count, mean, median and 95 % confidence interval of the
mean; for every pair of groups, paired comparisons at equal other coordinates (wins, mean
paired difference with its 95 % interval, Wilcoxon signed-rank p-value).  When the sweep
declares replicate axes (``replicates = ["hdv.seed"]``: driver draws, noise seeds), the same
is reported per value of the remaining axes (the *x* of a figure), over the replicates.  A
metric's value counts only where it is defined: the settling time of settled runs (not under
noise), the costs and speeds of runs that neither failed nor collided, the minimum spacing of
runs that did not fail.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from .statistics import describe, paired_many

__all__ = ["summarise", "format_summary", "group_axis", "GROUP_AXES", "STAT_METRICS",
           "metric_value"]

#: Metrics the statistics are reported for.
STAT_METRICS = ("settling_time", "lq_cost", "lq_cost_rate", "speed_std", "mean_speed",
                "min_spacing")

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


def metric_value(record, metric):
    """The value of ``metric`` in ``record`` where it is defined (see the module docstring),
    else NaN."""
    status = record["status"]
    if metric == "settling_time":
        ok = status == "ok" and record["settled"] and record.get("settling_applicable", True)
    elif metric == "min_spacing":
        ok = status != "failed"
    else:
        ok = status == "ok"
    value = record.get(metric)
    return float(value) if ok and value is not None else math.nan


def _statistics(records, labels, order):
    return {g: {m: describe([metric_value(r, m) for r, lab in zip(records, labels) if lab == g])
                for m in STAT_METRICS} for g in order}


def _paired(cells_list, order):
    """Paired comparisons of every pair of groups, for each ``cells`` ({cell: {group: record}})
    of ``cells_list``; the tests of all run in one :func:`~.statistics.paired_many`."""
    layout, samples = [], []
    for cells in cells_list:
        entries = []
        for a, b in itertools.combinations(order, 2):
            both = [runs for runs in cells.values() if a in runs and b in runs]
            entries.append(({"a": a, "b": b}, len(samples)))
            samples.extend(([metric_value(runs[a], m) for runs in both],
                            [metric_value(runs[b], m) for runs in both]) for m in STAT_METRICS)
        layout.append(entries)
    results = paired_many(samples)
    return [[{**head, **dict(zip(STAT_METRICS, results[k:k + len(STAT_METRICS)]))}
             for head, k in entries] for entries in layout]


def _replicate_cells(sweep, records, labels, order, group_index):
    """Per value of the non-replicate axes: statistics over the replicates and paired
    comparisons."""
    rep = [sweep.axis_keys.index(k) for k in sweep.replicates]
    x_axes = [i for i in range(len(sweep.axes)) if i != group_index and i not in rep]
    by_x = {}
    for r, lab in zip(records, labels):
        coords = sweep.coords(r["index"])
        x = tuple(coords[i][1] for i in x_axes)
        rkey = tuple(repr(coords[i][1]) for i in rep)
        by_x.setdefault(tuple(repr(v) for v in x), (x, [], {}))
        entry = by_x[tuple(repr(v) for v in x)]
        entry[1].append((r, lab))
        entry[2].setdefault(rkey, {})[lab] = r
    cells = []
    comparisons = _paired([replicate_cells for _, _, replicate_cells in by_x.values()], order)
    for (x, pairs, _), compared in zip(by_x.values(), comparisons):
        recs = [r for r, _ in pairs]
        labs = [lab for _, lab in pairs]
        cells.append({"x": {sweep.axis_keys[i]: v for i, v in zip(x_axes, x)},
                      "groups": _statistics(recs, labs, order), "paired": compared})
    return [sweep.axis_keys[i] for i in x_axes], cells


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
           "replicates": list(sweep.replicates), "comparisons": 0, "ties_settling_time": 0,
           "ties_lq_cost": 0, "groups": groups,
           "statistics": _statistics(records, labels, order)}
    if others is None or len(order) < 2:
        return out
    cells = {}
    for r, lab in zip(records, labels):
        coords = sweep.coords(r["index"])
        cell = tuple(repr(coords[i][1]) for i in others)
        cells.setdefault(cell, {})[lab] = r
    out["paired"] = _paired([cells], order)[0]
    if sweep.replicates:
        out["x_axes"], out["cells"] = _replicate_cells(sweep, records, labels, order, j)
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
    for g, stats in summary.get("statistics", {}).items():
        parts = [f"{m} {_ci(stats[m])}" for m in ("settling_time", "lq_cost") if stats[m]["n"]]
        if parts:
            lines.append(f"{g}: mean [95 % CI] " + "; ".join(parts))
    for p in summary.get("paired", []):
        for m in ("settling_time", "lq_cost"):
            c = p[m]
            if c["n"]:
                pv = "-" if c["wilcoxon_p"] is None else f"{c['wilcoxon_p']:.3g}"
                lines.append(f"paired {m}, {p['a']} − {p['b']}: {_g(c['mean_difference'])} "
                             f"{_interval(c['ci95'])} over {c['n']} pairs, wins "
                             f"{c['wins_a']}:{c['wins_b']}, Wilcoxon p = {pv}")
    return "\n".join(lines)


def _g(x):
    return "-" if x is None else f"{x:.4g}"


def _interval(ci):
    return "[-]" if ci is None else f"[{ci[0]:.4g}, {ci[1]:.4g}]"


def _ci(stats):
    return f"{_g(stats['mean'])} {_interval(stats['ci95'])} (n = {stats['n']})"
