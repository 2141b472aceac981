"""
A Monte Carlo sweep with confidence bands
=========================================

One draw of the human drivers is one sample: does the uniform formation beat the platoon for
*other* drivers too?  A sweep with a replicate axis answers it.  Here the paper study runs
over 8 braking positions × 5 draws of the drivers (``hdv.seed``) for both formations, 80 runs
in all; ``replicates = ["hdv.seed"]`` makes the summary report, per formation and position,
the mean with its 95 % confidence interval over the draws, and paired comparisons of the
formations at equal position and draw (:doc:`/guide/sweeps`).  The full study is
``scenarios/monte_carlo_sweep.toml`` (40 positions × 20 draws).
"""

import tempfile
from pathlib import Path

import ringsim as rs
import ringsim.plot
from ringsim.sweep import format_summary

SCENARIOS = next(p / "scenarios" for p in (Path.cwd(), *Path.cwd().parents)
                 if (p / "scenarios").is_dir())

sweep = rs.sweep_from_text('''
description = "uniform vs platoon over 5 driver draws"
base = "paper_uniform.toml"
replicates = ["hdv.seed"]

[axes]
formation = ["uniform", "platoon"]
"perturbation.1.vehicle" = "1..36:5"     # 1, 6, ..., 36
"hdv.seed" = "0..4"

[variants.formation.uniform]
"av.formation" = "uniform"
"av.start" = 3

[variants.formation.platoon]
"av.formation" = "platoon"
"av.start" = 17
''', base_dir=SCENARIOS)
print(f"{sweep.size} runs")

out = Path(tempfile.mkdtemp()) / "monte_carlo.h5"
outcome = rs.run_sweep(sweep, out, workers=1, progress=False)
print(f"{outcome.ran} runs in {outcome.wall_time:.1f} s")

# %%
# The paired comparison at equal position and driver draw, from the summary stored in the
# file (the same table ``ringsim sweep`` prints).

data = rs.read_sweep(out)
print(format_summary(data.summary))

# %%
# Means over the five draws with their 95 % confidence bands, AV positions below each panel.

table, avs, x = ringsim.plot.sweep_table_for_plot(data)
fig = ringsim.plot.sweep_comparison(table, avs=avs, x=x,
                                    bands=ringsim.plot.bands_for_plot(data))
