"""Scenarios: one validated description of one nonlinear ring simulation (spec §7–§9).

A :class:`Scenario` is a frozen record of section dataclasses (``[ring]``, ``[hdv]``, ``[av]``,
``[limits]``, ``[[perturbation]]``, ``[integrator]``, ``[metrics]``; :mod:`ringsim.sim.sections`).  Constructing one only
validates: every field's type, unit and range (declared with :mod:`ringsim.config.fields`)
and the cheap cross-section rules (vehicle ids in range, times on the step grid, step counts
within :data:`~ringsim.config.fields.MAX_STEPS`, memory within :data:`MAX_ALLOCATION`).  What
is derived — the AV ids of a formation, the drawn drivers, the equilibrium — is computed on
first use and kept (``functools.cached_property``), and the drivers and equilibria are also
shared between scenarios that agree on their inputs (``Scenario.population`` and
``Scenario.equilibrium``), so a sweep over braking positions solves its equilibrium once.

:func:`scenario_from_dict` and :func:`scenario_to_dict` convert between a scenario and its
document (a parsed TOML file); reading and writing the files themselves:
:mod:`ringsim.sim.scenariofile`.  Defaults come from
:mod:`ringsim.presets`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from functools import cached_property, lru_cache

import numpy as np

from .. import validate
from ..config.fields import steps
from ..config.overrides import apply_overrides
from ..config.toml import check_depth
from ..errors import FormationError, ScenarioError
from .sections import (CONTROLLERS, FORMATIONS, SCHEMES, SECTION_CLASSES, AvConfig, HdvConfig,
                       IntegratorConfig, LimitsConfig, MetricsConfig, PerturbationConfig,
                       RingConfig, check_keys)

__all__ = ["Scenario", "scenario_from_dict", "scenario_to_dict", "SECTIONS", "TOP_KEYS",
           "RingConfig", "HdvConfig", "AvConfig", "LimitsConfig",
           "PerturbationConfig", "IntegratorConfig", "MetricsConfig", "CONTROLLERS",
           "FORMATIONS", "SCHEMES", "MAX_ALLOCATION", "SECTION_CLASSES", "check_keys"]

#: Largest memory [bytes] one run may preallocate for its logs, delay buffer and noise.
MAX_ALLOCATION = 4 * 2 ** 30


# -- derived quantities shared between scenarios ----------------------------------------------

@lru_cache(maxsize=128)
def _population(n, hdv, tau, tau_spread):
    from ..model.population import draw_population

    return draw_population(n, hdv.params, hdv.spread, tau, tau_spread, hdv.seed)


@lru_cache(maxsize=128)
def _equilibrium(n, hdv, tau, tau_spread, avs, spacing, v_eq, length, v_max):
    from ..model.carfollow import hdv_model
    from ..model.equilibrium import solve_equilibrium

    pop = _population(n, hdv, tau, tau_spread)
    is_av = np.zeros(n, dtype=bool)
    is_av[np.asarray(avs, dtype=int) - 1] = True
    drivers = hdv_model(hdv.model, **pop.hdv)
    return solve_equilibrium(drivers, hdv.nominal_model(), is_av, spacing, v_eq=v_eq,
                             length=length, v_limit=v_max)


# -- the scenario ----------------------------------------------------------------------------

@dataclass(frozen=True)
class Scenario:
    """A complete, validated simulation scenario (build with :func:`load_scenario`).

    Parameters
    ----------
    ring, hdv, av, limits, integrator, metrics : section dataclasses
    perturbations : tuple of PerturbationConfig
    description : str

    Notes
    -----
    Derived quantities (:attr:`avs`, :attr:`population`, :attr:`equilibrium`) are computed on
    first use and kept.  A ``ring.length`` that no equilibrium speed fits is reported when the
    equilibrium is first needed (:meth:`check` asks for it at once).
    """

    ring: RingConfig = field(default_factory=RingConfig)
    hdv: HdvConfig = field(default_factory=HdvConfig)
    av: AvConfig | None = None
    limits: LimitsConfig = field(default_factory=LimitsConfig)
    perturbations: tuple = ()
    integrator: IntegratorConfig = field(default_factory=IntegratorConfig)
    metrics: MetricsConfig = field(default_factory=MetricsConfig)
    description: str = ""

    def __post_init__(self):
        if self.av is None:
            raise ScenarioError("the scenario has no [av] section: give av.ids = [...] or "
                                "av.formation with av.count")
        if not isinstance(self.description, str):
            raise ScenarioError(f"description must be a string, got "
                                f"{validate.type_name(self.description)}")
        object.__setattr__(self, "perturbations", tuple(self.perturbations))
        n, it = self.ring.vehicles, self.integrator
        k = self._count()
        if k == 0 and self.av.controller in ("h2", "file"):
            raise ScenarioError(f"av.controller = {self.av.controller!r} needs at least one "
                                f"AV; use controller = \"human\" for an all-human ring")
        delay = steps("av.delay", self.av.delay, it.dt)
        last_log = (it.n_log - 1) * it.log_every * it.dt
        for j, pert in enumerate(self.perturbations, start=1):
            key = f"perturbation.{j}"
            if not 1 <= pert.vehicle <= n:
                raise ScenarioError(f"{key}.vehicle = {pert.vehicle} is out of range; vehicle "
                                    f"ids are 1..{n}")
            steps(f"{key}.start", pert.start, it.dt)
            steps(f"{key}.duration", pert.duration, it.dt)
            if pert.start >= it.horizon or pert.start > last_log + 1e-9:
                raise ScenarioError(f"{key}.start = {pert.start:.6g} s is not before "
                                    f"integrator.horizon = {it.horizon:.6g} s (last logged "
                                    f"time {last_log:.6g} s)")
        self._check_speeds()
        self._check_memory(k, delay)

    def _count(self):
        """Number of AVs; resolves (and so validates) explicit and built formations."""
        return len(self.avs)

    def _check_memory(self, k, delay):
        """Refuse a scenario whose preallocated logs or delay buffer would not fit in memory."""
        n, it = self.ring.vehicles, self.integrator
        log_bytes = 8 * it.n_log * (4 * n + k)  # position, velocity, acceleration, spacing, u
        delay_bytes = 8 * (delay + 1) * 2 * n
        total = log_bytes + delay_bytes
        if total > MAX_ALLOCATION:
            raise ScenarioError(
                f"the run would allocate {total / 2 ** 30:.3g} GiB (logs of {it.n_log:.3g} "
                f"rows × {n} vehicles, delay buffer of {delay + 1:.3g} states); the limit is "
                f"{MAX_ALLOCATION / 2 ** 30:g} GiB: raise integrator.log_interval, shorten "
                f"integrator.horizon or reduce ring.vehicles")

    def _check_speeds(self):
        lo, _ = self.hdv.bounds()
        free = lo[self.hdv.free_speed_key]
        if self.ring.v_eq is not None:
            v = self.ring.v_eq
            if not v < free:
                raise ScenarioError(f"ring.v_eq = {v:.6g} m/s must be below the slowest drawn "
                                    f"HDV free speed hdv.{self.hdv.free_speed_key} = "
                                    f"{free:.6g} m/s")
            if not v < self.limits.v_max:
                raise ScenarioError(f"ring.v_eq = {v:.6g} m/s must be below limits.v_max = "
                                    f"{self.limits.v_max:.6g} m/s")

    # -- derived, computed once ----------------------------------------------------------
    @property
    def n(self):
        """Number of vehicles."""
        return self.ring.vehicles

    @cached_property
    def avs(self):
        """AV ids (sorted tuple, 1-based)."""
        from ..model.formation import platoon, uniform, validate_ids

        n, av = self.ring.vehicles, self.av
        try:
            if av.ids is not None:
                return validate_ids(n, av.ids)
            if av.count > n:
                raise ScenarioError(f"av.count = {av.count} exceeds ring.vehicles = {n}")
            if av.start > n:
                raise ScenarioError(f"av.start = {av.start} is out of range; vehicle ids are "
                                    f"1..{n}")
            make = platoon if av.formation == "platoon" else uniform
            return make(n, av.count, av.start).avs
        except FormationError as exc:
            raise ScenarioError(f"av.ids: {exc}") from None

    @property
    def k(self):
        """Number of AVs."""
        return len(self.avs)

    @property
    def is_av(self):
        """Boolean ``(n,)``: True at the AVs' 0-based indices."""
        mask = np.zeros(self.n, dtype=bool)
        mask[np.asarray(self.avs, dtype=int) - 1] = True
        return mask

    @cached_property
    def population(self):
        """The drawn drivers and lags (:class:`~ringsim.model.Population`)."""
        return _population(self.n, self.hdv, self.av.tau, self.av.tau_spread)

    @cached_property
    def equilibrium(self):
        """The equilibrium the ring starts in (:class:`~ringsim.model.Equilibrium`)."""
        return _equilibrium(self.n, self.hdv, self.av.tau, self.av.tau_spread, self.avs,
                            self.av.spacing, self.ring.v_eq, self.ring.length,
                            self.limits.v_max)

    def check(self):
        """Validate what needs the physics too (the equilibrium of a given ring length)."""
        self.equilibrium
        return self

    @property
    def settling_start(self):
        """``t0`` of the settling time [s]: start of the first perturbation, else 0."""
        return min((p.start for p in self.perturbations), default=0.0)

    @property
    def delay_steps(self):
        """Communication delay [steps]."""
        return steps("av.delay", self.av.delay, self.integrator.dt)

    def perturbation_steps(self):
        """``(start, stop)`` step of every perturbation (``stop`` capped at the horizon)."""
        dt, n_steps = self.integrator.dt, self.integrator.n_steps
        out = []
        for j, q in enumerate(self.perturbations, start=1):
            start = steps(f"perturbation.{j}.start", q.start, dt)
            out.append((start, min(start + steps(f"perturbation.{j}.duration", q.duration, dt),
                                   n_steps + 1)))
        return out

    def with_overrides(self, overrides):
        """A new scenario with ``"key=value"`` overrides applied (validated like a file)."""
        return scenario_from_dict(apply_overrides(scenario_to_dict(self), overrides))


# -- documents <-> scenarios -----------------------------------------------------------------

SECTIONS = ("ring", "hdv", "av", "limits", "perturbation", "integrator", "metrics")
TOP_KEYS = ("description",) + SECTIONS
_TABLES = (("ring", RingConfig), ("limits", LimitsConfig), ("integrator", IntegratorConfig),
           ("metrics", MetricsConfig), ("av", AvConfig))


def _field_names(cls):
    return [f.name for f in fields(cls) if f.name != "key"]


def _table(key, value):
    if not isinstance(value, dict):
        raise ScenarioError(f"{key} must be a table, got {validate.type_name(value)} "
                            f"{validate.short(value)}")
    return value


def scenario_from_dict(d):
    """Validate a scenario document (as parsed from TOML) and build a :class:`Scenario`.

    Parameters
    ----------
    d : dict

    Returns
    -------
    Scenario
    """
    _table("scenario", d)
    check_depth(d, "")
    check_keys("", d, TOP_KEYS)
    kw = {}
    for name, cls in _TABLES:
        if name in d:
            table = _table(name, d[name])
            check_keys(name, table, _field_names(cls))
            kw[name] = cls(**table)
    if "hdv" in d:
        table = dict(_table("hdv", d["hdv"]))
        model = table.pop("model", "ovm")
        if not isinstance(model, str) or model not in ("ovm", "idm"):
            validate.choice("hdv.model", model, ("ovm", "idm"), ScenarioError)
        from ..presets import HDV_NOMINAL

        check_keys("hdv", table, ["model", "seed", "spread", *HDV_NOMINAL[model]])
        seed = table.pop("seed", 0)
        spread = table.pop("spread", None)
        if spread is not None:
            spread = tuple(_table("hdv.spread", spread).items())
        kw["hdv"] = HdvConfig(model=model, params=tuple(table.items()), spread=spread,
                              seed=seed)
    if "perturbation" in d:
        perts = d["perturbation"]
        if isinstance(perts, dict):
            perts = [perts]
        if not isinstance(perts, list):
            raise ScenarioError(f"perturbation must be an array of tables ([[perturbation]]), "
                                f"got {validate.type_name(perts)}")
        out = []
        for j, p in enumerate(perts, start=1):
            key = f"perturbation.{j}"
            _table(key, p)
            check_keys(key, p, _field_names(PerturbationConfig))
            out.append(PerturbationConfig(**p, key=key))
        kw["perturbations"] = tuple(out)
    if "description" in d:
        kw["description"] = d["description"]
    return Scenario(**kw)


def scenario_to_dict(s):
    """The resolved scenario as a TOML-ready dict (None values left out)."""
    def section(obj):
        return {f: getattr(obj, f) for f in _field_names(type(obj))
                if getattr(obj, f) is not None}

    hdv = {"model": s.hdv.model, **s.hdv.nominal, "seed": s.hdv.seed,
           "spread": s.hdv.half_widths}
    av = section(s.av)
    for key in ("ids", "gamma"):
        if key in av:
            av[key] = list(av[key])
    d = {"description": s.description, "ring": section(s.ring), "hdv": hdv, "av": av,
         "limits": section(s.limits), "integrator": section(s.integrator),
         "metrics": section(s.metrics)}
    if s.perturbations:
        d["perturbation"] = [section(p) for p in s.perturbations]
    return d

