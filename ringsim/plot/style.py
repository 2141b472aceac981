"""The look of every ringsim figure: one colour language, sizes for a journal column, rc
settings, and saving.

Sized for a journal column (3.5 in wide; two-panel figures 7 in), labelled axes with units and
the Okabe–Ito colour-blind-safe palette; the sequential speed map is ``viridis``.
"""

from __future__ import annotations

import functools
from pathlib import Path

import matplotlib.pyplot as plt

from ..errors import ParameterError
from ..io.atomic import atomic_path

__all__ = ["PALETTE", "FORMATION_COLOURS", "COLUMN", "DOUBLE", "styled", "new_figure", "style",
           "save"]

#: Okabe–Ito colours (colour-blind safe), in the order used for series.
PALETTE = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#F0E442",
           "#000000")
FORMATION_COLOURS = {"uniform": PALETTE[0], "platoon": PALETTE[1], "abnormal": PALETTE[2]}
COLUMN = 3.5   # single-column width [in]
DOUBLE = 7.0   # double-column width [in]
_RC = {"font.size": 8, "axes.labelsize": 8, "axes.titlesize": 8, "legend.fontsize": 7,
       "xtick.labelsize": 7, "ytick.labelsize": 7, "lines.linewidth": 0.9, "figure.dpi": 150,
       "savefig.dpi": 300, "savefig.bbox": "tight"}


def styled(fn):
    """Run a figure function under the package's rc settings (fonts sized for a column)."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with plt.rc_context(_RC):
            return fn(*args, **kwargs)

    return wrapper


def new_figure(nrows=1, ncols=1, width=COLUMN, height=2.4, **kw):
    return plt.subplots(nrows, ncols, figsize=(width, height), layout="constrained", **kw)


def style(ax):
    ax.grid(True, lw=0.3, alpha=0.5)
    for side in ("top", "right"):
        ax.spines[side].set_visible(False)
    ax.tick_params(labelsize=7)
    ax.xaxis.label.set_size(8)
    ax.yaxis.label.set_size(8)
    ax.title.set_size(8)


def save(fig, path, force=True):
    """Write ``fig`` to ``path`` (format from the extension: .png, .pdf, .svg) and close it.

    The figure is written to a temporary file renamed into place, so a failed save leaves no
    partial figure; the folder must exist.
    """
    path = Path(path)
    fmt = path.suffix.lower().lstrip(".")
    if fmt not in ("png", "pdf", "svg"):
        raise ParameterError(f"figure file {path} must end in .png, .pdf or .svg")
    try:
        with atomic_path(path, force=force, what="figure") as tmp:
            fig.savefig(tmp, format=fmt, dpi=300, bbox_inches="tight")
    finally:
        plt.close(fig)
    return path
