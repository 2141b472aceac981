"""Figures of one run: time–space diagram, velocity profiles, ring snapshot and animation."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.collections import LineCollection

from ..errors import ParameterError
from .style import COLUMN, DOUBLE, PALETTE, new_figure, style, styled

__all__ = ["time_space_diagram", "velocity_profiles", "trajectories", "ring_snapshot",
           "animate_ring"]


def _speed_norm(run):
    """Colour scale over the speeds that occur (a 0..v_max scale washes the wave out)."""
    v = run.velocity[np.isfinite(run.velocity)]
    lo, hi = (float(v.min()), float(v.max())) if v.size else (0.0, 1.0)
    return plt.Normalize(lo, max(hi, lo + 1e-3))


def _perturbation_windows(run):
    return [(p.start, p.start + p.duration, p.vehicle) for p in run.scenario.perturbations]


@styled
def time_space_diagram(run, ax=None, max_points=400):
    """Position along the ring against time, coloured by speed; AV trajectories in black.

    Parameters
    ----------
    run : Run
    ax : matplotlib Axes, optional
    max_points : int
        Samples per vehicle drawn (the log is decimated evenly beyond that).
    """
    fig, ax = (ax.figure, ax) if ax is not None else new_figure(height=2.6)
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
    style(ax)
    return fig


@styled
def velocity_profiles(run, ax=None):
    """Speed of every vehicle against time: HDVs grey, AVs in colour, braking shaded."""
    fig, ax = (ax.figure, ax) if ax is not None else new_figure(height=2.4)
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
    style(ax)
    return fig


@styled
def trajectories(run, title=None):
    """Two-panel figure: time–space diagram and velocity profiles of one run."""
    fig, (a, b) = new_figure(1, 2, width=DOUBLE, height=2.6)
    time_space_diagram(run, ax=a)
    velocity_profiles(run, ax=b)
    if title is None:
        from ..model.formation import classify

        kind = classify(run.n, run.avs) if run.avs else "all-human"
        m = run.metrics
        st = m.get("settling_time")
        st = "not settled" if st is None or not np.isfinite(st) else f"settling {st:.1f} s"
        title = (f"{kind} formation, n = {run.n}, k = {len(run.avs)}: {st}, "
                 f"LQ cost {m['lq_cost']:.3g}")
    fig.suptitle(title, fontsize=8)
    return fig


@styled
def ring_snapshot(run, time=None, ax=None):
    """Vehicles on a circle at one time, AVs as squares, coloured by speed."""
    fig, ax = (ax.figure, ax) if ax is not None else new_figure(height=COLUMN * 0.85)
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


@styled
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


