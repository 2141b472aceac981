"""Figures: one function per figure, each returns a :class:`matplotlib.figure.Figure`.

Sized for a journal column (3.5 in wide; two-panel figures 7 in), labelled axes with units and
the Okabe–Ito colour-blind-safe palette; the sequential speed map is ``viridis``.  Functions take
the objects the library returns (:class:`~ringsim.simulation.Run`, the sweep table, study results)
so a user can restyle any figure; :func:`save` writes PNG, PDF or SVG by extension.
"""

from __future__ import annotations

import functools
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.collections import LineCollection

from .errors import ParameterError

__all__ = ["time_space_diagram", "velocity_profiles", "trajectories", "ring_snapshot",
           "animate_ring", "sweep_comparison", "pole_map", "marginal_gains", "grid_classes",
           "size_study", "save", "sweep_table_for_plot", "sweep_figures", "sweep_figure_paths",
           "PALETTE"]

#: Okabe–Ito colours (colour-blind safe), in the order used for series.
PALETTE = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#F0E442",
           "#000000")
FORMATION_COLOURS = {"uniform": PALETTE[0], "platoon": PALETTE[1], "abnormal": PALETTE[2]}
COLUMN = 3.5   # single-column width [in]
DOUBLE = 7.0   # double-column width [in]
_RC = {"font.size": 8, "axes.labelsize": 8, "axes.titlesize": 8, "legend.fontsize": 7,
       "xtick.labelsize": 7, "ytick.labelsize": 7, "lines.linewidth": 0.9, "figure.dpi": 150,
       "savefig.dpi": 300, "savefig.bbox": "tight"}


def _styled(fn):
    """Run a figure function under the package's rc settings (fonts sized for a column)."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with plt.rc_context(_RC):
            return fn(*args, **kwargs)

    return wrapper


def _figure(nrows=1, ncols=1, width=COLUMN, height=2.4, **kw):
    return plt.subplots(nrows, ncols, figsize=(width, height), layout="constrained", **kw)


def _style(ax):
    ax.grid(True, lw=0.3, alpha=0.5)
    for side in ("top", "right"):
        ax.spines[side].set_visible(False)
    ax.tick_params(labelsize=7)
    ax.xaxis.label.set_size(8)
    ax.yaxis.label.set_size(8)
    ax.title.set_size(8)


def save(fig, path):
    """Write ``fig`` to ``path`` (format from the extension: .png, .pdf, .svg) and close it."""
    path = Path(path)
    if path.suffix.lower() not in (".png", ".pdf", ".svg"):
        raise ParameterError(f"figure file {path} must end in .png, .pdf or .svg")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=300, bbox_inches="tight")
    plt.close(fig)
    return path


def _speed_norm(run):
    """Colour scale over the speeds that occur (a 0..v_max scale washes the wave out)."""
    v = run.velocity[np.isfinite(run.velocity)]
    lo, hi = (float(v.min()), float(v.max())) if v.size else (0.0, 1.0)
    return plt.Normalize(lo, max(hi, lo + 1e-3))


def _perturbation_windows(run):
    return [(p.start, p.start + p.duration, p.vehicle) for p in run.scenario.perturbations]


# -- single runs ------------------------------------------------------------------------------
@_styled
def time_space_diagram(run, ax=None, max_points=400):
    """Position along the ring against time, coloured by speed; AV trajectories in black.

    Parameters
    ----------
    run : Run
    ax : matplotlib Axes, optional
    max_points : int
        Samples per vehicle drawn (the log is decimated evenly beyond that).
    """
    fig, ax = (ax.figure, ax) if ax is not None else _figure(height=2.6)
    L = run.equilibrium.length
    step = max(1, run.time.size // max_points)
    t = run.time[::step]
    pos = np.mod(run.position[::step], L)
    vel = run.velocity[::step]
    segs, cols, av_segs = [], [], []
    for i in range(run.n):
        x, y, c = t, pos[:, i], vel[:, i]
        ok = np.isfinite(y)
        x, y, c = x[ok], y[ok], c[ok]
        pts = np.stack([x, y], axis=1)
        seg = np.stack([pts[:-1], pts[1:]], axis=1)
        keep = np.abs(np.diff(y)) < 0.5 * L  # drop the jump where the vehicle wraps round
        (av_segs if run.is_av[i] else segs).append(seg[keep])
        if not run.is_av[i]:
            cols.append(0.5 * (c[:-1] + c[1:])[keep])
    hdv = LineCollection(np.concatenate(segs) if segs else np.zeros((0, 2, 2)),
                         cmap="viridis", norm=_speed_norm(run), linewidths=0.6)
    hdv.set_array(np.concatenate(cols) if cols else np.zeros(0))
    ax.add_collection(hdv)
    if av_segs:
        ax.add_collection(LineCollection(np.concatenate(av_segs), colors="k", linewidths=1.1,
                                         label="AV"))
    for t0, t1, _ in _perturbation_windows(run):
        ax.axvspan(t0, t1, color=PALETTE[1], alpha=0.15, lw=0)
    ax.set_xlim(run.time[0], run.time[-1])
    ax.set_ylim(0, L)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("position on the ring [m]")
    fig.colorbar(hdv, ax=ax, label="speed [m/s]", pad=0.01)
    if av_segs:
        ax.legend(loc="upper right", frameon=True, framealpha=0.8)
    _style(ax)
    return fig


@_styled
def velocity_profiles(run, ax=None):
    """Speed of every vehicle against time: HDVs grey, AVs in colour, braking shaded."""
    fig, ax = (ax.figure, ax) if ax is not None else _figure(height=2.4)
    for i in np.flatnonzero(~run.is_av):
        ax.plot(run.time, run.velocity[:, i], color="0.65", lw=0.5)
    for j, i in enumerate(np.flatnonzero(run.is_av)):
        ax.plot(run.time, run.velocity[:, i], color=PALETTE[j % 7], lw=0.9,
                label="AVs" if j == 0 else None)
    ax.plot([], [], color="0.65", lw=0.5, label="HDVs")
    for k, (t0, t1, veh) in enumerate(_perturbation_windows(run)):
        ax.axvspan(t0, t1, color=PALETTE[1], alpha=0.15, lw=0,
                   label=f"braking (vehicle {veh})" if k == 0 else None)
    ax.set_xlim(run.time[0], run.time[-1])
    ax.set_xlabel("time [s]")
    ax.set_ylabel("speed [m/s]")
    ax.legend(loc="upper right", frameon=True, framealpha=0.8)
    _style(ax)
    return fig


@_styled
def trajectories(run, title=None):
    """Two-panel figure: time–space diagram and velocity profiles of one run."""
    fig, (a, b) = _figure(1, 2, width=DOUBLE, height=2.6)
    time_space_diagram(run, ax=a)
    velocity_profiles(run, ax=b)
    if title is None:
        from .formation import classify

        kind = classify(run.n, run.avs) if run.avs else "all-human"
        m = run.metrics
        st = m.get("settling_time")
        st = "not settled" if st is None or not np.isfinite(st) else f"settling {st:.1f} s"
        title = (f"{kind} formation, n = {run.n}, k = {len(run.avs)}: {st}, "
                 f"LQ cost {m['lq_cost']:.3g}")
    fig.suptitle(title, fontsize=8)
    return fig


@_styled
def ring_snapshot(run, time=None, ax=None):
    """Vehicles on a circle at one time, AVs as squares, coloured by speed."""
    fig, ax = (ax.figure, ax) if ax is not None else _figure(height=COLUMN * 0.85)
    if time is not None and not (np.isfinite(time) and run.time[0] <= time <= run.time[-1]):
        raise ParameterError(f"snapshot time must be within the run, {run.time[0]:g} to "
                             f"{run.time[-1]:g} s, got {time}")
    row = -1 if time is None else int(np.argmin(np.abs(run.time - time)))
    L = run.equilibrium.length
    ang = 2 * np.pi * np.mod(run.position[row], L) / L
    x, y = np.cos(ang), np.sin(ang)
    norm = _speed_norm(run)
    ax.add_patch(plt.Circle((0, 0), 1.0, fill=False, color="0.8", lw=4, zorder=0))
    sc = ax.scatter(x[~run.is_av], y[~run.is_av], c=run.velocity[row, ~run.is_av], cmap="viridis",
                    norm=norm, s=18, marker="o", edgecolors="none", label="HDV")
    ax.scatter(x[run.is_av], y[run.is_av], c=run.velocity[row, run.is_av], cmap="viridis",
               norm=norm, s=36, marker="s", edgecolors="k", linewidths=0.8, label="AV")
    for vid in (1,):
        ax.annotate(str(vid), (1.12 * x[vid - 1], 1.12 * y[vid - 1]), ha="center", va="center",
                    fontsize=6)
    ax.set_aspect("equal")
    ax.set_xlim(-1.25, 1.25)
    ax.set_ylim(-1.25, 1.25)
    ax.axis("off")
    ax.set_title(f"t = {run.time[row]:.1f} s")
    ax.legend(loc="center", frameon=False)
    fig.colorbar(sc, ax=ax, label="speed [m/s]", shrink=0.8)
    return fig


@_styled
def animate_ring(run, path, fps=20, every=5):
    """Write an animation of :func:`ring_snapshot` to ``path`` (.gif with Pillow, .mp4 with ffmpeg).

    Raises :class:`ParameterError` naming the missing writer when it is not available.
    """
    from matplotlib import animation

    path = Path(path)
    writers = {".gif": "pillow", ".mp4": "ffmpeg"}
    writer = writers.get(path.suffix.lower())
    if writer is None:
        raise ParameterError(f"animation file {path} must end in .gif or .mp4")
    if not animation.writers.is_available(writer):
        raise ParameterError(f"the {writer} movie writer is not available for {path.suffix}; "
                             f"install it or use {'.gif' if writer == 'ffmpeg' else '.mp4'}")
    fig = ring_snapshot(run, time=run.time[0])
    ax = fig.axes[0]
    scat_h, scat_a = ax.collections[0], ax.collections[1]
    L = run.equilibrium.length
    rows = range(0, run.time.size, every)

    def frame(r):
        ang = 2 * np.pi * np.mod(run.position[r], L) / L
        xy = np.stack([np.cos(ang), np.sin(ang)], axis=1)
        scat_h.set_offsets(xy[~run.is_av])
        scat_h.set_array(run.velocity[r, ~run.is_av])
        scat_a.set_offsets(xy[run.is_av])
        scat_a.set_array(run.velocity[r, run.is_av])
        ax.set_title(f"t = {run.time[r]:.1f} s")
        return scat_h, scat_a

    anim = animation.FuncAnimation(fig, frame, frames=rows, blit=False)
    path.parent.mkdir(parents=True, exist_ok=True)
    anim.save(path, writer=writer, fps=fps)
    plt.close(fig)
    return path


# -- sweeps -----------------------------------------------------------------------------------
@_styled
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
    fig, axes = _figure(1, len(metrics), width=DOUBLE if len(metrics) > 1 else COLUMN,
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
        _style(ax)
    handles, labels_ = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels_, loc="outside upper center", ncols=len(labels_), frameon=False)
    return fig


# -- linear studies ---------------------------------------------------------------------------
@_styled
def pole_map(designs, labels=None, ax=None):
    """Closed-loop poles of several formations in the complex plane.

    Parameters
    ----------
    designs : sequence of objects with a ``poles`` array, or of complex arrays
        E.g. :class:`~ringsim.linear.CooperativeDesign` / :class:`AccPerformance` results.
    labels : sequence of str, optional
    """
    fig, ax = (ax.figure, ax) if ax is not None else _figure(height=2.6)
    markers = "oxs^vD+*"
    for j, d in enumerate(designs):
        p = np.asarray(getattr(d, "poles", d))
        if labels is not None:
            label = labels[j]
        elif hasattr(d, "ring"):
            from .formation import classify

            label = (f"{classify(d.ring.n, d.ring.avs)} "
                     f"{{{','.join(map(str, d.ring.avs))}}}")
        else:
            label = None
        ax.scatter(p.real, p.imag, s=12, marker=markers[j % len(markers)],
                   facecolors="none" if markers[j % len(markers)] in "osD^v" else None,
                   color=PALETTE[j % 7], linewidths=0.8, label=label)
    ax.axvline(0, color="0.3", lw=0.6)
    ax.set_xlabel("real part [1/s]")
    ax.set_ylabel("imaginary part [rad/s]")
    if labels is not None or any(hasattr(d, "ring") for d in designs):
        ax.legend(frameon=False, loc="best")
    _style(ax)
    return fig


@_styled
def marginal_gains(test, max_chains=20, ax=None):
    """Marginal-gain sequences ``Δ(1 | S_i)`` of the submodularity chain test.

    Parameters
    ----------
    test : ChainTest
        Result of :func:`ringsim.submodular.chain_test`; the first violation is circled.
    """
    fig, ax = (ax.figure, ax) if ax is not None else _figure(height=2.5)
    gains = np.asarray(test.gains)
    size = np.arange(1, gains.shape[1] + 1)
    for c in range(min(max_chains, gains.shape[0])):
        ax.plot(size, gains[c], color=PALETTE[c % 7], lw=0.7, marker="o", ms=1.8, alpha=0.8)
    v = test.first_violation
    if v is not None:
        ax.scatter([len(v.A), len(v.B)], [v.gain_A, v.gain_B], s=50, facecolors="none",
                   edgecolors="k", linewidths=1.0, zorder=5, label="first violation")
        ax.legend(frameon=False)
    ax.set_xlabel("chain position $i$ ($|S_i|$)")
    ax.set_ylabel(r"marginal gain $\Delta(1\,|\,S_i)$ [-]")
    _style(ax)
    return fig


@_styled
def grid_classes(grid, which=("best", "worst")):
    """Class of the best and worst formation over the OVM ``(α, β, s*)`` grid.

    One row per entry of ``which``, one small panel per equilibrium spacing ``s*``: the
    background is the string-stability index ξ over ``(α, β)`` (diverging map, white at
    ξ = 0, the dashed contour), the marker at each grid point is the class of the formation
    (circle uniform, square platoon, triangle abnormal).
    """
    s_eq = np.asarray(grid.s_eq)
    fig, axes = _figure(len(which), s_eq.size, width=DOUBLE, height=1.15 * len(which) + 0.7,
                        squeeze=False, sharex=True, sharey=True)
    xi = np.asarray(grid.xi)
    lim = float(np.nanmax(np.abs(xi))) or 1.0
    norm = plt.Normalize(-lim, lim)
    A, B = np.meshgrid(grid.alpha, grid.beta, indexing="ij")
    marker = {"uniform": "o", "platoon": "s", "abnormal": "^"}
    mesh = None
    for r, w in enumerate(which):
        kinds = np.asarray(grid.extreme_kinds(w))
        for c in range(s_eq.size):
            ax = axes[r][c]
            mesh = ax.pcolormesh(grid.alpha, grid.beta, xi[:, :, c].T, cmap="RdBu", norm=norm,
                                 shading="nearest")
            if np.nanmin(xi[:, :, c]) < 0 < np.nanmax(xi[:, :, c]):
                ax.contour(grid.alpha, grid.beta, xi[:, :, c].T, levels=[0.0], colors="k",
                           linewidths=0.6, linestyles="--")
            for kind, m in marker.items():
                sel = kinds[:, :, c] == kind
                ax.scatter(A[sel], B[sel], marker=m, s=6, facecolors="none", edgecolors="k",
                           linewidths=0.5)
            if r == 0:
                ax.set_title(f"s* = {s_eq[c]:g} m", fontsize=7)
            if r == len(which) - 1:
                ax.set_xlabel(r"$\alpha$ [1/s]", fontsize=7)
            if c == 0:
                ax.set_ylabel(f"{w}\n" + r"$\beta$ [1/s]", fontsize=7)
            ax.tick_params(labelsize=6)
    fig.colorbar(mesh, ax=axes, label=r"string-stability index $\xi$ [1/s]", shrink=0.9,
                 pad=0.01)
    handles = [plt.Line2D([], [], marker=m, ls="none", mfc="none", mec="k", ms=4,
                          label=f"{k}: best {grid.kind_counts(which[0]).get(k, 0)}"
                                + (f", worst {grid.kind_counts(which[-1]).get(k, 0)}"
                                   if len(which) > 1 else ""))
               for k, m in marker.items()]
    fig.legend(handles=handles, loc="outside lower center", ncols=3, frameon=False)
    return fig


@_styled
def size_study(study, ax=None):
    """J of the uniform and the platoon formation against the ring size, one line pair per k."""
    fig, ax = (ax.figure, ax) if ax is not None else _figure(height=2.5)
    for j, k in enumerate(np.asarray(study.k_values)):
        ls = ("-", "--", ":", "-.")[j % 4]
        ax.plot(study.sizes, study.J_uniform[j], ls=ls, marker="o", ms=2.5,
                color=FORMATION_COLOURS["uniform"], label=f"uniform, k = {k}")
        ax.plot(study.sizes, study.J_platoon[j], ls=ls, marker="s", ms=2.5,
                color=FORMATION_COLOURS["platoon"], label=f"platoon, k = {k}")
    ax.set_xlabel("ring size n [vehicles]")
    ax.set_ylabel(f"{study.inputs.get('objective', 'J2')} [-]")
    ax.legend(frameon=False, ncols=2)
    _style(ax)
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
    from .sweeprun import group_axis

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
    from ._h5util import check_writable
    from .runfile import write_run
    from .simulation import simulate
    from .sweepfile import read_sweep

    out_dir = Path(out_dir)
    for path in sweep_figure_paths(sweep, out_dir):
        check_writable(path, force)
    data = read_sweep(sweep_file)
    table, avs, x = sweep_table_for_plot(data)
    written = []
    path = out_dir / "comparison.png"
    save(sweep_comparison(table, avs=avs, x=x), path)
    written.append((path, f"Settling time and LQ cost against {x}, "
                          f"{' vs '.join(avs)}; markers along the axis: AV positions"))
    from .sweeprun import group_axis

    for name, point in _first_points(sweep, group_axis(sweep)).items():
        run = simulate(point.scenario)
        write_run(out_dir / f"run_{_safe(name)}.h5", run, force=force)
        path = out_dir / f"trajectories_{_safe(name)}.png"
        save(trajectories(run), path)
        written.append((path, f"Time–space diagram and speeds, {name} ({point.label})"))
    return written
