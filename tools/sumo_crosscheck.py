"""Cross-check ringsim against SUMO on identical-IDM rings and print the agreement table.

The same ring is simulated by ``ringsim.simulate`` and by SUMO (through libsumo, in process):
a two-edge single-lane ring of the run's length L built with netconvert (the network of
:func:`ringsim.sim.fcd.ring_network_xml`: edges ``ring_0``/``ring_1``, explicit lengths,
``--no-internal-links``, ``--precision 10``), a vType with ringsim's IDM parameters
(``stepping`` = dt, ``sigma`` = 0, ``speedFactor`` = 1, ``speedDev`` = 0, ``emergencyDecel`` =
|a_min|), the vehicles inserted at ringsim's initial fronts and speeds
(``insertionChecks="none"``) and each ``[[perturbation]]`` imposed step by step through
libsumo (``setSpeedMode(0)`` + ``setSpeed(clip(v + a dt, 0, v_max))``).  Vehicle lengths are
ringsim's own (positions are fronts, gaps bumper to bumper), so no shifting is needed.

Needs the ``sumo`` extra (eclipse-sumo, libsumo, sumolib).  ``tests/test_sumo.py`` imports
this file.  Run it as ``python tools/sumo_crosscheck.py`` (the table of CASES × schemes; exit
code 1 when a round-off case disagrees), ``--json`` for the numbers.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

#: The cases: ring length [m], vehicles, braking [m/s²] of vehicle 1 for 2 s from t = 20 s.
#: 22 vehicles of 5 m, IDM a = 1, b = 1.5, v0 = 30, s0 = 2, T = 1, δ = 4; dt = 0.1 s, 300 s.
CASES = {
    # string stable: gap* 25 m, v* 20.25 m/s; the dip dies out
    "stable": {"length": 660.0, "brake": -3.0},
    # string unstable: a stop-and-go wave (ballistic: full stops, 0…12.2 m/s; semi-implicit:
    # 1.2…11.3 m/s) in which SUMO's extra-leader rule never binds
    "wave": {"length": 308.0, "brake": -1.0},
    # a tighter jam: SUMO's rule of also following the last vehicle of the next edge binds
    # once the jam has stopped vehicles (ballistic from t = 164.1 s, semi-implicit 275.4 s)
    "wave_lookahead": {"length": 330.0, "brake": -3.0},
}
#: Cases expected to agree to round-off.
ROUND_OFF = ("stable", "wave")
SCHEMES = ("ballistic", "semi-implicit")
TOLERANCE = {"speed": 1e-9, "position": 1e-8}  # [m/s], [m]


def case_scenario(name, scheme, horizon=300.0, vehicles=22, length=5.0):
    """The ringsim scenario of a case of :data:`CASES` (a plain dict for
    ``ringsim.scenario_from_dict``)."""
    case = CASES[name]
    return {"ring": {"vehicles": vehicles, "length": case["length"]},
            "hdv": {"model": "idm", "a": 1.0, "b": 1.5, "v0": 30.0, "s0": 2.0, "T": 1.0,
                    "delta": 4.0, "length": length, "spread": {}},
            "av": {"ids": [], "controller": "human"},
            "limits": {"a_min": -9.0, "a_max": 1.0, "v_max": 30.0,
                       "emergency_braking": False},
            "perturbation": [{"vehicle": 1, "start": 20.0, "duration": 2.0,
                              "accel": case["brake"]}],
            "integrator": {"dt": 0.1, "horizon": horizon, "log_interval": 0.1,
                           "scheme": scheme, "stop_on_collision": False}}


def sumo_binary(name):
    """Path of a binary of the eclipse-sumo wheel (``sumo``, ``netconvert``)."""
    import sumo

    path = os.path.join(sumo.SUMO_HOME, "bin", name)
    if os.path.exists(path):
        return path
    import sumolib

    return sumolib.checkBinary(name)


def _idm_parameters(run):
    """SUMO's vType parameters from a run, after checking that SUMO can reproduce it."""
    s = run.scenario
    if s.hdv.model != "idm":
        raise ValueError(f"SUMO cross-check needs hdv.model = 'idm', not {s.hdv.model!r}")
    if s.avs and s.av.controller != "human":
        raise ValueError("SUMO cross-check needs an all-human ring (av.controller = 'human')")
    params = {}
    for name, values in run.hdv_params.items():
        if not np.all(values == values[0]):
            raise ValueError(f"SUMO cross-check needs identical drivers (hdv.{name} varies)")
        params[name] = float(values[0])
    lim, it = s.limits, s.integrator
    if lim.emergency_braking or s.noisy or it.scheme not in SCHEMES:
        raise ValueError("SUMO cross-check needs limits.emergency_braking = false, no noise "
                         f"and scheme in {SCHEMES}")
    if -lim.a_min < params["b"] or lim.a_max < params["a"] or lim.v_max < params["v0"]:
        raise ValueError("SUMO cross-check needs a_min <= -b, a_max >= a and v_max >= v0")
    if abs(it.dt * 1000 - round(it.dt * 1000)) > 1e-9:
        raise ValueError("SUMO's step length is a whole number of milliseconds")
    return params


def build_network(length, speed, work):
    """netconvert the two-edge ring of length ``length`` [m] into ``work``; checks its length."""
    import sumolib

    from ringsim.sim.fcd import ring_network_xml

    nodes, edges = ring_network_xml(length, speed)
    for name, text in (("ring.nod.xml", nodes), ("ring.edg.xml", edges)):
        with open(os.path.join(work, name), "w", encoding="utf-8") as f:
            f.write(text)
    net = os.path.join(work, "ring.net.xml")
    subprocess.run([sumo_binary("netconvert"), "--node-files", os.path.join(work, "ring.nod.xml"),
                    "--edge-files", os.path.join(work, "ring.edg.xml"), "--output-file", net,
                    "--no-internal-links", "true", "--no-turnarounds", "true",
                    "--junctions.limit-turn-speed", "-1", "--precision", "10",
                    "--offset.disable-normalization", "true", "--no-warnings", "true"],
                   check=True, stdout=subprocess.DEVNULL)
    for internal in (False, True):
        loop = sum(lane.getLength() for e in sumolib.net.readNet(net, withInternal=internal)
                   .getEdges() for lane in e.getLanes())
        if abs(loop - length) > 1e-9:
            raise RuntimeError(f"SUMO's ring is {loop!r} m long, not {length!r} m")
    return net


def write_routes(run, work):
    """vTypes, the two circulating routes and the vehicles at the run's initial state."""
    from ringsim.sim.fcd import EDGES, ring_place

    s, p = run.scenario, _idm_parameters(run)
    dt, L = s.integrator.dt, run.equilibrium.length
    lines = ["<routes>"]
    for kind in ("hdv", "av"):
        lengths = run.equilibrium.lengths[run.is_av == (kind == "av")]
        if lengths.size == 0:
            continue
        if np.any(lengths != lengths[0]) or lengths[0] <= 0:
            raise ValueError("SUMO cross-check needs one positive length per vehicle type")
        lines.append(
            f'  <vType id="{kind}" carFollowModel="IDM" accel="{p["a"]!r}" decel="{p["b"]!r}" '
            f'emergencyDecel="{-s.limits.a_min!r}" tau="{p["T"]!r}" delta="{p["delta"]!r}" '
            f'stepping="{dt!r}" minGap="{p["s0"]!r}" length="{float(lengths[0])!r}" '
            f'maxSpeed="{p["v0"]!r}" speedFactor="1" speedDev="0" sigma="0" '
            f'collisionMinGapFactor="0"/>')
    for j in range(len(EDGES)):
        # repeat: round and round (1000 laps, far beyond any horizon checked here)
        lines.append(f'  <route id="r{j}" edges="{EDGES[j]} {EDGES[1 - j]}" repeat="1000"/>')
    x = np.mod(run.position[0], L)
    x[x >= L] = 0.0
    lane, pos, *_ = ring_place(x, L)
    for i in range(run.n):
        kind = "av" if run.is_av[i] else "hdv"
        lines.append(f'  <vehicle id="{i + 1}" type="{kind}" route="r{lane[i]}" depart="0" '
                     f'departLane="0" departPos="{float(pos[i])!r}" '
                     f'departSpeed="{float(run.velocity[0, i])!r}" insertionChecks="none"/>')
    path = os.path.join(work, "ring.rou.xml")
    with open(path, "w", encoding="utf-8") as f:
        f.write("\n".join(lines + ["</routes>", ""]))
    return path


def _forced(run):
    """``{step: {vehicle index: acceleration}}`` of the perturbations (the last one wins)."""
    out = {}
    for q, (k0, k1) in zip(run.scenario.perturbations, run.scenario.perturbation_steps()):
        for k in range(k0, k1):
            out.setdefault(k, {})[q.vehicle - 1] = q.accel
    return out


def sumo_run(run, work, fcd=None):
    """Simulate the ring of ``run`` in SUMO (libsumo); returns positions and speeds.

    Parameters
    ----------
    run : ringsim Run
        An identical-IDM ring (see :func:`_idm_parameters`); its scenario, lengths and
        initial state are used, not its trajectories.
    work : str
        Folder for the network and route files.
    fcd : str, optional
        Also write SUMO's own fcd-output there (``--precision 10``, with acceleration,
        distance, odometer and leader attributes).

    Returns
    -------
    position, velocity : ndarray, shape (n_log, n)
        Unwrapped fronts [m] (like ringsim's) and speeds [m/s] at the logged times.
    """
    import libsumo

    from ringsim.sim.fcd import EDGES

    s = run.scenario
    it, L, v_max = s.integrator, run.equilibrium.length, s.limits.v_max
    net = build_network(L, _idm_parameters(run)["v0"], work)
    cmd = [sumo_binary("sumo"), "--net-file", net, "--route-files", write_routes(run, work),
           "--step-length", repr(it.dt),
           "--step-method.ballistic", "true" if it.scheme == "ballistic" else "false",
           "--collision.action", "none", "--time-to-teleport", "-1",
           "--default.speeddev", "0", "--no-step-log", "true", "--no-warnings", "true",
           "--seed", "0"]
    if fcd:
        cmd += ["--fcd-output", fcd, "--precision", "10", "--fcd-output.max-leader-distance",
                "1e6", "--fcd-output.attributes",
                ("x,y,angle,type,speed,pos,lane,slope,acceleration,distance,odometer,"
                 "leaderID,leaderSpeed,leaderGap")]
    offset = {e: j * 0.5 * L for j, e in enumerate(EDGES)}
    ids = [str(i + 1) for i in range(run.n)]
    forced, held = _forced(run), set()
    P = np.full((it.n_log, run.n), np.nan)
    V = np.full((it.n_log, run.n), np.nan)
    libsumo.start(cmd)
    try:
        libsumo.simulationStep()  # inserts the depart="0" vehicles: the state at t = 0
        if libsumo.vehicle.getIDCount() != run.n:
            raise RuntimeError(f"SUMO inserted {libsumo.vehicle.getIDCount()} of {run.n} "
                               f"vehicles")
        laps, prev = np.zeros(run.n), None
        for k in range(it.n_steps + 1):
            x = np.array([offset[libsumo.vehicle.getRoadID(i)] +
                          libsumo.vehicle.getLanePosition(i) for i in ids])
            v = np.array([libsumo.vehicle.getSpeed(i) for i in ids])
            if prev is not None:
                laps += x < prev - 0.5 * L  # crossed the seam L → 0
            prev = x
            if k % it.log_every == 0:
                P[k // it.log_every], V[k // it.log_every] = x + laps * L, v
            if k == it.n_steps:
                break
            now = forced.get(k, {})
            for i in held - set(now):  # the window ended: back to the car-following model
                libsumo.vehicle.setSpeed(ids[i], -1)
                libsumo.vehicle.setSpeedMode(ids[i], 31)
            for i, accel in now.items():
                libsumo.vehicle.setSpeedMode(ids[i], 0)  # no safe speed, no bounds
                libsumo.vehicle.setSpeed(ids[i], min(max(v[i] + accel * it.dt, 0.0), v_max))
            held = set(now)
            libsumo.simulationStep()
    finally:
        libsumo.close()
    P += np.round((run.position[0] - P[0]) / L) * L  # ringsim's unwrapping at t = 0
    return P, V


def wave_stats(run, position, velocity, t_from=200.0):
    """Speed spread [m/s] (max − min over vehicles and t >= t_from), mean speed [m/s], and
    the ground-frame speed of the jam [m/s] (the slowest vehicle's ring coordinate over
    time, unwrapped, fitted by a line; negative = upstream; NaN without a wave)."""
    L = run.equilibrium.length
    sel = (run.time >= t_from) & np.isfinite(velocity).all(axis=1)
    v = velocity[sel]
    spread = float(v.max() - v.min())
    x = np.mod(position[sel], L)[np.arange(v.shape[0]), np.argmin(v, axis=1)]
    x = np.unwrap(x * 2 * np.pi / L) * L / (2 * np.pi)
    speed = float(np.polyfit(run.time[sel], x, 1)[0]) if spread > 0.5 else math.nan
    return {"spread": spread, "mean_speed": float(v.mean()), "wave_speed": speed,
            "v_min": float(v.min()), "v_max": float(v.max())}


def compare(name, scheme, work, horizon=300.0):
    """ringsim vs SUMO on a case: the agreement and the wave on both sides."""
    import ringsim as rs

    t0 = time.perf_counter()
    run = rs.simulate(rs.scenario_from_dict(case_scenario(name, scheme, horizon)))
    t1 = time.perf_counter()
    P, V = sumo_run(run, work)
    t2 = time.perf_counter()
    dv = np.abs(V - run.velocity).max(axis=1)
    dp = np.abs(P - run.position).max(axis=1)
    parted = np.flatnonzero(dv > 1e-6)
    off = np.flatnonzero(dv > TOLERANCE["speed"])
    return {"case": name, "scheme": scheme, "length": run.equilibrium.length,
            "v_eq": run.equilibrium.v_eq, "max_dv": float(dv.max()), "max_dp": float(dp.max()),
            "dv": dv, "t_part": float(run.time[parted[0]]) if parted.size else None,
            "t_agree": float(run.time[off[0] - 1]) if off.size else float(run.time[-1]),
            "speed_range": (float(np.nanmin(run.velocity)), float(np.nanmax(run.velocity))),
            "stops": int((run.velocity == 0).any(axis=1).sum()),
            "ringsim": wave_stats(run, run.position, run.velocity),
            "sumo": wave_stats(run, P, V), "t_ringsim": t1 - t0, "t_sumo": t2 - t1,
            "time": run.time}


def _row(r):
    g, s = r["ringsim"], r["sumo"]
    return (f"| {r['case']} | {r['length']:g} | {r['v_eq']:.4f} | {r['scheme']} | "
            f"{r['max_dv']:.1e} | {r['max_dp']:.1e} | "
            f"{r['t_agree']:.1f} | "
            f"{'-' if r['t_part'] is None else format(r['t_part'], '.1f')} | "
            f"{r['speed_range'][0]:.2f}…{r['speed_range'][1]:.2f} | "
            f"{g['spread']:.5f} / {s['spread']:.5f} | "
            f"{g['wave_speed']:.5f} / {s['wave_speed']:.5f} | "
            f"{g['mean_speed']:.5f} / {s['mean_speed']:.5f} | {r['t_sumo']:.2f} |")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--case", choices=[*CASES, "all"], default="all")
    parser.add_argument("--scheme", choices=[*SCHEMES, "all"], default="all")
    parser.add_argument("--json", action="store_true", help="print the numbers as JSON")
    args = parser.parse_args(argv)
    cases = list(CASES) if args.case == "all" else [args.case]
    schemes = list(SCHEMES) if args.scheme == "all" else [args.scheme]
    results, ok = [], True
    with tempfile.TemporaryDirectory(prefix="ringsim_sumo_") as work:
        for name in cases:
            for scheme in schemes:
                r = compare(name, scheme, work)
                results.append(r)
                agree = r["max_dv"] < TOLERANCE["speed"] and r["max_dp"] < TOLERANCE["position"]
                ok &= agree or name not in ROUND_OFF
    if args.json:
        keep = [{k: v for k, v in r.items() if k not in ("dv", "time")} for r in results]
        print(json.dumps(keep, indent=1))
    else:
        print("| case | L [m] | v* [m/s] | scheme | max\\|Δv\\| [m/s] | max\\|Δp\\| [m] | "
              "≤ 1e-9 m/s until [s] | parts (> 1e-6) at [s] | speeds [m/s] | "
              "spread ringsim / SUMO [m/s] (t ≥ 200 s) | "
              "wave speed ringsim / SUMO [m/s] | mean speed ringsim / SUMO [m/s] | "
              "SUMO run [s] |")
        print("| --- " * 13 + "|")
        for r in results:
            print(_row(r))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
