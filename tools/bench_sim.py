"""Benchmark of the nonlinear simulator (issue 4): ringsim's numba kernel vs a NumPy loop.

Both run in this process on the same kernel arguments, prepared from the spec §9 scenario
(``scenarios/paper_uniform.toml``: n = 40, k = 8, 100 s at dt = 0.01, every practical factor
on), and must agree.  Prints vehicle-steps per second of both and the ratio, the wall time of
``ringsim run scenarios/paper_uniform.toml`` with a warm numba cache, and the cost per
vehicle-step against n up to 10 000 (ACC-controlled AVs: the H2 gain is dense, k × 2n, and its
design is cubic in n).  Targets: ≥ 20 M vehicle-steps/s, ≥ 50× the NumPy loop, ``ringsim run``
under 2 s, cost linear in n.

    python tools/bench_sim.py [--repeat 5] [--skip-cli]
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tools"))

from bench_sim_baseline import numpy_simulate  # noqa: E402

from ringsim._kernel import simulate_kernel  # noqa: E402
from ringsim.scenario import load_scenario  # noqa: E402
from ringsim.simulation import prepare_kernel  # noqa: E402

PAPER = REPO / "scenarios" / "paper_uniform.toml"


def fresh(args):
    """Copy of the kernel arguments (the kernel updates state and outputs in place)."""
    return tuple(a.copy() if isinstance(a, np.ndarray) else a for a in args)


def time_kernel(args, repeat):
    best, result = np.inf, None
    for _ in range(repeat):
        a = fresh(args)
        t = time.perf_counter()
        simulate_kernel(*a)
        best = min(best, time.perf_counter() - t)
        result = a
    return best, result


def vehicle_steps(args):
    return args[0].size * args[25]  # n × n_steps


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--skip-cli", action="store_true", help="skip the `ringsim run` timing")
    opts = ap.parse_args(argv)
    ok = True

    prep = prepare_kernel(load_scenario(PAPER))
    args = prep.args
    time_kernel(args, 1)  # load the numba cache / compile
    t_k, res_k = time_kernel(args, opts.repeat)
    res_n = fresh(args)
    t = time.perf_counter()
    numpy_simulate(*res_n)
    t_n = time.perf_counter() - t
    dv = float(np.nanmax(np.abs(res_k[-7] - res_n[-7])))  # log_v (7th from the end)
    rate_k, rate_n = vehicle_steps(args) / t_k, vehicle_steps(args) / t_n
    print(f"spec §9 scenario (n = {args[0].size}, k = {args[7].size}, {args[25]} steps, "
          f"delay {args[11]} steps, lag, saturation, emergency braking, perturbation)")
    print(f"  ringsim kernel : {rate_k / 1e6:8.2f} M vehicle-steps/s ({1e3 * t_k:.1f} ms, "
          f"best of {opts.repeat})")
    print(f"  NumPy loop     : {rate_n / 1e6:8.3f} M vehicle-steps/s ({t_n:.2f} s)")
    print(f"  ratio          : {rate_k / rate_n:8.0f}×   (target ≥ 50×)")
    print(f"  agreement      : max |Δv| = {dv:.1e} m/s, LQ cost {res_k[-1][0]:.6f} vs "
          f"{res_n[-1][0]:.6f}")
    ok &= rate_k >= 20e6 and rate_k / rate_n >= 50 and dv < 1e-9

    if not opts.skip_cli:
        exe = shutil.which("ringsim")
        cmd = [exe] if exe else [sys.executable, "-m", "ringsim"]
        cmd += ["run", str(PAPER), "--json"]
        env = dict(os.environ)
        subprocess.run(cmd, check=True, capture_output=True, env=env)  # warm the cache
        walls = []
        for _ in range(3):
            t = time.perf_counter()
            subprocess.run(cmd, check=True, capture_output=True, env=env)
            walls.append(time.perf_counter() - t)
        wall = statistics.median(walls)
        print(f"`ringsim run {PAPER.relative_to(REPO)}`: {wall:.2f} s wall, median of 3, warm "
              f"cache (target < 2 s)")
        ok &= wall < 2.0

    print("\ncost against ring size (ACC AVs, 20 % uniform, 20 s at dt = 0.01)")
    print(f"{'n':>7} {'k':>6} {'M veh-steps/s':>14} {'ns/veh-step':>12}")
    per = []
    for n in (40, 400, 2000, 10000):
        sc = load_scenario(PAPER, overrides=[
            f"ring.vehicles={n}", f"av.count={n // 5}", "av.start=1", "av.controller='acc'",
            "integrator.horizon=20.0", "perturbation.1.start=5.0"])
        a = prepare_kernel(sc).args
        t, _ = time_kernel(a, 3)
        rate = vehicle_steps(a) / t
        per.append(1e9 / rate)
        print(f"{n:>7} {n // 5:>6} {rate / 1e6:>14.1f} {1e9 / rate:>12.1f}")
    spread = max(per) / min(per)
    print(f"largest / smallest cost per vehicle-step: {spread:.2f} (linear in n: ≈ 1)")
    ok &= spread < 2.0
    print("all targets met" if ok else "TARGET MISSED")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
