"""The linear design half (floor 5): the mixed-ring model and its reduction, the one Riccati
solver, H2 and ACC designs, the LMI cross-check, the set function and formation search,
submodularity and pole studies, grid and size studies, the gains file and the design cache.

Heavy submodules (``gainsfile``, ``studyfiles``: h5py) are not imported here.
"""

from .acc import AccPerformance, acc_closed_loop, acc_law, acc_performance, acc_reduced
from .cache import cached_gain, clear_design_cache, design_cache_info, design_key
from .grid import FormationGrid, SizeStudy, formation_grid, size_study
from .h2 import CooperativeDesign, cooperative_gain, h2_norm_squared
from .poles import PoleSpread, pole_distance, pole_invariance
from .riccati import CareSolution, solve_care
from .ring import MixedRing, as_ring, check_weights, reduction
from .search import OptimalFormation, ScoredFormation, optimal_for, optimal_formation
from .setfunction import SetFunction
from .submodular import ChainTest, DiminishingReturns, Violation, chain_test, diminishing_returns

__all__ = ["MixedRing", "as_ring", "check_weights", "reduction", "CareSolution", "solve_care",
           "CooperativeDesign", "cooperative_gain", "h2_norm_squared", "AccPerformance",
           "acc_closed_loop", "acc_law", "acc_performance", "acc_reduced", "design_key",
           "cached_gain", "clear_design_cache", "design_cache_info", "SetFunction",
           "OptimalFormation", "ScoredFormation", "optimal_formation", "optimal_for",
           "PoleSpread", "pole_distance", "pole_invariance", "ChainTest",
           "DiminishingReturns", "Violation", "chain_test", "diminishing_returns",
           "FormationGrid", "SizeStudy", "formation_grid", "size_study"]
