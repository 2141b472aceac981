"""Figures of a sweep: metrics against the swept axis per formation, and the figures of
``ringsim sweep --plot``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import ParameterError
from .runs import trajectories
from .style import COLUMN, DOUBLE, FORMATION_COLOURS, PALETTE, new_figure, save, style, styled

__all__ = ["sweep_comparison", "sweep_table_for_plot", "sweep_figures", "sweep_figure_paths"]


@styled
def sweep_comparison(table, avs=None, x="perturbed_vehicle", group="formation",
                     metrics=("settling_time", "lq_cost")):
    """Metrics against the perturbed vehicle, one line per formation, AV positions marked.

    Parameters
    ----------
    table : mapping of str to array, or pandas.DataFrame
        One row per run with columns ``x``, ``group`` and each of ``metrics``.
    avs : dict of str to sequence of int, optional
        AV ids of each formation, drawn as ticks along the bottom of each panel.
    x, group : str
        Column of the perturbed-vehicle id and of the formation name.
    metrics : sequence of str
        Columns to plot, one panel each (``settling_time`` [s], ``lq_cost`` [-]).
    """
    cols = {c: np.asarray(table[c]) for c in (x, group, *metrics)}
    names = [str(g) for g in dict.fromkeys(cols[group].tolist())]
    if not names:
        raise ParameterError("the sweep table has no rows to plot")
    labels = {"settling_time": "settling time [s]", "lq_cost": "LQ cost [-]",
              "min_spacing": "minimum spacing [m]", "min_speed": "minimum speed [m/s]"}
    fig, axes = new_figure(1, len(metrics), width=DOUBLE if len(metrics) > 1 else COLUMN,
                        height=2.5, squeeze=False)
    for ax, metric in zip(axes[0], metrics):
        for j, name in enumerate(names):
            sel = cols[group].astype(str) == name
            order = np.argsort(cols[x][sel])
            colour = FORMATION_COLOURS.get(name, PALETTE[(j + 2) % 7])
            ax.plot(cols[x][sel][order], cols[metric][sel][order].astype(float), marker="o",
                    ms=2.5, color=colour, label=name)
        ax.set_xlabel("perturbed vehicle id" if x in ("perturbed_vehicle",
                                                       "perturbation.1.vehicle") else x)
        ax.set_ylabel(labels.get(metric, metric))
        if avs:
            lo = ax.get_ylim()[0]
            for j, name in enumerate(names):
                ids = np.asarray(avs.get(name, ()), dtype=float)
                colour = FORMATION_COLOURS.get(name, PALETTE[(j + 2) % 7])
                ax.plot(ids, np.full(ids.size, lo), linestyle="none", marker="|" if j else "^",
                        ms=7 if j else 4, color=colour, clip_on=False,
                        label=f"AVs ({name})")
        style(ax)
    handles, labels_ = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels_, loc="outside upper center", ncols=len(labels_), frameon=False)
    return fig


def _sweep_layout(data):
    """``(x column, group column)`` of a sweep: the summary's comparison axes, else the axes."""
    s = data.summary or {}
    group = s.get("group_by") or (data.axes[0] if len(data.axes) > 1 else None)
    over = [a for a in (s.get("compare_over") or data.axes) if a != group]
    if not over:
        raise ParameterError(f"sweep {data.path} has no axis to plot against (axes "
                             f"{list(data.axes)})")
    return over[0], group


def sweep_table_for_plot(data):
    """``(table, avs, x)`` for :func:`sweep_comparison` from a :class:`SweepData`.

    ``table`` maps the swept column ``x``, ``formation`` and the metric names to columns (a
    sweep without a formation axis is one group named after its formation kind); ``avs`` maps
    each group to its AV ids.
    """
    x, group = _sweep_layout(data)
    cols = data.columns
    names = (np.asarray(cols[group]).astype(str) if group else
             np.asarray(cols["formation_kind"]).astype(str))
    table = {x: np.asarray(cols[x]), "formation": names}
    for m in ("settling_time", "lq_cost", "min_spacing", "min_speed"):
        table[m] = np.asarray(cols[m], dtype=float)
    avs = {}
    for name, ids in zip(names, cols["avs"]):
        avs.setdefault(str(name), [int(i) for i in str(ids).split(",") if i])
    return table, avs, x


def _first_points(sweep, group):
    """``{group value: first point}`` of a sweep (one trajectory figure per formation)."""
    first = {}
    for point in sweep.points:
        first.setdefault(str(dict(point.coords)[group]) if group else "run", point)
    return first


def _safe(name):
    return "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in name)


def sweep_figure_paths(sweep, out_dir):
    """Every file :func:`sweep_figures` writes for ``sweep`` into ``out_dir``.

    One trajectory per value of the sweep's grouping axis (``formation``; the summary's
    grouping), so the paths can be checked before the sweep runs.
    """
    from ..sweep.summary import group_axis

    out_dir = Path(out_dir)
    paths = [out_dir / "comparison.png"]
    for name in _first_points(sweep, group_axis(sweep)):
        paths += [out_dir / f"run_{_safe(name)}.h5", out_dir / f"trajectories_{_safe(name)}.png"]
    return paths


def sweep_figures(sweep, sweep_file, out_dir, force=False):
    """Write the figures of a finished sweep into ``out_dir``; returns ``[(path, caption)]``.

    The comparison of every formation against the swept axis, and the trajectories (with their
    run files) of the first point of each formation, simulated again from the sweep
    definition — the runs are deterministic, so they are the runs of the table.  Existing
    files are refused unless ``force``.
    """
    from ..io.atomic import check_output
    from ..sim.runfile import write_run
    from ..sim.simulation import simulate
    from ..sweep.sweepfile import read_sweep

    out_dir = Path(out_dir)
    for path in sweep_figure_paths(sweep, out_dir):
        check_output(path, force)
    data = read_sweep(sweep_file)
    table, avs, x = sweep_table_for_plot(data)
    written = []
    path = out_dir / "comparison.png"
    save(sweep_comparison(table, avs=avs, x=x), path)
    written.append((path, f"Settling time and LQ cost against {x}, "
                          f"{' vs '.join(avs)}; markers along the axis: AV positions"))
    from ..sweep.summary import group_axis

    for name, point in _first_points(sweep, group_axis(sweep)).items():
        run = simulate(point.scenario)
        write_run(out_dir / f"run_{_safe(name)}.h5", run, force=force)
        path = out_dir / f"trajectories_{_safe(name)}.png"
        save(trajectories(run), path)
        written.append((path, f"Time–space diagram and speeds, {name} ({point.label})"))
    return written
