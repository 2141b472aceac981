"""Figures (floor 8): one function per figure, each returns a :class:`matplotlib.figure.Figure`.

Functions take the objects the library returns (:class:`~ringsim.sim.simulation.Run`, the sweep
table, study results) so a user can restyle any figure; :func:`save` writes PNG, PDF or SVG by
extension.  Only this package imports matplotlib.
"""

from .runs import animate_ring, ring_snapshot, time_space_diagram, trajectories, velocity_profiles
from .studies import grid_classes, marginal_gains, pole_map, size_study
from .style import COLUMN, DOUBLE, FORMATION_COLOURS, PALETTE, save
from .sweeps import sweep_comparison, sweep_figure_paths, sweep_figures, sweep_table_for_plot

__all__ = ["time_space_diagram", "velocity_profiles", "trajectories", "ring_snapshot",
           "animate_ring", "sweep_comparison", "pole_map", "marginal_gains", "grid_classes",
           "size_study", "save", "sweep_table_for_plot", "sweep_figures", "sweep_figure_paths",
           "PALETTE", "FORMATION_COLOURS", "COLUMN", "DOUBLE"]
