"""Figures of the linear studies: pole maps, marginal-gain chains, the OVM grid class maps and
J against the ring size."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from .style import DOUBLE, FORMATION_COLOURS, PALETTE, new_figure, style, styled

__all__ = ["pole_map", "marginal_gains", "grid_classes", "size_study"]


@styled
def pole_map(designs, labels=None, ax=None):
    """Closed-loop poles of several formations in the complex plane.

    Parameters
    ----------
    designs : sequence of objects with a ``poles`` array, or of complex arrays
        E.g. :class:`~ringsim.linear.CooperativeDesign` / :class:`AccPerformance` results.
    labels : sequence of str, optional
    """
    fig, ax = (ax.figure, ax) if ax is not None else new_figure(height=2.6)
    markers = "oxs^vD+*"
    for j, d in enumerate(designs):
        p = np.asarray(getattr(d, "poles", d))
        if labels is not None:
            label = labels[j]
        elif hasattr(d, "ring"):
            from ..model.formation import classify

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
    style(ax)
    return fig


@styled
def marginal_gains(test, max_chains=20, ax=None):
    """Marginal-gain sequences ``Δ(1 | S_i)`` of the submodularity chain test.

    Parameters
    ----------
    test : ChainTest
        Result of :func:`ringsim.submodular.chain_test`; the first violation is circled.
    """
    fig, ax = (ax.figure, ax) if ax is not None else new_figure(height=2.5)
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
    style(ax)
    return fig


@styled
def grid_classes(grid, which=("best", "worst")):
    """Class of the best and worst formation over the OVM ``(α, β, s*)`` grid.

    One row per entry of ``which``, one small panel per equilibrium spacing ``s*``: the
    background is the string-stability index ξ over ``(α, β)`` (diverging map, white at
    ξ = 0, the dashed contour), the marker at each grid point is the class of the formation
    (circle uniform, square platoon, triangle abnormal).
    """
    s_eq = np.asarray(grid.s_eq)
    fig, axes = new_figure(len(which), s_eq.size, width=DOUBLE, height=1.15 * len(which) + 0.7,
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


@styled
def size_study(study, ax=None):
    """J of the uniform and the platoon formation against the ring size, one line pair per k."""
    fig, ax = (ax.figure, ax) if ax is not None else new_figure(height=2.5)
    for j, k in enumerate(np.asarray(study.k_values)):
        ls = ("-", "--", ":", "-.")[j % 4]
        ax.plot(study.sizes, study.J_uniform[j], ls=ls, marker="o", ms=2.5,
                color=FORMATION_COLOURS["uniform"], label=f"uniform, k = {k}")
        ax.plot(study.sizes, study.J_platoon[j], ls=ls, marker="s", ms=2.5,
                color=FORMATION_COLOURS["platoon"], label=f"platoon, k = {k}")
    ax.set_xlabel("ring size n [vehicles]")
    ax.set_ylabel(f"{study.inputs.get('objective', 'J2')} [-]")
    ax.legend(frameon=False, ncols=2)
    style(ax)
    return fig


