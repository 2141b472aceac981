"""From a scenario to the kernel's inputs: the named groups of :mod:`ringsim.sim._kernel`.

:func:`prepare` validates the call, takes the drawn drivers and the equilibrium of the
scenario (computed once per scenario, :class:`~ringsim.sim.scenario.Scenario`), the controller
(:mod:`ringsim.sim.controller`), builds every group by keyword and preallocates the outputs.
:func:`~ringsim.sim.simulation.simulate` is ``prepare`` + the kernel + the metrics; the
benchmark feeds the same groups to its NumPy baseline.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError, ScenarioError
from ..model.carfollow import hdv_model
from ..model.equilibrium import equilibrium_positions
from ..model.population import initial_deviations, noise_samples
from ..config.fields import steps
from .codes import MODEL_CODES, OUT_SIZE, SCHEME_CODES
from .controller import controller_inputs
from .scenario import Scenario

__all__ = ["prepare", "Prepared", "MAX_EVENTS"]

MAX_EVENTS = 4096
"""Event rows kept per run (the total count is reported even beyond this)."""


@dataclass(frozen=True, eq=False)
class Prepared:
    """The kernel inputs of one run and what :func:`simulate` needs to build its result.

    Attributes
    ----------
    groups : dict of str to namedtuple
        The kernel's arguments by name: ``state``, ``veh``, ``ctrl``, ``lim``, ``pert``,
        ``noise``, ``integ``, ``weights``, ``out``.
    scenario : Scenario
    human : bool
        Controller ``"human"``.
    hdv_params : dict of str to ndarray, shape (n,)
        Car-following parameters each vehicle drives with (NaN at controlled AVs).
    tau : ndarray, shape (k,)
        AV lags [s] (zeros for ``"human"``).
    """

    groups: dict
    scenario: Scenario
    human: bool
    hdv_params: dict
    tau: np.ndarray

    def args(self):
        """The groups in the kernel's argument order."""
        g = self.groups
        return (g["state"], g["veh"], g["ctrl"], g["lim"], g["pert"], g["noise"], g["integ"],
                g["weights"], g["out"])

    @property
    def outputs(self):
        return self.groups["out"]


_vehicle_cache = OrderedDict()


def _vehicles(scenario, human):
    """``(Vehicles, hdv_params, tau)``: the vehicle group and what the run reports.

    Kept for the last scenarios by everything it depends on, so the runs of a sweep chunk that
    differ only in their perturbation or noise share it (the kernel never writes these
    arrays; the run gets copies of what it reports).
    """
    av, ring = scenario.av, scenario.ring
    key = (scenario.n, scenario.hdv, av.tau, av.tau_spread, scenario.avs, human, av.spacing,
           av.length, ring.v_eq, ring.length, scenario.limits.v_max)
    hit = _vehicle_cache.get(key)
    if hit is None:
        hit = _vehicle_cache[key] = _build_vehicles(scenario, human)
        while len(_vehicle_cache) > 32:
            _vehicle_cache.popitem(last=False)
    veh, params, tau = hit
    return veh, {k: v.copy() for k, v in params.items()}, tau.copy()


def _build_vehicles(scenario, human):
    from .groups import Vehicles

    n, k, is_av = scenario.n, scenario.k, scenario.is_av
    pop, eq = scenario.population, scenario.equilibrium
    # AV rows of the kernel table hold the nominal driver: used by human-driven AVs, ignored
    # (role 1) otherwise.
    drive = {name: np.where(is_av, nominal, pop.hdv[name])
             for name, nominal in scenario.hdv.params}
    table = hdv_model(scenario.hdv.model, **drive).kernel_parameters(n)
    params = drive if human else {name: np.where(is_av, np.nan, x) for name, x in drive.items()}
    av_index = np.flatnonzero(is_av).astype(np.int64)
    tau = np.zeros(k) if human else pop.tau[av_index].copy()
    # Human-driven AVs stay in av_index with role 0 (HDV law, zero local gains, no lag), so the
    # kernel still adds their accelerations to the u-term of the LQ cost.
    role = (is_av & (not human)).astype(np.int8)
    veh = Vehicles(length=float(eq.length), lengths=np.array(eq.lengths, dtype=float),
                   model=MODEL_CODES[scenario.hdv.model],
                   hdv_par=table, role=role, av_index=av_index, tau=tau,
                   s_eq=np.array(eq.s_eq, dtype=float), v_eq=float(eq.v_eq))
    return veh, params, tau


def _perturbations(scenario):
    from .groups import Perturbations

    windows = scenario.perturbation_steps()
    return Perturbations(
        vehicle=np.array([q.vehicle - 1 for q in scenario.perturbations], dtype=np.int64),
        start=np.array([w[0] for w in windows], dtype=np.int64),
        stop=np.array([w[1] for w in windows], dtype=np.int64),
        accel=np.array([q.accel for q in scenario.perturbations], dtype=float))


def _noise(scenario):
    """Noise group: the disturbed vehicles and their samples ``σ/√dt · N(0, 1)`` per step."""
    from .groups import Noise

    ids = scenario.noisy
    if not ids:
        return Noise(vehicle=np.zeros(0, dtype=np.int64), w=np.zeros((0, 0)))
    noise, it = scenario.noise, scenario.integrator
    w = noise_samples(ids, it.n_steps, noise.seed)
    w *= noise.sigma / np.sqrt(it.dt)
    return Noise(vehicle=np.array(ids, dtype=np.int64) - 1, w=w)


def initial_state(scenario):
    """Positions, speeds and actuator states the run starts from (spec §7).

    The equilibrium, or with ``[initial]`` the equilibrium moved by the drawn deviations
    (spacings still summing to the ring length).  A deviation that closes a gap is a
    :class:`ScenarioError` naming ``initial.spacing_spread``.
    """
    from .groups import State

    eq, n = scenario.equilibrium, scenario.n
    s, v = eq.s_eq, np.full(n, eq.v_eq)
    init = scenario.initial
    if init.on:
        ds, dv = initial_deviations(n, init.spacing_spread, init.speed_spread, init.seed)
        s, v = s + ds, np.clip(v + dv, 0.0, scenario.limits.v_max)
        if not (s > 0).all():
            raise ScenarioError(f"initial.spacing_spread = {init.spacing_spread:.6g} m closes "
                                f"a gap (smallest equilibrium gap {eq.s_eq.min():.6g} m)")
    lengths = None if not eq.lengths.any() else eq.lengths
    return State(position=equilibrium_positions(s, lengths), velocity=v,
                 acceleration=np.zeros(n))


def prepare(scenario, gains=None):
    """Kernel inputs of ``scenario`` (see the module docstring).

    Parameters
    ----------
    scenario : Scenario
    gains : CooperativeDesign, Gains or ndarray (k, 2n), optional
        Gain to use instead of designing (``"h2"``) or reading it (``"file"``).

    Returns
    -------
    Prepared
    """
    from .groups import Controller, Integrator, Limits, Outputs, Weights

    if not isinstance(scenario, Scenario):
        raise ParameterError(f"scenario must be a Scenario, got {type(scenario).__name__}")
    n, k, av, lim, it = scenario.n, scenario.k, scenario.av, scenario.limits, \
        scenario.integrator
    human = av.controller == "human"
    ci = controller_inputs(scenario, gains)
    veh, params, tau = _vehicles(scenario, human)

    n_log = it.n_log
    out = Outputs(position=np.full((n_log, n), np.nan), velocity=np.full((n_log, n), np.nan),
                  acceleration=np.full((n_log, n), np.nan), spacing=np.full((n_log, n), np.nan),
                  command=np.full((n_log, k), np.nan), eb_steps=np.zeros(n, dtype=np.int64),
                  events=np.zeros((MAX_EVENTS, 3), dtype=np.int64), out=np.zeros(OUT_SIZE))
    gs, gv, gu = av.gamma
    groups = {
        "state": initial_state(scenario),
        "veh": veh,
        "ctrl": Controller(kind=ci.kind, K=ci.K, acc_gain=ci.acc_gain,
                           delay_steps=scenario.delay_steps),
        "lim": Limits(a_min=lim.a_min, a_max=lim.a_max, v_max=lim.v_max,
                      emergency_braking=lim.emergency_braking,
                      saturate_commands=lim.saturate_commands),
        "pert": _perturbations(scenario),
        "noise": _noise(scenario),
        "integ": Integrator(dt=it.dt, n_steps=it.n_steps, scheme=SCHEME_CODES[it.scheme],
                            log_every=it.log_every, stop_on_collision=it.stop_on_collision),
        "weights": Weights(gamma_s=gs, gamma_v=gv, gamma_u=gu,
                           burn_in=steps("metrics.burn_in", scenario.metrics.burn_in, it.dt)),
        "out": out,
    }
    return Prepared(groups=groups, scenario=scenario, human=human, hdv_params=params, tau=tau)
