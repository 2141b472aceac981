"""Benchmark: H2-optimal design by Riccati (ringsim default) vs the LMI/SDP (cvxpy + clarabel).

Both are timed in this run on the same formations; prints the times, the speed-up and the
relative J2 difference.  Targets (issue 2): ≥ 100× at n = 12, k = 3 and ≥ 500× at n = 40,
k = 8, with J2 equal to 1e-6 relative.

    python tools/bench_design.py [--repeats 50] [--lmi-repeats 3]
"""

from __future__ import annotations

import argparse
import statistics
import time

from ringsim.model.formation import platoon, uniform
from ringsim.design import MixedRing, cooperative_gain

CASES = [  # (n, formation, drivers, gamma, target speed-up)
    (12, (4, 9, 10), (0.5, 2.5, 0.5), (0.01, 0.05, 0.1), 100),
    (12, uniform(12, 3).avs, (0.94, 1.5, 0.9), (0.03, 0.15, 0.1), 100),
    (40, uniform(40, 8, start=3).avs, (0.94, 1.5, 0.9), (0.03, 0.15, 0.1), 500),
    (40, platoon(40, 8, start=17).avs, (0.94, 1.5, 0.9), (0.03, 0.15, 0.1), 500),
]
# One SDP at n = 40 takes minutes (clarabel, 79 × 79 LMI): the platoon case only with --all.


def timed(fn, repeats):
    times, result = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), result


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=50, help="Riccati repeats (median)")
    ap.add_argument("--lmi-repeats", type=int, default=1, help="LMI repeats (median)")
    ap.add_argument("--all", action="store_true", help="also the n = 40 platoon case")
    args = ap.parse_args(argv)
    # warm-up: imports, cvxpy's canonicalisation caches
    ring = MixedRing(6, (1, 4), 0.5, 2.5, 0.5)
    cooperative_gain(ring)
    cooperative_gain(ring, method="lmi")
    print(f"{'n':>3} {'k':>2} {'formation':<28} {'riccati [ms]':>12} {'lmi [ms]':>10} "
          f"{'speed-up':>9} {'target':>7} {'|ΔJ|/|J|':>9}")
    ok = True
    for n, avs, drivers, gamma, target in (CASES if args.all else CASES[:3]):
        ring = MixedRing(n, avs, *drivers)
        t_ric, ric = timed(lambda: cooperative_gain(ring, gamma), args.repeats)
        t_lmi, lmi = timed(lambda: cooperative_gain(ring, gamma, method="lmi"), args.lmi_repeats)
        ratio = t_lmi / t_ric
        rel = abs(lmi.J - ric.J) / abs(ric.J)
        ok &= ratio >= target and rel <= 1e-6
        label = ",".join(map(str, avs))
        print(f"{n:>3} {len(avs):>2} {label:<28} {1e3 * t_ric:>12.2f} {1e3 * t_lmi:>10.0f} "
              f"{ratio:>8.0f}× {target:>6}× {rel:>9.1e}")
    print("all targets met" if ok else "TARGET MISSED")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
