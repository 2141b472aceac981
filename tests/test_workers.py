"""What a sweep worker starts with and does per point: the forkserver's preload, the worker's
set-up, the scenario of a point built from the base's sections."""

import json
import os
import subprocess
import sys

import pytest

import ringsim as rs
from ringsim.parallel import PoolExecutor

PROBE = r"""
import json, sys
import ringsim.sweep._preload as pre
loaded = {m: m in sys.modules for m in pre.UNUSED_BY_KERNEL + ("numpy.f2py",)}
import scipy.linalg  # still importable after the warm-up
import ringsim as rs
run = rs.simulate(rs.scenario_from_dict({"ring": {"vehicles": 6}, "av": {"ids": [2]},
                                          "integrator": {"horizon": 1.0}}))
print(json.dumps({"loaded": loaded, "status": run.status,
                  "hidden_left": [m for m in pre.UNUSED_BY_KERNEL if sys.modules.get(m, 0) is None]}))
"""


def test_preload_loads_the_kernel_without_what_the_kernel_does_not_use():
    """The forkserver's warm-up leaves scipy.linalg and cffi unimported (numba would import
    them, ~0.25 s of every sweep's start-up) and importable afterwards."""
    out = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True,
                         check=True)
    got = json.loads(out.stdout)
    assert got["loaded"] == {"scipy.linalg": False, "cffi": False, "numpy.f2py": False}
    assert got["hidden_left"] == [] and got["status"] == "ok"


def _worker_state():
    from threadpoolctl import threadpool_info

    return {"scipy_linalg": "scipy.linalg" in sys.modules,
            "openblas_env": os.environ.get("OPENBLAS_NUM_THREADS"),
            "blas_threads": sorted({p["num_threads"] for p in threadpool_info()
                                    if p["user_api"] == "blas"})}


@pytest.mark.skipif(sys.platform == "win32", reason="no forkserver")
def test_a_pool_worker_has_one_blas_thread_and_no_scipy_linalg():
    from ringsim.parallel import WORKER_PRELOAD
    from ringsim.sweep.tasks import warm_up

    ex = PoolExecutor(2, initializer=warm_up, preload=WORKER_PRELOAD)
    try:
        (_, state), = list(ex.results([ex.submit(_worker_state)]))
    finally:
        ex.close()
    assert state == {"scipy_linalg": False, "openblas_env": "1", "blas_threads": [1]}


_BASE = """
[ring]
vehicles = 12
[av]
formation = "uniform"
count = 3
[[perturbation]]
vehicle = 1
start = 2.0
duration = 1.0
accel = -3.0
[integrator]
horizon = 20.0
"""

_SWEEP = """
base = "base.toml"
[axes]
formation = ["uniform", "platoon"]
"perturbation.1.vehicle" = [1, 5]
"hdv.seed" = [0, 3]
"integrator.dt" = [0.01, 0.02]
[variants.formation.uniform]
"av.formation" = "uniform"
[variants.formation.platoon]
"av.formation" = "platoon"
"av.start" = 4
"""


def test_a_points_scenario_rebuilds_only_the_tables_its_overrides_touch(tmp_path):
    from ringsim.sweep.tasks import Chunk, _base_sections, _scenario

    (tmp_path / "base.toml").write_text(_BASE)
    sweep = rs.sweep_from_text(_SWEEP, base_dir=tmp_path)
    chunk = Chunk(base_doc=sweep._base_doc, base_dir=str(tmp_path), points=(), gains={})
    base = _base_sections(chunk)
    for point in sweep.points:
        got = _scenario(chunk, point.overrides, base)
        assert got == sweep.scenario_of(point.overrides), point.label
        for name in ("ring", "limits", "metrics", "noise", "initial"):
            assert getattr(got, name) is base[name]  # reused, not rebuilt
        for name in ("av", "hdv", "integrator"):
            assert getattr(got, name) is not base[name]
        assert got.perturbations is not base["perturbation"]
        assert got.perturbations[0].vehicle == dict(point.coords)["perturbation.1.vehicle"]
