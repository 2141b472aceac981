"""Nonlinear simulation of a scenario: heterogeneity, equilibrium, controller, kernel (spec §7).

:func:`simulate` turns a validated :class:`~ringsim.scenario.Scenario` into a :class:`Run`:

1. :func:`draw_population` draws every random quantity from
   ``numpy.random.default_rng(hdv.seed)`` in a fixed order: for each parameter of the HDV
   model in its field order (OVM: alpha, beta, v_max, s_st, s_go; IDM: a, b, v0, s0, T, delta)
   ``n`` values ``nominal + U[-spread, +spread]``, one per vehicle id 1..n, then ``n`` actuator
   lags ``tau + U[-tau_spread, +tau_spread]``.  Values are drawn for every vehicle whether it is
   an AV or not (and with zero spread), so a vehicle's draw does not depend on the formation or
   on the other spreads; the AVs use their entries of the lag draw.
2. :func:`solve_equilibrium`: every HDV at its own equilibrium spacing at the common v*, the AVs
   at the configured spacing (default the nominal s*); v* given, or solved with ``brentq`` so
   that the spacings sum to the ring length.  Initial state: exact equilibrium,
   ``p_1 = 0``, ``p_i = p_{i-1} - s_i``, every speed v*, every acceleration 0.
3. The AV controller: ``"h2"`` designs ``K`` on the nominal linearisation (:func:`design_gain`);
   ``"file"`` reads a gains file; ``"acc"`` is the local law of spec §4 with the nominal
   α1..α3; ``"human"`` drives the AVs as nominal HDVs (no lag, no command) that are still
   reported as AVs, and whose accelerations still enter the ``uᵀRu`` term of the LQ cost.
4. The numba kernel (:mod:`ringsim._kernel`) integrates; its status becomes
   :class:`SimulationError` (non-finite state) or a recorded collision.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import ParameterError, ScenarioError, SimulationError
from .scenario import Scenario

__all__ = ["simulate", "design_gain", "draw_population", "solve_equilibrium", "Run",
           "Population", "Equilibrium", "Event", "EVENT_KINDS"]

#: Names of the kernel's event kinds, by code.
EVENT_KINDS = ("emergency_braking", "collision")
_MAX_EVENTS = 65536  # rows kept; the total count is reported even beyond this


@dataclass(frozen=True, eq=False)
class Population:
    """Drawn per-vehicle quantities (see the module docstring for the draw order).

    Attributes
    ----------
    hdv : dict of str to ndarray, shape (n,)
        HDV model parameters per vehicle id 1..n (units as in :mod:`ringsim.carfollow`).
    tau : ndarray, shape (n,)
        Actuator lag per vehicle [s] (only the AVs' entries are used).
    """

    hdv: dict
    tau: np.ndarray


@dataclass(frozen=True, eq=False)
class Equilibrium:
    """The equilibrium the ring starts in.

    Attributes
    ----------
    v_eq : float
        Common speed v* [m/s].
    s_eq : ndarray, shape (n,)
        Equilibrium spacing per vehicle [m].
    length : float
        Ring length L [m] (``s_eq.sum()``).
    """

    v_eq: float
    s_eq: np.ndarray
    length: float


@dataclass(frozen=True)
class Event:
    """An event recorded by the kernel.

    Attributes
    ----------
    step : int
        Integration step of the state where it happened.
    time : float
        ``step * dt`` [s].
    vehicle : int
        Vehicle id (1-based).
    kind : str
        ``"emergency_braking"`` (onset) or ``"collision"``.
    """

    step: int
    time: float
    vehicle: int
    kind: str


@dataclass(frozen=True, eq=False)
class Run:
    """Result of :func:`simulate` (also what :func:`ringsim.runfile.read_run` returns).

    Attributes
    ----------
    scenario : Scenario
    time : ndarray, shape (n_log,)
        Logged times [s].
    position, velocity, acceleration, spacing : ndarray, shape (n_log, n)
        Unwrapped position [m] (decreasing along the ring), speed [m/s], applied acceleration
        [m/s^2], spacing to the leader [m]; rows after a collision stop are NaN.
    command : ndarray, shape (n_log, k)
        AV commands u [m/s^2] (after saturation, before the lag); NaN for ``"human"``.
    is_av : ndarray of bool, shape (n,)
    hdv_params : dict of str to ndarray, shape (n,)
        Car-following parameters each vehicle drives with; NaN for controlled AVs, nominal for
        human-driven AVs.
    tau : ndarray, shape (k,)
        Actuator lag of each AV [s]; NaN for ``"human"``.
    K : ndarray, shape (k, 2n), or None
        Gain of ``u = -K x(t - τd)`` (controllers ``"h2"`` and ``"file"``).
    acc_gain : ndarray, shape (k, 3), or None
        ACC coefficients ``(c_s, c_v, c_leader)`` of ``u = c_s s̃_i + c_v ṽ_i + c_leader ṽ_{i-1}``
        [1/s^2, 1/s, 1/s] (controller ``"acc"``).
    equilibrium : Equilibrium
    events : tuple of Event
    emergency_braking_steps : ndarray of int64, shape (n,)
        Steps each vehicle spent in emergency braking.
    metrics : dict
        ``settling_time`` [s] (NaN if not settled), ``settled``, ``lq_cost``, ``min_spacing``
        [m], ``min_speed`` [m/s], ``emergency_braking_steps`` (total), ``collided``,
        ``events`` (count, may exceed ``len(events)``), ``steps`` (integrated).
    seeds : dict
        ``{"hdv": seed}``: the seed of every draw.
    """

    scenario: Scenario
    time: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    spacing: np.ndarray
    command: np.ndarray
    is_av: np.ndarray
    hdv_params: dict
    tau: np.ndarray
    K: np.ndarray | None
    acc_gain: np.ndarray | None
    equilibrium: Equilibrium
    events: tuple
    emergency_braking_steps: np.ndarray
    metrics: dict
    seeds: dict

    @property
    def n(self):
        """Number of vehicles."""
        return self.is_av.size

    @property
    def avs(self):
        """AV ids (1-based, sorted)."""
        return tuple(int(i) + 1 for i in np.flatnonzero(self.is_av))

    @property
    def vehicle(self):
        """Vehicle ids 1..n, shape (n,)."""
        return np.arange(1, self.n + 1)

    @property
    def collided(self):
        """Whether a collision happened."""
        return bool(self.metrics["collided"])


def draw_population(scenario):
    """Draw the heterogeneous HDV parameters and AV lags of ``scenario`` (see module doc).

    Returns
    -------
    Population
    """
    n, hdv, av = scenario.n, scenario.hdv, scenario.av
    rng = np.random.default_rng(hdv.seed)
    params = {k: p + rng.uniform(-h, h, n) for (k, p), (_, h) in zip(hdv.params, hdv.spread)}
    tau = av.tau + rng.uniform(-av.tau_spread, av.tau_spread, n)
    return Population(hdv=params, tau=tau)


def _av_mask(scenario):
    mask = np.zeros(scenario.n, dtype=bool)
    mask[np.asarray(scenario.avs, dtype=int) - 1] = True
    return mask


def _spacings(scenario, drivers, nominal, is_av, v):
    s = np.asarray(drivers.equilibrium_spacing(v), dtype=float).copy()
    spacing = scenario.av.spacing
    s[is_av] = nominal.equilibrium_spacing(v) if spacing is None else spacing
    return s


def solve_equilibrium(scenario, population):
    """Equilibrium of the ring (spec §7): own spacing per HDV at the common v*.

    With ``ring.length`` given, v* solves ``Σ s_i(v*) = L`` on ``(0, v_lim)``, ``v_lim`` the
    smallest of the HDV free speeds and ``limits.v_max``; a length outside the reachable range
    is a :class:`ScenarioError` naming ``ring.length``.

    Returns
    -------
    Equilibrium
    """
    from .carfollow import hdv_model

    is_av = _av_mask(scenario)
    drivers = hdv_model(scenario.hdv.model, **population.hdv)
    nominal = scenario.hdv.nominal_model()
    L = scenario.ring.length
    if L is None:
        v = scenario.ring.v_eq
        s = _spacings(scenario, drivers, nominal, is_av, v)
        return Equilibrium(v_eq=float(v), s_eq=s, length=float(s.sum()))
    from scipy.optimize import brentq

    free = population.hdv[scenario.hdv.free_speed_key]
    v_lim = min(free.min(), nominal.v_limit, scenario.limits.v_max)
    # The OVM/IDM spacings grow strictly with v*, so the reachable lengths are the open
    # interval between the sums at the ends.
    v_lo, v_hi = v_lim * 1e-12, v_lim * (1.0 - 1e-12)
    total = lambda v: float(_spacings(scenario, drivers, nominal, is_av, v).sum())
    lo, hi = total(v_lo), total(v_hi)
    if not lo < L < hi:
        raise ScenarioError(f"ring.length = {L:g} m is impossible: the equilibrium spacings of "
                            f"the {scenario.n} vehicles sum to between {lo:.6g} and {hi:.6g} m "
                            f"for 0 < v* < {v_lim:g} m/s")
    v = brentq(lambda x: total(x) - L, v_lo, v_hi, xtol=1e-13, rtol=4 * np.finfo(float).eps)
    s = _spacings(scenario, drivers, nominal, is_av, v)
    return Equilibrium(v_eq=float(v), s_eq=s, length=float(L))


MAX_H2_RING = 1000
"""Largest ring for which :func:`design_gain` designs the dense H2 gain (minutes beyond)."""


def design_gain(scenario, v_eq=None):
    """H2-optimal gain of the scenario's formation on the nominal linearisation (spec §5).

    Parameters
    ----------
    scenario : Scenario
    v_eq : float, optional
        Equilibrium speed [m/s]; default the scenario's (solved when ``ring.length`` is set).

    Returns
    -------
    CooperativeDesign
        Pass it to :func:`simulate` as ``gains=`` to reuse it over many runs.
    """
    from .linear import MixedRing, cooperative_gain

    if scenario.n > MAX_H2_RING:
        raise ScenarioError(f"av.controller = \"h2\" solves a Riccati equation of size 2n - 1 "
                            f"= {2 * scenario.n - 1}; ring.vehicles = {scenario.n} is beyond "
                            f"{MAX_H2_RING}: use av.controller = \"acc\" (local, any size)")
    if v_eq is None:
        v_eq = solve_equilibrium(scenario, draw_population(scenario)).v_eq
    ring = MixedRing.from_hdv(scenario.n, scenario.avs, scenario.hdv.nominal_model(), v_eq=v_eq)
    return cooperative_gain(ring, scenario.av.gamma)


def _gain_matrix(scenario, gains, v_eq):
    """``K`` (k, 2n) from ``gains`` (design, gains file or array) or from the scenario."""
    n, avs = scenario.n, scenario.avs
    if gains is None and scenario.av.controller == "h2":
        return design_gain(scenario, v_eq).K
    if gains is None:
        from .gainsfile import read_gains  # h5py: imported only when a file is read

        g = read_gains(scenario.av.gains_file)
        where, error = f"av.gains_file = {scenario.av.gains_file}", ScenarioError
        K, for_n, for_avs = g.K, g.n, tuple(g.avs)
    else:
        where, error = "gains", ParameterError
        if hasattr(gains, "ring"):  # a CooperativeDesign
            K, for_n, for_avs = gains.K, gains.ring.n, tuple(gains.ring.avs)
        elif hasattr(gains, "avs"):  # a Gains read from a file
            K, for_n, for_avs = gains.K, gains.n, tuple(gains.avs)
        else:
            K, for_n, for_avs = gains, n, avs
    if (for_n, for_avs) != (n, avs):
        raise error(f"{where} is for n = {for_n} with AVs {list(for_avs)}; the scenario has "
                    f"n = {n} with AVs {list(avs)}")
    K = np.asarray(K, dtype=float)
    if K.shape != (len(avs), 2 * n) or not np.all(np.isfinite(K)):
        raise error(f"{where}: K must be a finite ({len(avs)}, {2 * n}) array, got shape "
                    f"{K.shape}")
    return K


def _controller(scenario, gains, v_eq):
    """Kernel controller inputs ``(ctrl, K, acc_gain)``."""
    k, n, controller = scenario.k, scenario.n, scenario.av.controller
    if gains is not None and controller not in ("h2", "file"):
        raise ParameterError(f"gains= is only used by the h2 and file controllers, not "
                             f"{controller!r}")
    if controller in ("h2", "file"):
        return 0, np.ascontiguousarray(_gain_matrix(scenario, gains, v_eq)), np.zeros((k, 3))
    acc = np.zeros((k, 3))
    if controller == "acc":
        c = scenario.hdv.nominal_model().linear_coefficients(v_eq=v_eq)
        acc[:] = (c.alpha1 - scenario.av.ks, -(c.alpha2 + scenario.av.kv), c.alpha3)
    # "human": zero ACC gains and no lag; the vehicles drive by their HDV rows (role 0).
    return 1, np.zeros((k, 2 * n)), acc


def _perturbation_arrays(scenario):
    """Kernel perturbation inputs: vehicle index, start step, stop step, acceleration."""
    dt, perts = scenario.integrator.dt, scenario.perturbations
    start = np.array([round(q.start / dt) for q in perts], dtype=np.int64)
    return (np.array([q.vehicle - 1 for q in perts], dtype=np.int64), start,
            start + np.array([round(q.duration / dt) for q in perts], dtype=np.int64),
            np.array([q.accel for q in perts], dtype=float))


def _stages(progress):
    """``stage(name)`` reports the next stage on a tqdm bar (``None`` closes it)."""
    if not progress:
        return lambda name: None
    from tqdm import tqdm

    bar = tqdm(total=4, leave=False)

    def stage(name):
        if bar.desc:  # the previous stage is done
            bar.set_description(bar.desc.rstrip(": ") if name is None else name, refresh=False)
            bar.update()
        else:
            bar.set_description(name)
        if name is None:
            bar.close()

    return stage



@dataclass(frozen=True, eq=False)
class _Prepared:
    """Kernel arguments of a scenario plus what :func:`simulate` needs to build the Run."""

    args: tuple
    equilibrium: Equilibrium
    is_av: np.ndarray
    human: bool
    ctrl: int
    K: np.ndarray
    acc_gain: np.ndarray
    params: dict
    tau: np.ndarray
    logs: list
    log_u: np.ndarray
    eb_steps: np.ndarray
    events: np.ndarray
    out: np.ndarray
    n_log: int


def prepare_kernel(scenario, gains=None, stage=None):
    """Validate, draw, solve the equilibrium, design the controller and allocate the outputs.

    Returns the private ``_Prepared`` record whose ``args`` are the positional arguments of
    :func:`ringsim._kernel.simulate_kernel` (the benchmark feeds the same tuple to the NumPy
    baseline); :func:`simulate` is ``prepare_kernel`` + the kernel + the metrics.
    """
    if not isinstance(scenario, Scenario):
        raise ParameterError(f"scenario must be a Scenario, got {type(scenario).__name__}")
    stage = stage or _stages(False)
    stage("equilibrium")
    n, k, av, lim, it = scenario.n, scenario.k, scenario.av, scenario.limits, scenario.integrator
    population = draw_population(scenario)
    eq = solve_equilibrium(scenario, population)
    is_av = _av_mask(scenario)
    human = av.controller == "human"

    stage("controller")
    ctrl, K, acc_gain = _controller(scenario, gains, eq.v_eq)
    from .carfollow import hdv_model

    # AV rows of the kernel table hold the nominal driver: used by human-driven AVs, ignored
    # (role 1) otherwise.
    drive = {name: np.where(is_av, nominal, drawn) for (name, nominal), drawn in
             zip(scenario.hdv.params, population.hdv.values())}
    table = hdv_model(scenario.hdv.model, **drive).kernel_parameters(n)
    params = drive if human else {name: np.where(is_av, np.nan, x) for name, x in drive.items()}
    av_index = np.flatnonzero(is_av).astype(np.int64)
    tau = np.zeros(k) if human else population.tau[av_index].copy()
    # Human-driven AVs stay in av_index with role 0 (HDV law, zero ACC gains, no lag), so the
    # kernel still adds their accelerations to the u-term of the LQ cost.
    role = (is_av & (not human)).astype(np.int8)

    p = np.empty(n)
    p[0] = 0.0
    p[1:] = -np.cumsum(eq.s_eq[1:])
    v = np.full(n, eq.v_eq)
    a = np.zeros(n)
    dt, n_steps, log_every = it.dt, it.n_steps, it.log_every
    n_log = n_steps // log_every + 1
    logs = [np.full((n_log, n), np.nan) for _ in range(4)]
    log_u = np.full((n_log, k), np.nan)
    eb_steps = np.zeros(n, dtype=np.int64)
    events = np.zeros((_MAX_EVENTS, 3), dtype=np.int64)
    out = np.zeros(8)

    gs, gv, gu = av.gamma
    args = (p, v, a, float(eq.length), 0 if scenario.hdv.model == "ovm" else 1, table, role,
            av_index, ctrl, K, acc_gain, scenario.delay_steps, tau, eq.s_eq, float(eq.v_eq),
            lim.a_min, lim.a_max, lim.v_max, lim.emergency_braking, lim.saturate_commands,
            *_perturbation_arrays(scenario), dt, n_steps, 0 if it.scheme == "ballistic" else 1,
            log_every, it.stop_on_collision, gs, gv, gu, *logs, log_u, eb_steps, events, out)
    return _Prepared(args=args, equilibrium=eq, is_av=is_av, human=human, ctrl=ctrl, K=K,
                     acc_gain=acc_gain, params=params, tau=tau, logs=logs, log_u=log_u,
                     eb_steps=eb_steps, events=events, out=out, n_log=n_log)


def simulate(scenario, gains=None, progress=False):
    """Simulate a scenario with the nonlinear ring model.

    Parameters
    ----------
    scenario : Scenario
    gains : CooperativeDesign, Gains or ndarray (k, 2n), optional
        Gain to use instead of designing it (``"h2"``) or reading it (``"file"``); must match
        the formation.
    progress : bool
        Show the stages (equilibrium, controller, integration, metrics) on stderr.

    Returns
    -------
    Run
        A collision is recorded (``run.collided``, ``run.events``), not raised.

    Raises
    ------
    SimulationError
        The state became non-finite (names the step, time and vehicle id).
    """
    from ._kernel import STATUS_NONFINITE, simulate_kernel
    from .metrics import summarise

    stage = _stages(progress)
    prep = prepare_kernel(scenario, gains, stage)
    stage("integration")
    simulate_kernel(*prep.args)
    dt, out, human = scenario.integrator.dt, prep.out, prep.human
    if int(out[1]) == STATUS_NONFINITE:
        step = int(out[2])
        raise SimulationError(f"the state became non-finite at step {step} (t = "
                              f"{step * dt:.6g} s), vehicle {int(out[3]) + 1}")

    stage("metrics")
    time = np.arange(prep.n_log) * (scenario.integrator.log_every * dt)
    position, velocity, acceleration, spacing = prep.logs
    metrics = summarise(time, velocity, out, prep.eb_steps, scenario.settling_start,
                        scenario.metrics.settling_band)
    metrics["events"] = int(out[4])
    metrics["steps"] = int(out[5])
    stored = min(int(out[4]), _MAX_EVENTS)
    event_list = tuple(Event(step=int(s), time=float(s * dt), vehicle=int(i) + 1,
                             kind=EVENT_KINDS[int(kind)]) for s, i, kind in prep.events[:stored])
    if human:
        prep.log_u[:] = np.nan
    stage(None)
    return Run(scenario=scenario, time=time, position=position, velocity=velocity,
               acceleration=acceleration, spacing=spacing, command=prep.log_u,
               is_av=prep.is_av, hdv_params=prep.params,
               tau=np.full(scenario.k, np.nan) if human else prep.tau,
               K=prep.K if prep.ctrl == 0 else None,
               acc_gain=prep.acc_gain if scenario.av.controller == "acc" else None,
               equilibrium=prep.equilibrium, events=event_list,
               emergency_braking_steps=prep.eb_steps, metrics=metrics,
               seeds={"hdv": scenario.hdv.seed})
