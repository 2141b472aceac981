"""Benchmark: the paper sweep (spec §9, 80 runs of 100 s at dt 0.01 s) end to end.

Measures, in this order:

1. a bare loop in this process: the two gains designed, then ``simulate`` called on every
   point (the kernel loaded beforehand), i.e. the cost of the simulations alone;
2. ``run_sweep`` serially in this process (``--workers 1``): wall time, the per-run overhead
   ``(wall − Σ simulate) / runs`` (designs, validation, journal, HDF5 file) and
   ``(wall − bare) / runs``;
3. ``ringsim sweep`` as a fresh subprocess with the local process pool (``--workers``,
   default 2): wall time including the interpreter, imports and worker start-up (target
   < 10 s on 2 cores); per-run overhead ``(wall − Σ simulate) / runs`` (target < 20 ms), and
   two stricter views: worker time not spent simulating ``(W·wall − Σ simulate) / runs`` and
   ``(wall − bare / W) / runs``, both of which charge the fixed start-up (~1 s) to the runs;
4. the same sweep on an already running pool (``run_sweep(executor=...)``): the steady-state
   overhead per run once the start-up is paid, ``(wall − bare / W) / runs``;
5. peak memory (``resource.getrusage``): this process and the largest child process
   (sweep driver or pool worker), and the bound driver + W × largest child (< 1 GiB).

The tables of 2, 3 and 4 are checked to be identical.  The machine may be shared: the load
average is printed with the figures.

    python tools/bench_sweep.py [--workers 2] [--sweep scenarios/paper_sweep.toml]
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
WALL_TARGET = 10.0  # [s]
OVERHEAD_TARGET = 20e-3  # [s] per run
MEMORY_TARGET = 1024 ** 3  # [bytes]


def _maxrss(who):
    # ru_maxrss is in KiB on Linux, bytes on macOS
    scale = 1 if sys.platform == "darwin" else 1024
    return resource.getrusage(who).ru_maxrss * scale


def bare_loop(sweep):
    """Seconds of the designs plus the simulations of every point, in this process."""
    from ringsim.executors import warm_up
    from ringsim.simulation import design_gain, simulate
    from ringsim.sweeprun import design_key

    warm_up()
    t0 = time.perf_counter()
    gains = {}
    for p in sweep.points:
        key, v_eq = design_key(p.scenario)
        if key not in gains:
            gains[key] = design_gain(p.scenario, v_eq=v_eq).K
        simulate(p.scenario, gains=gains[key])
    return time.perf_counter() - t0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sweep", default=str(ROOT / "scenarios" / "paper_sweep.toml"))
    ap.add_argument("--workers", type=int, default=2, help="pool workers (default 2)")
    args = ap.parse_args(argv)

    from ringsim.sweep import load_sweep
    from ringsim.sweepfile import read_sweep, sweep_table
    from ringsim.sweeprun import format_summary, run_sweep

    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} "
          f"(1 min) before the benchmark")
    sweep = load_sweep(args.sweep)
    n = sweep.size
    bare = bare_loop(sweep)
    print(f"bare loop      {n} runs  {bare:6.2f} s   ({1e3 * bare / n:.1f} ms per run, designs "
          f"included)")

    with tempfile.TemporaryDirectory() as tmp:
        serial_path, pool_path = Path(tmp) / "serial.h5", Path(tmp) / "pool.h5"
        r = run_sweep(sweep, serial_path, workers=1, progress=False)
        over = (r.wall_time - r.sim_time) / n
        print(f"serial sweep   {n} runs  {r.wall_time:6.2f} s   Σ simulate {r.sim_time:.2f} s; "
              f"overhead {1e3 * over:.1f} ms per run; vs bare loop "
              f"{1e3 * (r.wall_time - bare) / n:+.1f} ms per run")

        cmd = [str(Path(sys.executable).with_name("ringsim")), "sweep", args.sweep, "-o",
               str(pool_path), "--workers", str(args.workers), "--json"]
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        wall = time.perf_counter() - t0
        sim = float(read_sweep(pool_path).sim_time.sum())
        w = args.workers
        over_pool = (wall - sim) / n
        worker_over = (w * wall - sim) / n
        vs_bare = (wall - bare / w) / n
        print(f"pool sweep     {n} runs  {wall:6.2f} s   ({w} workers, fresh `ringsim sweep` "
              f"process: interpreter, imports, worker start-up included; target < "
              f"{WALL_TARGET:g} s)")
        print(f"  Σ simulate {sim:.2f} s; overhead (wall − Σ simulate) / runs "
              f"{1e3 * over_pool:.1f} ms per run (target < {1e3 * OVERHEAD_TARGET:g} ms); "
              f"stricter, start-up included: worker time not simulating "
              f"{1e3 * worker_over:.1f} ms, vs bare loop / {w} {1e3 * vs_bare:+.1f} ms per run")
        from ringsim.executors import PoolExecutor

        warm_path = Path(tmp) / "warm.h5"
        ex = PoolExecutor(w)
        try:
            run_sweep(sweep, Path(tmp) / "warmup.h5", executor=ex, progress=False)
            warm = run_sweep(sweep, warm_path, executor=ex, progress=False)
        finally:
            ex.close()
        steady = (warm.wall_time - bare / w) / n
        print(f"warm pool      {n} runs  {warm.wall_time:6.2f} s   (workers already running); "
              f"vs bare loop / {w}: {1e3 * steady:+.1f} ms per run")
        identical = all(sweep_table(serial_path).equals(sweep_table(p))
                        for p in (pool_path, warm_path))
        print(f"serial, pool and warm-pool tables identical: {identical}")
        print(format_summary(read_sweep(pool_path).summary))

    own, child = _maxrss(resource.RUSAGE_SELF), _maxrss(resource.RUSAGE_CHILDREN)
    bound = own + w * child
    print(f"peak RSS: this process {own / 2**20:.0f} MiB, largest child {child / 2**20:.0f} MiB; "
          f"bound driver + {w} × child {bound / 2**20:.0f} MiB (target < 1024 MiB)")
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    ok = (wall < WALL_TARGET and over_pool < OVERHEAD_TARGET and over < OVERHEAD_TARGET
          and bound < MEMORY_TARGET and identical)
    print("all targets met" if ok else "TARGET MISSED")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
