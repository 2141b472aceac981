"""The run file: one simulated :class:`~ringsim.simulation.Run` in HDF5 (``ringsim run -o``).

Layout (every dataset has a ``units`` attribute; ``1`` = dimensionless or an id)::

    /                        root attributes
      format = "ringsim-run", format_version = 1, software = "ringsim", software_version,
      created (UTC ISO 8601), scenario (the full scenario as TOML text, see
      ringsim.scenario.scenario_to_toml), seed (of every random draw), n, avs (AV ids),
      formation ("uniform" | "platoon" | "abnormal" | "none"), controller, v_eq [m/s],
      length [m]
    time          (time)            [s]      dimension scale: logged times
    vehicle       (vehicle)         [1]      dimension scale: vehicle ids 1..n
    av            (av)              [1]      dimension scale: AV ids (rows of K, columns of
                                             command)
    position      (time, vehicle)   [m]      unwrapped, decreasing along the ring
    velocity      (time, vehicle)   [m/s]
    acceleration  (time, vehicle)   [m/s^2]  applied acceleration
    spacing       (time, vehicle)   [m]      gap to the leader (vehicle i follows i - 1)
    command       (time, av)        [m/s^2]  AV command u (NaN for controller "human")
    is_av         (vehicle)         [1]      int8, 1 for AVs
    s_eq          (vehicle)         [m]      equilibrium spacing
    hdv_<param>   (vehicle)         [model units]  drawn car-following parameter per vehicle
                                             (hdv_alpha, hdv_beta, ...; NaN at controlled
                                             AVs)
    tau           (av)              [s]      actuator lag (NaN for controller "human")
    emergency_braking_steps (vehicle) [1]    steps spent in emergency braking
    state         (state)           [1]      dimension scale 1..2n (spacing errors of vehicles
                                             1..n, then speed errors)   -- h2 / file only
    K             (av, state)       [1/s^2 | 1/s]  gain of u = -K x(t - delay) -- h2 / file
    acc_gain_spacing, acc_gain_speed, acc_gain_leader_speed (av)  [1/s^2], [1/s], [1/s]
                                             ACC law coefficients           -- acc only
    event         (event)           [1]      dimension scale 0..m-1
    event_step    (event)           [1]      integration step of the event
    event_time    (event)           [s]
    event_vehicle (event)           [1]      vehicle id
    event_kind    (event)           [1]      int8; flag_meanings "emergency_braking collision"
    /metrics/                       scalar datasets: settling_time [s] (NaN: not settled),
                                    settled [1], lq_cost [1], min_spacing [m], min_speed [m/s],
                                    emergency_braking_steps [1], collided [1], events [1],
                                    steps [1], settling_band [m/s], settling_start [s]

Rows of a run stopped by a collision are NaN after the stop.  ``xarray.open_dataset(path,
engine="h5netcdf")`` gives the root datasets with ``time`` and ``vehicle`` coordinates.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np

from ._h5util import add_dataset, as_str, atomic_h5, open_checked, write_root_attrs
from .errors import ResultFileError, ScenarioError

__all__ = ["write_run", "read_run", "run_metrics", "run_info", "FORMAT", "FORMAT_VERSION"]

FORMAT = "ringsim-run"
FORMAT_VERSION = 1

_METRIC_UNITS = {"settling_time": "s", "settled": "1", "lq_cost": "1", "min_spacing": "m",
                 "min_speed": "m/s", "emergency_braking_steps": "1", "collided": "1",
                 "events": "1", "steps": "1"}
_BOOL_METRICS = ("settled", "collided")
_ACC_TERMS = (("acc_gain_spacing", "1/s^2"), ("acc_gain_speed", "1/s"),
              ("acc_gain_leader_speed", "1/s"))
_TRAJECTORIES = (("position", "m", "unwrapped position, decreasing along the ring"),
                 ("velocity", "m/s", "speed"),
                 ("acceleration", "m/s^2", "applied acceleration"),
                 ("spacing", "m", "spacing to the leader"))


def _formation_kind(n, avs):
    from .formation import classify

    return classify(n, avs) if avs else "none"


def write_run(path, run, force=False):
    """Write ``run`` to ``path`` (HDF5, atomic: a failed write leaves no file).

    Parameters
    ----------
    path : str or Path
    run : Run
    force : bool
        Overwrite an existing file; otherwise it is a :class:`ResultFileError`.
    """
    from .scenario import PARAM_UNITS, scenario_to_toml
    from .simulation import EVENT_KINDS

    s, eq = run.scenario, run.equilibrium
    avs = np.asarray(run.avs, dtype=np.int64)
    with atomic_h5(path, force=force) as f:
        write_root_attrs(f, FORMAT, FORMAT_VERSION, scenario=scenario_to_toml(s),
                         seed=run.seeds["hdv"], n=run.n, avs=avs,
                         formation=_formation_kind(run.n, run.avs),
                         controller=s.av.controller, v_eq=eq.v_eq, length=eq.length)
        add_dataset(f, "time", run.time, "s", description="logged time")
        add_dataset(f, "vehicle", run.vehicle.astype(np.int64), "1", description="vehicle id")
        add_dataset(f, "av", avs, "1", description="AV id")
        for name in ("time", "vehicle", "av"):
            f[name].make_scale(name)
        for name, units, text in _TRAJECTORIES:
            add_dataset(f, name, getattr(run, name), units, dims=("time", "vehicle"),
                        description=text)
        add_dataset(f, "command", run.command, "m/s^2", dims=("time", "av"),
                    description="AV command u (after saturation, before the actuator lag)")
        add_dataset(f, "is_av", run.is_av.astype(np.int8), "1", dims=("vehicle",),
                    description="1 for AVs, 0 for HDVs")
        add_dataset(f, "s_eq", eq.s_eq, "m", dims=("vehicle",),
                    description="equilibrium spacing")
        for name, values in run.hdv_params.items():
            add_dataset(f, f"hdv_{name}", values, PARAM_UNITS[name], dims=("vehicle",),
                        description=f"car-following parameter {name} ({s.hdv.model})")
        add_dataset(f, "tau", run.tau, "s", dims=("av",), description="actuator lag")
        add_dataset(f, "emergency_braking_steps", run.emergency_braking_steps, "1",
                    dims=("vehicle",), description="integration steps in emergency braking")
        if run.K is not None:
            add_dataset(f, "state", np.arange(1, 2 * run.n + 1, dtype=np.int64), "1",
                        description="state index: 1..n spacing errors, n+1..2n speed errors")
            f["state"].make_scale("state")
            add_dataset(f, "K", run.K, "1/s^2 (spacing columns), 1/s (speed columns)",
                        dims=("av", "state"), description="gain of u = -K x(t - delay)")
        if run.acc_gain is not None:
            for j, (name, units) in enumerate(_ACC_TERMS):
                add_dataset(f, name, run.acc_gain[:, j], units, dims=("av",),
                            description="ACC law u = c_s s~_i + c_v v~_i + c_l v~_(i-1)")
        ev = run.events
        add_dataset(f, "event", np.arange(len(ev), dtype=np.int64), "1",
                    description="event number")
        f["event"].make_scale("event")
        add_dataset(f, "event_step", np.array([e.step for e in ev], dtype=np.int64), "1",
                    dims=("event",), description="integration step")
        add_dataset(f, "event_time", np.array([e.time for e in ev], dtype=float), "s",
                    dims=("event",))
        add_dataset(f, "event_vehicle", np.array([e.vehicle for e in ev], dtype=np.int64),
                    "1", dims=("event",), description="vehicle id")
        kind = add_dataset(f, "event_kind", np.array([EVENT_KINDS.index(e.kind) for e in ev],
                                                     dtype=np.int8), "1", dims=("event",))
        kind.attrs["flag_values"] = np.arange(len(EVENT_KINDS), dtype=np.int8)
        kind.attrs["flag_meanings"] = " ".join(EVENT_KINDS)
        g = f.create_group("metrics")
        for name, units in _METRIC_UNITS.items():
            value = run.metrics[name]
            value = np.int8(value) if name in _BOOL_METRICS else value
            add_dataset(g, name, value, units)
        add_dataset(g, "settling_band", s.metrics.settling_band, "m/s")
        add_dataset(g, "settling_start", s.settling_start, "s")


def _open(path):
    return open_checked(path, FORMAT, "run file")


def _scenario(f, path):
    from .scenario import scenario_from_dict

    try:
        return scenario_from_dict(tomllib.loads(as_str(f.attrs["scenario"])))
    except (KeyError, tomllib.TOMLDecodeError, ScenarioError) as exc:
        raise ResultFileError(f"{path}: the stored scenario cannot be read: {exc}") from None


def _metrics(group):
    out = {}
    for name in _METRIC_UNITS:
        value = group[name][()]
        out[name] = (bool(value) if name in _BOOL_METRICS
                     else int(value) if np.issubdtype(value.dtype, np.integer) else float(value))
    return out


def read_run(path):
    """Read a run file written by :func:`write_run`.

    Returns
    -------
    Run
        The same fields as the simulated run (the scenario is rebuilt from the stored TOML).
    """
    from .simulation import EVENT_KINDS, Equilibrium, Event, Run

    with _open(path) as f:
        try:
            scenario = _scenario(f, path)
            events = tuple(Event(step=int(s), time=float(t), vehicle=int(i),
                                 kind=EVENT_KINDS[int(c)])
                           for s, t, i, c in zip(f["event_step"][()], f["event_time"][()],
                                                 f["event_vehicle"][()], f["event_kind"][()]))
            acc = (np.stack([f[name][()] for name, _ in _ACC_TERMS], axis=1)
                   if _ACC_TERMS[0][0] in f else None)
            return Run(
                scenario=scenario, time=f["time"][()], position=f["position"][()],
                velocity=f["velocity"][()], acceleration=f["acceleration"][()],
                spacing=f["spacing"][()], command=f["command"][()],
                is_av=f["is_av"][()].astype(bool),
                hdv_params={name: f[f"hdv_{name}"][()] for name, _ in scenario.hdv.params},
                tau=f["tau"][()], K=f["K"][()] if "K" in f else None, acc_gain=acc,
                equilibrium=Equilibrium(v_eq=float(f.attrs["v_eq"]), s_eq=f["s_eq"][()],
                                        length=float(f.attrs["length"])),
                events=events, emergency_braking_steps=f["emergency_braking_steps"][()],
                metrics=_metrics(f["metrics"]), seeds={"hdv": int(f.attrs["seed"])})
        except KeyError as exc:
            raise ResultFileError(f"{path} is an incomplete run file: {exc}") from None


def run_metrics(path, band=None):
    """Metrics of a run file, the settling time recomputed with another speed band.

    Parameters
    ----------
    path : str or Path
    band : float, optional
        Speed band θ [m/s]; default the scenario's ``metrics.settling_band``.

    Returns
    -------
    dict
        The stored metrics with ``settling_time`` [s], ``settled`` and ``settling_band``
        [m/s] for ``band``.
    """
    from .metrics import settling_time

    with _open(path) as f:
        try:
            metrics = _metrics(f["metrics"])
            stored_band = float(f["metrics/settling_band"][()])
            t0 = float(f["metrics/settling_start"][()])
            band = stored_band if band is None else band
            metrics["settling_time"], metrics["settled"] = settling_time(
                f["time"][()], f["velocity"][()], t0, band)
        except KeyError as exc:
            raise ResultFileError(f"{path} is an incomplete run file: {exc}") from None
    metrics["settling_band"] = float(band)
    return metrics


def run_info(path):
    """Summary of a run file without reading the trajectories.

    Returns
    -------
    dict
        ``attrs`` (root attributes, the scenario TOML excluded), ``scenario`` (Scenario),
        ``metrics`` (stored), ``sizes`` (length of each dimension) and ``file_size`` [bytes].
    """
    with _open(path) as f:
        try:
            attrs = {k: (as_str(v) if isinstance(v, (bytes, str)) else v)
                     for k, v in f.attrs.items() if k != "scenario"}
            sizes = {name: int(f[name].shape[0])
                     for name in ("time", "vehicle", "av", "event", "state") if name in f}
            return {"attrs": attrs, "scenario": _scenario(f, path),
                    "metrics": _metrics(f["metrics"]), "sizes": sizes,
                    "file_size": Path(path).stat().st_size}
        except KeyError as exc:
            raise ResultFileError(f"{path} is an incomplete run file: {exc}") from None
