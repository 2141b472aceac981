import matplotlib

matplotlib.use("Agg")

from pathlib import Path

import numpy as np
import pytest
from matplotlib.collections import LineCollection, PathCollection, QuadMesh

from ringsim import plot
from ringsim.errors import ParameterError
from ringsim.model.formation import platoon, uniform
from ringsim.design import MixedRing, cooperative_gain
from ringsim.sim.scenariofile import scenario_from_dict
from ringsim.sim.simulation import simulate


@pytest.fixture(scope="module")
def small_run():
    sc = scenario_from_dict({
        "ring": {"vehicles": 12},
        "av": {"ids": [3, 9], "controller": "h2"},
        "perturbation": [{"vehicle": 1, "start": 2.0, "duration": 1.0, "accel": -3.0}],
        "integrator": {"horizon": 20.0, "log_interval": 0.1},
    })
    return simulate(sc)


def _labels(ax):
    return ax.get_xlabel(), ax.get_ylabel()


def test_trajectories_figure(small_run, tmp_path):
    fig = plot.trajectories(small_run)
    ts, vp = fig.axes[0], fig.axes[1]
    assert _labels(ts) == ("time [s]", "position on the ring [m]")
    assert _labels(vp) == ("time [s]", "speed [m/s]")
    # time-space: one collection of HDV segments coloured by speed, one of AV segments
    lcs = [c for c in ts.collections if isinstance(c, LineCollection)]
    assert len(lcs) == 2
    assert lcs[0].get_array() is not None and lcs[0].get_array().size > 0
    # one line per vehicle plus the legend proxy
    assert len(vp.lines) == small_run.n + 1
    assert any(fig.axes[2].get_ylabel() == "speed [m/s]" for _ in [0])  # the colour bar
    assert "formation" in fig._suptitle.get_text()
    path = plot.save(fig, tmp_path / "traj.pdf")
    assert path.stat().st_size > 1000


def test_velocity_profiles_marks_braking(small_run):
    fig = plot.velocity_profiles(small_run)
    ax = fig.axes[0]
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels == ["AVs", "HDVs", "braking (vehicle 1)"]
    assert len(ax.patches) == 1
    x0, x1 = ax.patches[0].get_x(), ax.patches[0].get_x() + ax.patches[0].get_width()
    assert (x0, x1) == pytest.approx((2.0, 3.0))


def test_ring_snapshot_and_animation(small_run, tmp_path):
    fig = plot.ring_snapshot(small_run, time=2.5)
    ax = fig.axes[0]
    scat = [c for c in ax.collections if isinstance(c, PathCollection)]
    assert [len(c.get_offsets()) for c in scat] == [10, 2]
    assert ax.get_title() == "t = 2.5 s"
    assert plot.save(fig, tmp_path / "ring.png").stat().st_size > 1000
    out = plot.animate_ring(small_run, tmp_path / "ring.gif", every=40)
    assert out.stat().st_size > 1000
    with pytest.raises(ParameterError, match="must end in .gif or .mp4"):
        plot.animate_ring(small_run, tmp_path / "ring.avi")


def test_save_rejects_unknown_format(small_run, tmp_path):
    with pytest.raises(ParameterError, match=r"\.png, \.pdf or \.svg"):
        plot.save(plot.velocity_profiles(small_run), tmp_path / "x.jpg")


def test_pole_map_and_size_study(tmp_path):
    ds = [cooperative_gain(MixedRing(8, f.avs, 0.94, 1.5, 0.9)) for f in (platoon(8, 2),
                                                                          uniform(8, 2))]
    fig = plot.pole_map(ds)
    ax = fig.axes[0]
    assert _labels(ax) == ("real part [1/s]", "imaginary part [rad/s]")
    assert len(ax.collections) == 2
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["platoon {1,2}",
                                                                     "uniform {1,5}"]
    assert sum(len(c.get_offsets()) for c in ax.collections) == 2 * 15
    from ringsim.design.grid import size_study

    st = size_study([2], [8, 12], 0.94, 1.5, 0.9)
    fig = plot.size_study(st)
    assert len(fig.axes[0].lines) == 2
    np.testing.assert_allclose(fig.axes[0].lines[0].get_ydata(), st.J_uniform[0])
    assert plot.save(fig, tmp_path / "size.svg").stat().st_size > 1000


def test_marginal_gains_circles_first_violation():
    from ringsim.design import SetFunction
    from ringsim.design import chain_test

    f = SetFunction(8, 0.5, 2.5, 0.5, objective="J2", gamma=(0.01, 0.05, 0.1))
    test = chain_test(f, n_chains=4, seed=2)
    fig = plot.marginal_gains(test)
    ax = fig.axes[0]
    assert len(ax.lines) == 4
    np.testing.assert_allclose(ax.lines[0].get_ydata(), test.gains[0])
    assert (test.first_violation is not None) == (ax.get_legend() is not None)


def test_grid_classes_panels():
    from ringsim.design.grid import formation_grid

    g = formation_grid(8, 2, [0.3, 0.9], [0.5, 1.5], [10.0, 20.0])
    fig = plot.grid_classes(g)
    panels = [a for a in fig.axes if a.collections and isinstance(a.collections[0], QuadMesh)]
    assert len(panels) == 4  # best/worst × 2 spacings
    assert panels[0].get_title() == "s* = 10 m"
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    counts = g.kind_counts("best")
    assert legend[0].startswith(f"uniform: best {counts['uniform']}")


def test_sweep_plot_main_job(tmp_path, cli, monkeypatch):
    """`ringsim sweep … --plot` writes the sweep file and its figures into one folder."""
    base = tmp_path / "base.toml"
    base.write_text("""
[ring]
vehicles = 10
[av]
formation = "uniform"
count = 2
[[perturbation]]
vehicle = 1
start = 2.0
duration = 1.0
accel = -3.0
[integrator]
horizon = 30.0
""")
    sweep = tmp_path / "mini.toml"
    sweep.write_text("""
base = "base.toml"
[axes]
formation = ["uniform", "platoon"]
"perturbation.1.vehicle" = "1..3"
[variants.formation.uniform]
"av.formation" = "uniform"
[variants.formation.platoon]
"av.formation" = "platoon"
""")
    monkeypatch.chdir(tmp_path)
    code, out, err = cli("sweep", sweep, "--plot", "--workers", 1, "--json")
    assert code == 0, err
    import json

    data = json.loads(out)
    folder = tmp_path / "mini"
    assert Path(data["output"]).resolve() == (folder / "mini.h5").resolve()
    names = sorted(Path(p).name for p in data["figures"])
    assert names == ["comparison.png", "trajectories_platoon.png", "trajectories_uniform.png"]
    for name in names:
        assert (folder / name).stat().st_size > 5000
    # the re-simulated run of a formation is the run of the table
    from ringsim.sim.runfile import read_run
    from ringsim.sweep.sweepfile import read_sweep

    d = read_sweep(folder / "mini.h5")
    r = read_run(folder / "run_platoon.h5")
    row = [i for i, (f, v) in enumerate(zip(d.columns["formation"],
                                            d.columns["perturbation.1.vehicle"]))
           if f == "platoon" and v == 1][0]
    assert r.metrics["lq_cost"] == d.columns["lq_cost"][row]
    fig = plot.sweep_comparison(*plot.sweep_table_for_plot(d)[:2],
                                x=plot.sweep_table_for_plot(d)[2])
    ax = fig.axes[0]
    assert ax.get_xlabel() == "perturbed vehicle id" and ax.get_ylabel() == "settling time [s]"
    assert len(ax.lines) == 4  # two formations + two AV marker rows
    np.testing.assert_array_equal(ax.lines[0].get_xdata(), [1, 2, 3])


def test_plot_cli(small_run, tmp_path, cli):
    from ringsim.sim.runfile import write_run

    run_file = tmp_path / "run.h5"
    write_run(run_file, small_run)
    fig = tmp_path / "traj.png"
    code, out, err = cli("plot", "trajectories", run_file, "-o", fig, "--json")
    assert code == 0, err
    assert fig.stat().st_size > 5000
    before = fig.read_bytes()
    code, _, err = cli("plot", "trajectories", run_file, "-o", fig)
    assert code == 2 and "exists" in err and len(err.strip().splitlines()) == 1
    assert fig.read_bytes() == before
    code, _, err = cli("plot", "ring", run_file, "--time", 2.0, "-o", tmp_path / "ring.svg")
    assert code == 0, err
    assert (tmp_path / "ring.svg").read_text().startswith("<?xml")
    code, _, err = cli("plot", "poles", "--n", 8, "--linear", "0.94,1.5,0.9", "--avs", "1,2",
                       "--avs", "1,5", "--avs", "1,3", "-o", tmp_path / "poles.png")
    assert code == 0, err
    code, _, err = cli("plot", "chains", "--n", 8, "--linear", "0.5,2.5,0.5", "--gamma",
                       "0.01,0.05,0.1", "--chains", 3, "-o", tmp_path / "chains.png")
    assert code == 0, err
    assert (tmp_path / "chains.png").stat().st_size > 5000
    code, _, err = cli("plot", "sweep", run_file, "-o", tmp_path / "x.png")
    assert code == 2 and "is not a ringsim-sweep file" in err
    code, _, err = cli("plot", "grid")
    assert code == 2 and "needs a result FILE" in err
    code, _, err = cli("plot", "trajectories", run_file, "-o", tmp_path / "t.jpg")
    assert code == 2 and ".png, .pdf or .svg" in err


def test_pole_map_of_several_formations():
    rings = [(1, 2, 3), (1, 5, 9), (1, 2, 7)]
    ds = [cooperative_gain(MixedRing(12, avs, 0.94, 1.5, 0.9)) for avs in rings]
    fig = plot.pole_map(ds)
    texts = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert texts == ["platoon {1,2,3}", "uniform {1,5,9}", "abnormal {1,2,7}"]


def test_sweep_plot_refuses_existing_files_before_running(tmp_path, cli, monkeypatch):
    base = tmp_path / "base.toml"
    base.write_text('[ring]\nvehicles = 8\n[av]\nids = [1, 5]\n'
                    '[[perturbation]]\nvehicle = 2\nstart = 1.0\n[integrator]\nhorizon = 20.0\n')
    sweep = tmp_path / "seeds.toml"   # no formation axis: one trajectory figure ("run")
    sweep.write_text('base = "base.toml"\n[axes]\n"perturbation.1.vehicle" = [2, 3]\n')
    monkeypatch.chdir(tmp_path)
    (tmp_path / "seeds").mkdir()
    precious = tmp_path / "seeds" / "run_run.h5"
    precious.write_text("precious")
    code, out, err = cli("sweep", sweep, "--plot", "--workers", 1)
    assert code == 2 and "run_run.h5 exists" in err and len(err.strip().splitlines()) == 1
    assert precious.read_text() == "precious"
    assert not (tmp_path / "seeds" / "seeds.h5").exists()  # refused before running
    precious.unlink()
    code, out, err = cli("sweep", sweep, "--plot", "--workers", 1, "--json")
    assert code == 0, err
    import json

    names = sorted(Path(p).name for p in json.loads(out)["figures"])
    assert names == ["comparison.png", "trajectories_run.png"]
