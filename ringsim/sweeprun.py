"""Running a sweep: gains designed once per design, runs farmed out, results journaled, summary.

:func:`run_sweep` is what ``ringsim sweep`` calls::

    from ringsim.sweep import load_sweep
    from ringsim.sweeprun import run_sweep
    result = run_sweep(load_sweep("scenarios/paper_sweep.toml"), "sweep.h5", workers=2)
    result.summary["groups"]["uniform"]["settling_time_median"]

How it runs:

1. The H2 gain of every distinct *design* — everything :func:`~ringsim.simulation.design_gain`
   depends on: n, the AV ids, the HDV model and nominal parameters, v* and γ — is designed once,
   by the driver, and shipped with the runs that use it.  Designing in the driver also keeps
   the gains (hence the runs) bitwise identical whatever the executor or the worker count.
   A design that fails marks its runs failed.
2. Runs are sent in small chunks to the executor (:mod:`ringsim.executors`); workers return
   only the metrics (and the trajectories with ``save_trajectories``).
3. The driver alone writes: each result is journaled as it arrives in the work directory
   (:mod:`ringsim.sweepwork`); a killed sweep resumed with ``resume=True`` runs only the
   points missing from the journal.  When all are done, the final file is written atomically
   (:func:`ringsim.sweepfile.write_sweep`), rows by index, and the work directory removed.

A run raising a :class:`~ringsim.errors.RingsimError` (a non-finite state, a gains file that
cannot be read, ...) is recorded as ``failed`` with its message; a collision is a result
(status ``collided``).  Any other exception stops the sweep (the journal keeps what finished).

**Summary** (:func:`summarise`): runs are grouped by formation — the values of the axis
``formation`` (a named axis), else ``av.formation``, else ``av.ids``, else the formation kind
of each run.  Per group: runs, failed, collided, settled, mean and median settling time (over
settled runs) and LQ cost (over runs that neither failed nor collided).  *Wins*: points that
agree on every other axis (for the paper sweep: the same perturbed vehicle) are compared, and
the group with the strictly lowest settling time (LQ cost) wins; a run that failed, collided
or did not settle counts as +inf; equal lowest values are a tie.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import ParameterError, ResultFileError, RingsimError, SweepError
from .sweepfile import METRICS, empty_metrics

__all__ = ["run_sweep", "SweepOutcome", "summarise", "format_summary"]

_METRIC_NAMES = tuple(m[0] for m in METRICS)
_GROUP_AXES = ("formation", "av.formation", "av.ids")


# -- the task a worker runs ------------------------------------------------------------------

def _plain(value):
    """numpy scalars to Python, for JSON."""
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return float(value)
    return value


def run_chunk(tasks, gains, trajectories=False):
    """Simulate a chunk of points (executes in a worker).

    Parameters
    ----------
    tasks : list of (int, str, Scenario, str or None)
        ``(index, run_id, scenario, design key)``.
    gains : dict of str to ndarray (k, 2n)
        The designed gain of each design key of the chunk.
    trajectories : bool
        Also return ``time``, ``position`` and ``velocity`` of each run.

    Returns
    -------
    list of dict
        One record per task: ``index``, ``run_id``, ``status``, ``error``, ``sim_time`` [s],
        the metrics of :data:`ringsim.sweepfile.METRICS`, and ``trajectory`` if asked.
    """
    from .simulation import simulate

    out = []
    for index, rid, scenario, key in tasks:
        t0 = time.perf_counter()
        try:
            run = simulate(scenario, gains=None if key is None else gains[key])
        except RingsimError as exc:
            out.append({"index": index, "run_id": rid, "status": "failed",
                        "error": f"{type(exc).__name__}: {exc}",
                        "sim_time": time.perf_counter() - t0, **empty_metrics()})
            continue
        sim_time = time.perf_counter() - t0
        metrics = {k: _plain(run.metrics[k]) for k in _METRIC_NAMES}
        rec = {"index": index, "run_id": rid,
               "status": "collided" if metrics["collided"] else "ok", "error": "",
               "sim_time": sim_time, **metrics}
        if trajectories:
            rec["trajectory"] = {"time": run.time, "position": run.position,
                                 "velocity": run.velocity}
        out.append(rec)
    return out


# -- designs ---------------------------------------------------------------------------------

def design_key(scenario):
    """``(key, v_eq)``: what the scenario's H2 design depends on, or ``(None, None)``.

    Only ``controller = "h2"`` designs a gain; v* is the scenario's (solved from the drawn
    population when ``ring.length`` is given, as :func:`~ringsim.simulation.design_gain` does).
    """
    if scenario.av.controller != "h2":
        return None, None
    from .simulation import draw_population, solve_equilibrium
    from .sweep import canonical_json

    v_eq = float(solve_equilibrium(scenario, draw_population(scenario)).v_eq)
    key = canonical_json([scenario.n, list(scenario.avs), scenario.hdv.model,
                          [[k, v] for k, v in scenario.hdv.params], v_eq,
                          list(scenario.av.gamma)])
    return key, v_eq


def _design_groups(points):
    """``{key: (v_eq, [points])}`` in order of first appearance, and the points without one."""
    groups, free = {}, []
    for p in points:
        key, v_eq = design_key(p.scenario)
        if key is None:
            free.append(p)
        else:
            groups.setdefault(key, (v_eq, []))[1].append(p)
    return groups, free


# -- summary ---------------------------------------------------------------------------------

def group_axis(sweep):
    for name in _GROUP_AXES:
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
    from .formation import classify

    axis = group_axis(sweep)
    if axis is not None:
        j = sweep.axis_keys.index(axis)
        labels = [_label(p.coords[j][1]) for p in sweep.points]
        others = [i for i in range(len(sweep.axes)) if i != j]
    else:
        labels = [classify(p.scenario.n, p.scenario.avs) if p.scenario.avs else "none"
                  for p in sweep.points]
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
    for p, r, lab in zip(sweep.points, records, labels):
        cell = tuple(repr(p.coords[i][1]) for i in others)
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


# -- the driver ------------------------------------------------------------------------------

@dataclass(frozen=True)
class SweepOutcome:
    """What :func:`run_sweep` did.

    Attributes
    ----------
    path : Path
        The sweep file.
    n_runs : int
        Points of the sweep.
    ran : int
        Runs simulated by this call.
    reused : int
        Runs taken from the journal of an interrupted sweep (``resume``).
    already_complete : bool
        ``resume`` found the finished file: nothing ran.
    failed, collided : int
        Runs of the whole sweep with that status.
    designs : int
        Gains designed by this call.
    executor : str
    wall_time : float
        [s] of this call.
    sim_time : float
        Sum of the in-worker simulate() times of the runs of this call [s].
    summary : dict
        See :func:`summarise`.
    """

    path: Path
    n_runs: int
    ran: int
    reused: int
    already_complete: bool
    failed: int
    collided: int
    designs: int
    executor: str
    wall_time: float
    sim_time: float
    summary: dict


def _finished(path, sweep, start):
    from .sweepfile import read_sweep

    data = read_sweep(path)
    if data.attrs.get("sweep_hash") != sweep.hash:
        raise SweepError(f"{path} holds a different sweep (definition hash "
                         f"{str(data.attrs.get('sweep_hash'))[:12]}…, this sweep file "
                         f"{sweep.hash[:12]}…); pass --force to replace it or choose "
                         f"another -o")
    status = list(data.columns["status"])
    return SweepOutcome(path=Path(path), n_runs=data.n_runs, ran=0, reused=data.n_runs,
                        already_complete=True, failed=status.count("failed"),
                        collided=status.count("collided"), designs=0,
                        executor=str(data.attrs.get("executor", "")),
                        wall_time=time.perf_counter() - start, sim_time=0.0,
                        summary=data.summary)


def _chunks(items, size):
    return [items[i:i + size] for i in range(0, len(items), size)]


def _open_work(work, sweep, resume, force, save_trajectories):
    """Check or create the work directory; whether it was created now."""
    if work.exists() and not (resume or force):
        meta = work.meta()
        raise SweepError(f"an interrupted sweep is in {work.path} ({meta.get('n_runs')} runs); "
                         f"pass --resume to continue it or --force to start over")
    if work.exists() and resume:
        meta = work.meta()
        if meta.get("sweep_hash") != sweep.hash:
            raise SweepError(f"the interrupted sweep in {work.path} has a different "
                             f"definition (hash {str(meta.get('sweep_hash'))[:12]}…, this sweep "
                             f"file {sweep.hash[:12]}…); pass --force to start over")
        if bool(meta.get("save_trajectories")) != bool(save_trajectories):
            state = "with" if meta.get("save_trajectories") else "without"
            raise SweepError(f"the interrupted sweep in {work.path} was started {state} "
                             f"--save-trajectories; resume it the same way")
        return False
    work.create(sweep, save_trajectories)
    return True


def _submit(ex, pending, size, save_trajectories, record):
    """Design each distinct gain (driver) and submit its runs; ``(futures, designs)``.

    Each design's runs are submitted as soon as it is ready, so the workers start while the
    driver designs the next one.  A design that fails is recorded as its runs' failure.
    """
    from .simulation import design_gain

    groups, free = _design_groups(pending)
    futures, designs = [], 0
    for key, (v_eq, group) in groups.items():
        try:
            K = design_gain(group[0].scenario, v_eq=v_eq).K
            designs += 1
        except RingsimError as exc:
            for p in group:
                record({"index": p.index, "run_id": p.run_id, "status": "failed",
                        "error": f"{type(exc).__name__}: {exc}", "sim_time": 0.0,
                        **empty_metrics()})
            continue
        futures += [ex.submit(run_chunk, [(p.index, p.run_id, p.scenario, key) for p in chunk],
                              {key: K}, save_trajectories) for chunk in _chunks(group, size)]
    futures += [ex.submit(run_chunk, [(p.index, p.run_id, p.scenario, None) for p in chunk], {},
                          save_trajectories) for chunk in _chunks(free, size)]
    return futures, designs


def run_sweep(sweep, output, workers=None, scheduler=None, dask_local=False, resume=False,
              force=False, save_trajectories=False, progress=None, chunksize=None,
              executor=None):
    """Run every point of a sweep and write the sweep file.

    Parameters
    ----------
    sweep : Sweep or str or Path
        A loaded sweep or the path of a sweep file.
    output : str or Path
        The sweep file to write (HDF5).
    workers : int, optional
        Local workers (default every core); 1 runs serially in-process; with ``dask_local``
        the LocalCluster size.
    scheduler : str, optional
        Address of a Dask scheduler to send the runs to.
    dask_local : bool
        Run on a new Dask LocalCluster.
    resume : bool
        Continue an interrupted sweep from its work directory (a fresh start if there is
        none); on a finished file, check it is this sweep and return.
    force : bool
        Replace a finished file or discard an interrupted sweep.
    save_trajectories : bool
        Store position and velocity of every run.
    progress : bool, optional
        tqdm bar on stderr; default: when stderr is a terminal.
    chunksize : int, optional
        Runs per task (default: about 4 tasks per worker, at most 8 runs each).
    executor : object, optional
        An executor of :mod:`ringsim.executors` to use instead of the options above (not
        closed by this call).

    Returns
    -------
    SweepOutcome
    """
    from tqdm import tqdm

    from .executors import make_executor
    from .sweep import Sweep, load_sweep
    from .sweepfile import write_sweep
    from .sweepwork import WorkDir

    start = time.perf_counter()
    if not isinstance(sweep, Sweep):
        sweep = load_sweep(sweep)
    if resume and force:
        raise ParameterError("give --resume or --force, not both")
    from ._h5util import check_writable

    output = check_writable(output, force=True)  # the folder; existence is handled below
    work = WorkDir(output)
    if output.exists() and not force:
        if resume:
            outcome = _finished(output, sweep, start)
            if work.exists():  # killed between the final rename and the clean-up
                work.remove()
            return outcome
        raise ResultFileError(f"{output} exists; pass --force to overwrite it or --resume "
                              f"to check it is complete")
    fresh = _open_work(work, sweep, resume, force, save_trajectories)

    points = sweep.points
    own_executor = executor is None
    with work.locked():
        records = work.records(points)
        reused = len(records)
        pending = [p for p in points if p.index not in records]
        bar = tqdm(total=len(points), initial=reused, unit="run", desc="sweep",
                   file=sys.stderr, disable=(not sys.stderr.isatty()) if progress is None
                   else not progress, smoothing=0.1)
        ran, sim_time, designs = 0, 0.0, 0

        def record(rec):
            nonlocal ran, sim_time
            traj = rec.pop("trajectory", None)
            work.append(rec, traj)
            records[rec["index"]] = rec
            ran += 1
            sim_time += rec.get("sim_time", 0.0)
            bar.update()

        ex = None
        try:
            if pending:
                ex = executor or make_executor(workers, scheduler, dask_local)
                size = chunksize or max(1, min(8, math.ceil(len(pending) / (4 * ex.workers))))
                futures, designs = _submit(ex, pending, size, save_trajectories, record)
                for fut in ex.as_completed(futures):
                    for rec in fut.result():
                        record(rec)
            description = ex.describe() if ex is not None else "none (all runs journaled)"
        except BaseException:
            bar.close()
            if ex is not None and own_executor:
                ex.close(cancel=True)
                ex = None
            if fresh and not records:  # e.g. no scheduler: leave nothing to --resume
                work.remove()
            else:
                work.close()
            raise
        finally:
            if ex is not None and own_executor:
                ex.close()
        bar.close()
        work.close()
        ordered = [records[p.index] for p in points]
        summary = summarise(sweep, ordered)
        write_sweep(output, sweep, ordered,
                    trajectory=work.trajectory if save_trajectories else None,
                    summary=summary, executor=description, force=force)
        work.remove()
    status = [r["status"] for r in ordered]
    return SweepOutcome(path=output, n_runs=len(points), ran=ran, reused=reused,
                        already_complete=False, failed=status.count("failed"),
                        collided=status.count("collided"), designs=designs,
                        executor=description, wall_time=time.perf_counter() - start,
                        sim_time=sim_time, summary=summary)
