"""The nonlinear simulation half (floor 6): scenarios and their files, the controller from the
design half, the numba kernel with grouped named inputs, ``simulate`` → ``Run``, metrics and
the run file.

Only :mod:`ringsim.sim._kernel` imports numba; it is loaded on the first simulation.  The run
file (h5py) is imported from :mod:`ringsim.sim.runfile`.
"""

from .controller import design_gain, design_ring
from .metrics import lq_cost, settling_time, speed_spread
from .scenario import (AvConfig, HdvConfig, IntegratorConfig, LimitsConfig, MetricsConfig,
                       PerturbationConfig, RingConfig, Scenario)
from .scenariofile import load_scenario, scenario_from_dict, scenario_to_dict, scenario_to_toml
from .simulation import Event, Run, simulate

__all__ = ["Scenario", "RingConfig", "HdvConfig", "AvConfig", "LimitsConfig",
           "PerturbationConfig", "IntegratorConfig", "MetricsConfig", "load_scenario",
           "scenario_from_dict", "scenario_to_dict", "scenario_to_toml", "simulate", "Run",
           "Event", "design_gain", "design_ring", "settling_time", "lq_cost", "speed_spread"]
