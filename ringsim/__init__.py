"""ringsim: autonomous-vehicle formations on a mixed-traffic ring road.

Linear design (H2-optimal cooperative gains, the ACC baseline, formation studies) and a
numba-compiled nonlinear simulator sharing one model; see ``README.md`` and the spec.

The public names below are imported lazily on first use, so ``import ringsim`` (and the CLI's
start-up) does not pay for scipy, numba or h5py until they are needed.
"""

import importlib

__version__ = "0.1.0"

_EXPORTS = {
    "errors": ["RingsimError", "ParameterError", "FormationError", "DesignError",
               "ScenarioError", "SimulationError", "ResultFileError", "SweepError",
               "OptionalDependencyError"],
    "carfollow": ["OVM", "IDM", "LinearCoefficients", "hdv_model"],
    "formation": ["Formation", "platoon", "uniform", "classify", "rotation_classes",
                  "necklace_count"],
    "linear": ["MixedRing", "CooperativeDesign", "AccPerformance", "cooperative_gain",
               "acc_performance", "h2_norm_squared"],
    "studies": ["SetFunction", "optimal_formation", "pole_invariance"],
    "submodular": ["chain_test", "diminishing_returns"],
    "grid": ["formation_grid", "size_study", "read_formation_grid", "read_size_study"],
    "gainsfile": ["write_gains", "read_gains"],
    "scenario": ["Scenario", "load_scenario", "scenario_from_dict", "scenario_to_toml"],
    "simulation": ["Run", "simulate", "design_gain"],
    "metrics": ["settling_time", "lq_cost"],
    "runfile": ["write_run", "read_run", "run_metrics"],
    "sweep": ["Sweep", "load_sweep"],
    "sweeprun": ["run_sweep"],
    "sweepfile": ["read_sweep", "sweep_table"],
}
_WHERE = {name: module for module, names in _EXPORTS.items() for name in names}

__all__ = ["__version__", *_WHERE]


def __getattr__(name):
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module 'ringsim' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
