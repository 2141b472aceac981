"""ringsim against SUMO: the same identical-IDM ring agrees to round-off.

22 IDM drivers of 5 m (a = 1, b = 1.5, v0 = 30, s0 = 2, T = 1, δ = 4), dt = 0.1 s, 300 s,
vehicle 1 forced to brake for 2 s from t = 20 s, in ringsim (``ringsim.simulate``, vehicle
lengths set) and in SUMO (libsumo; the network, vTypes, insertion and braking of
``tools/sumo_crosscheck.py``), for SUMO's ballistic and default (semi-implicit Euler) schemes:

- ``stable``: L = 660 m, v* = 20.25 m/s, −3 m/s²: the dip dies out;
- ``wave``: L = 308 m, v* = 6.99 m/s, −1 m/s²: a stop-and-go wave (ballistic: vehicles stop;
  semi-implicit: 1.2…11.3 m/s) in which SUMO's rule of also following the last vehicle of the
  next edge never binds;
- ``wave_lookahead``: L = 330 m, −3 m/s²: that rule binds once the jam has stopped vehicles;
  the runs part locally, and the wave (spread, jam speed, mean speed) still agrees.

Measured (SUMO 1.28.0): max |Δv| ≤ 1.6e-12 m/s and max |Δp| ≤ 1.7e-11 m in the round-off
cases.  Skipped unless the ``sumo`` extra (eclipse-sumo, libsumo, sumolib) is installed.
"""

import importlib.util
import itertools
import os
from pathlib import Path

import pytest

libsumo = pytest.importorskip("libsumo", reason="libsumo (the 'sumo' extra) is not installed")
pytest.importorskip("sumo", reason="eclipse-sumo (the 'sumo' extra) is not installed")
sumolib = pytest.importorskip("sumolib", reason="sumolib (the 'sumo' extra) is not installed")

import ringsim as rs
from ringsim.sim.fcd import ATTRIBUTES, write_fcd

REPO = Path(__file__).resolve().parents[1]
SPEED_TOL = 1e-9     # [m/s]; measured ≤ 1.6e-12
POSITION_TOL = 1e-8  # [m];   measured ≤ 1.7e-11


def _tool():
    spec = importlib.util.spec_from_file_location("sumo_crosscheck",
                                                  REPO / "tools" / "sumo_crosscheck.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


SC = _tool()


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    return str(tmp_path_factory.mktemp("sumo"))


@pytest.mark.parametrize("scheme", SC.SCHEMES)
@pytest.mark.parametrize("case", SC.ROUND_OFF)
def test_sumo_agrees_to_round_off(case, scheme, work):
    r = SC.compare(case, scheme, work)
    assert r["max_dv"] < SPEED_TOL, r["max_dv"]
    assert r["max_dp"] < POSITION_TOL, r["max_dp"]
    lo, hi = r["speed_range"]
    if case == "wave":  # the case is what it claims: a stop-and-go wave …
        assert hi - lo > 10.0 and (lo == 0.0) == (scheme == "ballistic")
        assert r["ringsim"]["wave_speed"] < -4.0
    else:               # … and a dip that dies out
        assert hi - lo > 7.0 and r["ringsim"]["spread"] < 0.1


@pytest.mark.parametrize("scheme, until", [("ballistic", 190.0), ("semi-implicit", 270.0)])
def test_sumo_extra_leader_rule_parts_the_runs_locally(scheme, until, work):
    r = SC.compare("wave_lookahead", scheme, work)
    before = r["time"] <= until
    assert r["dv"][before].max() < SPEED_TOL  # identical until the rule first bites
    g, s = r["ringsim"], r["sumo"]
    assert abs(g["spread"] - s["spread"]) < 0.01
    assert abs(g["wave_speed"] - s["wave_speed"]) < 1e-3
    assert abs(g["mean_speed"] - s["mean_speed"]) < 1e-3


def test_export_matches_sumos_own_fcd_output(work, tmp_path):
    """ringsim's FCD of a run equals SUMO's fcd-output of the same ring (geometry to the
    chords of the network's polyline); two human-driven AVs of 4.5 m among the 5 m HDVs."""
    d = SC.case_scenario("wave", "ballistic", 40.0)
    d["av"] = {"ids": [5, 12], "controller": "human", "length": 4.5}
    run = rs.simulate(rs.scenario_from_dict(d))
    theirs = tmp_path / "sumo.fcd.xml"
    SC.sumo_run(run, work, fcd=str(theirs))
    rs.write_run(tmp_path / "run.h5", run)
    ours = write_fcd(tmp_path / "run.h5", tmp_path / "ringsim.fcd.xml", precision=10)

    def load(path):
        return {(round(float(ts.time), 6), v.id): v for ts, v in sumolib.xml.parse_fast_nested(
            str(path), "timestep", ["time"], "vehicle", list(ATTRIBUTES))}

    a, b = load(theirs), load(ours)
    assert len(a) == run.n * run.time.size and set(a) == set(b)
    assert sorted({v.id for v in a.values() if v.type == "av"}) == ["12", "5"]
    for name in ("type", "lane", "leaderID"):
        assert all(getattr(a[k], name) == getattr(b[k], name) for k in a), name
    for name in ("speed", "pos", "distance", "odometer", "leaderSpeed", "leaderGap"):
        err = max(abs(float(getattr(a[k], name)) - float(getattr(b[k], name))) for k in a)
        assert err < 1e-9, (name, err)
    for name in ("x", "y"):  # 64-point polyline per half ring: chord error R (1 - cos(π/128))
        err = max(abs(float(getattr(a[k], name)) - float(getattr(b[k], name))) for k in a)
        assert err < 0.02, (name, err)
    err = max(abs((float(a[k].angle) - float(b[k].angle) + 180) % 360 - 180) for k in a)
    assert err < 3.5  # SUMO: direction of the polyline segment (and the junction at pos 0)
    # SUMO's acceleration is that of the step that ended at t_k; ringsim's the one from t_k
    times = sorted({k[0] for k in a})
    err = max(abs(float(a[(t1, i)].acceleration) - float(b[(t0, i)].acceleration))
              for t0, t1 in itertools.pairwise(times) for i in map(str, range(1, run.n + 1))
              if float(b[(t1, i)].speed) > 0)
    assert err < 1e-9


def test_the_bridge_refuses_what_sumo_cannot_reproduce(work):
    d = SC.case_scenario("stable", "ballistic", 25.0)
    d["hdv"]["spread"] = {"a": 0.1}
    run = rs.simulate(rs.scenario_from_dict(d))
    with pytest.raises(ValueError, match="identical drivers"):
        SC.sumo_run(run, work)
    d = SC.case_scenario("stable", "euler", 25.0)
    with pytest.raises(ValueError, match="scheme"):
        SC.sumo_run(rs.simulate(rs.scenario_from_dict(d)), work)


def test_sumo_is_the_version_measured_or_newer():
    major, minor = (int(x) for x in libsumo.getVersion()[1].split()[-1].split(".")[:2])
    assert (major, minor) >= (1, 28), libsumo.getVersion()
    assert os.access(SC.sumo_binary("netconvert"), os.X_OK)
