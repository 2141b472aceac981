"""
A custom scenario: a stop-and-go wave of IDM drivers
====================================================

A scenario need not come from a file: :func:`ringsim.scenario_from_dict` validates a plain
dict with the keys of a scenario file (:doc:`/guide/scenarios`).  Here 22 identical IDM
drivers share a 230 m ring — the classic ring-road experiment of Sugiyama et al. — with no AV
at all (``controller = "human"``).  The equilibrium speed is solved for from the ring length.
A short braking of one driver starts a stop-and-go wave that the drivers amplify instead of
damping; it keeps travelling backwards around the ring.
"""

import ringsim as rs
import ringsim.plot

scenario = rs.scenario_from_dict({
    "description": "22 IDM drivers on a 230 m ring",
    "ring": {"vehicles": 22, "length": 230.0},
    "hdv": {"model": "idm", "v0": 30.0, "T": 1.5, "s0": 2.0, "a": 1.0, "b": 1.5},
    "av": {"ids": [], "controller": "human"},
    "perturbation": [{"vehicle": 1, "start": 10.0, "duration": 2.0, "accel": -3.0}],
    "integrator": {"horizon": 120.0},
})
print(f"v* = {scenario.equilibrium.v_eq:.2f} m/s on L = {scenario.equilibrium.length:.0f} m")

run = rs.simulate(scenario)
print(f"slowest speed {run.metrics['min_speed']:.2f} m/s, settled: {run.metrics['settled']}")

# %%
# The wave is the band of low speed that moves upstream (to smaller positions) while the
# cars move forward.

fig = ringsim.plot.trajectories(run, time_range="full")

# %%
# One AV is enough to damp it: make vehicle 12 an AV under the H2-optimal controller (its
# gain designed on the nominal linearisation of these drivers).

damped = rs.simulate(scenario.with_overrides(["av.ids=[12]", 'av.controller="h2"']))
print(f"with one AV: slowest speed {damped.metrics['min_speed']:.2f} m/s, "
      f"settled: {damped.metrics['settled']}")
fig = ringsim.plot.trajectories(damped, time_range="full",
                                speed_range=ringsim.plot.speed_range(run, damped))
