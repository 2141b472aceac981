"""
Does the linear ranking of formations hold in the simulator?
============================================================

The design half ranks formations by :math:`J_2`, computed on the nominal linearisation; the
simulator has heterogeneous drivers, delays, lags, saturations and hard braking.
:func:`ringsim.rank_formations` asks whether the two agree: for uniform, platoon, the optimal
and the worst formation by :math:`J_2` and a few seeded random ones, it computes
:math:`J_2` and simulates every formation with the braking vehicle at several positions, then
reports Spearman's rank correlation between :math:`J_2` and each mean nonlinear metric.
Higher :math:`J_2` is better and lower cost is better, so agreement is a strongly *negative*
:math:`\\rho`.

A reduced set keeps this fast: a 20-vehicle ring with 4 AVs (the paper's drivers and
controller), 8 random formations and 5 braking positions — 60 runs.
"""

from pathlib import Path

import ringsim as rs
import ringsim.plot

SCENARIOS = next(p / "scenarios" for p in (Path.cwd(), *Path.cwd().parents)
                 if (p / "scenarios").is_dir())

scenario = rs.load_scenario(SCENARIOS / "paper_uniform.toml",
                            overrides=["ring.vehicles=20", "av.count=4", "av.start=1"])
ranking = rs.rank_formations(scenario, random=8, positions=(1, 5, 9, 13, 17), workers=1,
                             progress=False)

for name, avs, J2, cost in zip(ranking.names, ranking.avs, ranking.J2,
                               ranking.means["lq_cost"]):
    print(f"{name:10s} {avs!s:18s} J2 = {J2:8.4f}   mean LQ cost = {cost:7.1f}")
for metric, c in ranking.correlations.items():
    print(f"Spearman rho(J2, mean {metric}) = {c['rho']:.2f} (p = {c['p']:.2g}, n = {c['n']})")

# %%
# Each formation's :math:`J_2` against its mean LQ cost in the simulator.

fig = ringsim.plot.ranking(ranking, metric="lq_cost")
