"""Capture reference metrics and trajectory checksums of ringsim 0.1 (run once, before v2)."""
import hashlib, json, sys
import numpy as np
import ringsim as rs

CASES = {
    "paper_uniform": ("scenarios/paper_uniform.toml", []),
    "paper_platoon": ("scenarios/paper_platoon.toml", []),
    "platoon_hard_no_eb": ("scenarios/paper_platoon.toml",
                           ["perturbation.1.accel=-9", "limits.emergency_braking=false", "perturbation.1.vehicle=16"]),
    "uniform_acc_euler": ("scenarios/paper_uniform.toml",
                          ["av.controller=\"acc\"", "integrator.scheme=\"euler\"", "av.tau=0.0", "av.tau_spread=0.0"]),
    "human_idm": ("scenarios/paper_uniform.toml",
                  ["hdv={model=\"idm\", seed=3, a=1.2, spread={T=0.2, a=0.3}}", "av.controller=\"human\"", "perturbation.1.vehicle=7", "av.tau_spread=0.0"]),
    "idm_h2_ring_length": ("scenarios/paper_platoon.toml",
                  ["hdv={model=\"idm\", seed=5, spread={v0=2.0, s0=0.5}}", "ring.length=1100.0", "av.delay=0.0", "integrator.log_interval=0.01", "integrator.horizon=60"]),
    "uniform_length_nosat": ("scenarios/paper_uniform.toml",
                             ["ring.length=760.0", "limits.saturate_commands=false", "av.delay=0.5", "perturbation.2.vehicle=20", "perturbation.2.start=50", "perturbation.2.accel=1.0"]),
    "collide": ("scenarios/paper_platoon.toml",
                ["perturbation.1.accel=-20", "limits.a_min=-20", "limits.emergency_braking=false", "perturbation.1.vehicle=16", "perturbation.1.duration=4", "limits.a_max=6"]),
}

def digest(a):
    a = np.ascontiguousarray(np.asarray(a, dtype=np.float64))
    return hashlib.sha256(a.tobytes()).hexdigest()

out = {}
gains = {}
for name, (path, ov) in CASES.items():
    sc = rs.load_scenario(path, overrides=ov)
    run = rs.simulate(sc)
    m = {k: (repr(float(v)) if isinstance(v, float) else v) for k, v in run.metrics.items()}
    out[name] = {"scenario": path, "overrides": ov, "metrics": m,
                 "sha256": {k: digest(getattr(run, k)) for k in ("position", "velocity", "acceleration", "spacing", "command")},
                 "eb_steps": digest(run.emergency_braking_steps),
                 "n_events": len(run.events), "K": None if run.K is None else digest(run.K)}
    print(name, run.metrics)
    if run.K is not None: gains[name] = run.K
json.dump(out, open(sys.argv[1], "w"), indent=1, sort_keys=True)

np.savez_compressed(sys.argv[1].replace(".json", "_gains.npz"), **gains)
# the paper sweep, serial
import tempfile, os
sw = rs.load_sweep("scenarios/paper_sweep.toml")
with tempfile.TemporaryDirectory() as d:
    rs.run_sweep(sw, os.path.join(d, "s.h5"), workers=1, progress=False)
    df = rs.sweep_table(os.path.join(d, "s.h5"))
cols = ["settling_time", "lq_cost", "min_spacing", "min_speed", "emergency_braking_steps", "steps"]
ref = {c: [repr(float(x)) for x in df[c]] for c in cols}
ref["run_id"] = list(df["run_id"])
json.dump(ref, open(sys.argv[1].replace(".json", "_sweep.json"), "w"), indent=0)
