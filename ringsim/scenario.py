"""Scenario files: one TOML document describing one nonlinear ring simulation (spec §7–§9).

A scenario is read strictly: an unknown key, a wrong type or impossible physics is a
:class:`~ringsim.errors.ScenarioError` that names the key in dotted form (``av.delay``,
``perturbation.2.start``) and, for unknown keys, lists the valid ones.  Every key has a default
except the formation (``av.ids`` or ``av.formation``); the defaults are the paper setting of
spec §9.  :func:`scenario_to_toml` writes every resolved key, so the text stored in a run file
reproduces the run.

Sections and keys (defaults; units in brackets; ``scenarios/paper_*.toml`` comment each key):

- ``description`` free text.
- ``[ring]`` ``vehicles`` 40; ``v_eq`` [m/s] 15 *or* ``length`` [m] (v* solved for); default
  length: the sum of the equilibrium spacings.
- ``[hdv]`` ``model`` "ovm" | "idm"; the model's nominal parameters (OVM ``alpha`` 0.6,
  ``beta`` 0.9, ``v_max`` 30, ``s_st`` 5, ``s_go`` 35; IDM ``a`` 1, ``b`` 1.5, ``v0`` 30,
  ``s0`` 2, ``T`` 1, ``delta`` 4); ``seed`` 0; ``[hdv.spread]`` uniform half-widths per
  parameter (OVM: ``alpha`` 0.1, ``beta`` 0.1, ``s_go`` 5; IDM: none).
- ``[av]`` (required) ``ids`` = [...] *or* ``formation`` "uniform" | "platoon" with ``count``
  and ``start`` (1); ``spacing`` [m] (nominal s*); ``tau`` 0.2, ``tau_spread`` 0.1 [s];
  ``delay`` 0.2 [s]; ``controller`` "h2" | "acc" | "human" | "file"; ``gamma`` [0.03, 0.15,
  0.1]; ``ks`` 0.1 [1/s^2], ``kv`` 1 [1/s]; ``gains_file`` (controller "file" only).
- ``[limits]`` ``a_min`` -5, ``a_max`` 2 [m/s^2]; ``v_max`` 30 [m/s]; ``emergency_braking``
  and ``saturate_commands`` true.
- ``[[perturbation]]`` (none by default) ``vehicle`` (required), ``start`` 30 [s],
  ``duration`` 1.5 [s], ``accel`` -5 [m/s^2].
- ``[integrator]`` ``dt`` 0.01, ``horizon`` 100, ``log_interval`` 0.1 [s]; ``scheme``
  "ballistic" | "euler"; ``stop_on_collision`` true.  Every time (horizon, log interval,
  delay, perturbation start and duration) must be a whole number of steps.
- ``[metrics]`` ``settling_band`` 0.75 [m/s].

Overrides (``"av.delay=0.1"``) are applied to the document before validation, so they are
checked exactly like the file.  The value is read as a TOML value (a bare word that is not
valid TOML is taken as a string); an empty value removes the key (back to its default).
``perturbation.N.key`` addresses the N-th perturbation (1-based; N = count + 1 appends one).
Setting ``av.ids`` drops ``av.formation/count/start`` from the file and vice versa; setting
``ring.length`` drops ``ring.v_eq`` and vice versa.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path

from .errors import FormationError, ParameterError, ScenarioError
from ._validate import (_Section, _convert, _flag, _int, _integer, _num, _number, _steps,
                        _type_name, _word)
from .overrides import apply_overrides, read_text, toml_value

__all__ = ["Scenario", "RingConfig", "HdvConfig", "AvConfig", "LimitsConfig",
           "PerturbationConfig", "IntegratorConfig", "MetricsConfig", "load_scenario",
           "scenario_from_dict", "scenario_to_toml", "apply_overrides", "PARAM_UNITS"]

# Nominal parameters and default spreads per model (spec §2, §9).  Field order is the draw
# order of the heterogeneity.
_MODEL_DEFAULTS = {
    "ovm": {"alpha": 0.6, "beta": 0.9, "v_max": 30.0, "s_st": 5.0, "s_go": 35.0},
    "idm": {"a": 1.0, "b": 1.5, "v0": 30.0, "s0": 2.0, "T": 1.0, "delta": 4.0},
}
_SPREAD_DEFAULTS = {"ovm": {"alpha": 0.1, "beta": 0.1, "s_go": 5.0}, "idm": {}}
#: Units of the HDV model parameters.
PARAM_UNITS = {"alpha": "1/s", "beta": "1/s", "v_max": "m/s", "s_st": "m", "s_go": "m",
                "a": "m/s^2", "b": "m/s^2", "v0": "m/s", "s0": "m", "T": "s", "delta": "1"}
_CONTROLLERS = ("h2", "acc", "human", "file")
#: Largest memory [bytes] one run may preallocate for its logs and delay buffer.
MAX_ALLOCATION = 4 * 2 ** 30
_FORMATIONS = ("uniform", "platoon")
_SCHEMES = ("ballistic", "euler")


# -- sections -------------------------------------------------------------------------------

@dataclass(frozen=True)
class RingConfig(_Section):
    """``[ring]``: size and equilibrium.

    Parameters
    ----------
    vehicles : int
        Number of vehicles n (>= 2).
    length : float or None
        Ring length L [m]; None: the sum of the equilibrium spacings at ``v_eq``.
    v_eq : float or None
        Equilibrium speed v* [m/s]; 15 when ``length`` is not given, None when it is (v* is
        then solved for).
    """

    vehicles: int = _int(40, minimum=2)
    length: float | None = _num(None, "m", "positive")
    v_eq: float | None = _num(None, "m/s", "positive")
    _name = "ring"

    def _check(self):
        if self.length is not None and self.v_eq is not None:
            raise ScenarioError("give ring.length or ring.v_eq, not both (with a length the "
                                "equilibrium speed is solved for)")
        if self.length is None and self.v_eq is None:
            object.__setattr__(self, "v_eq", 15.0)


@dataclass(frozen=True)
class HdvConfig:
    """``[hdv]``: the human drivers.

    Parameters
    ----------
    model : {"ovm", "idm"}
    params : tuple of (str, float)
        Nominal parameters in the model's field order (missing ones take the spec defaults);
        units as in :mod:`ringsim.carfollow`.
    spread : tuple of (str, float) or None
        Uniform half-width per parameter (same order and units); None: the model default.
    seed : int
        Seed of :func:`numpy.random.default_rng` for every draw of the scenario.
    """

    model: str = "ovm"
    params: tuple = ()
    spread: tuple | None = None
    seed: int = 0

    def __post_init__(self):
        model = _convert("hdv.model", self.model,
                         {"kind": "choice", "choices": tuple(_MODEL_DEFAULTS)})
        defaults = _MODEL_DEFAULTS[model]
        given = dict(self.params)
        spread = dict(_SPREAD_DEFAULTS[model] if self.spread is None else self.spread)
        _check_keys("hdv", given, list(defaults))
        _check_keys("hdv.spread", spread, list(defaults))
        params = tuple((k, _number(f"hdv.{k}", given.get(k, d), PARAM_UNITS[k], "positive"))
                       for k, d in defaults.items())
        spread = tuple((k, _number(f"hdv.spread.{k}", spread.get(k, 0.0), PARAM_UNITS[k],
                                   "nonneg")) for k in defaults)
        object.__setattr__(self, "model", model)
        object.__setattr__(self, "params", params)
        object.__setattr__(self, "spread", spread)
        seed = _integer("hdv.seed", self.seed, 0)
        if seed >= 2 ** 63:  # stored as int64 in result files
            raise ScenarioError(f"hdv.seed must be in [0, 2**63 - 1], got {seed}")
        object.__setattr__(self, "seed", seed)
        for (k, p), (_, h) in zip(params, spread):
            if not p - h > 0:
                raise ScenarioError(f"hdv.spread.{k} = {h:g} reaches hdv.{k} = {p:g}: the "
                                    f"drawn {k} must stay > 0")
        try:
            self.nominal_model()
        except ParameterError as exc:
            raise ScenarioError(f"hdv: {exc}") from None
        lo, hi = self.bounds()
        if model == "ovm" and not lo["s_go"] > hi["s_st"]:
            raise ScenarioError(f"hdv.spread: drawn s_go (down to {lo['s_go']:g} m) must stay "
                                f"above drawn s_st (up to {hi['s_st']:g} m)")

    @property
    def nominal(self):
        """Nominal parameters as a dict."""
        return dict(self.params)

    @property
    def half_widths(self):
        """Spread half-widths as a dict."""
        return dict(self.spread)

    def bounds(self):
        """``(lowest, highest)`` drawn value per parameter (dicts)."""
        p, h = self.nominal, self.half_widths
        return {k: p[k] - h[k] for k in p}, {k: p[k] + h[k] for k in p}

    def nominal_model(self):
        """The nominal :class:`~ringsim.carfollow.OVM` or :class:`~ringsim.carfollow.IDM`."""
        from .carfollow import hdv_model

        return hdv_model(self.model, **self.nominal)

    @property
    def free_speed_key(self):
        """Name of the model's free-speed parameter (``v_max`` or ``v0``)."""
        return "v_max" if self.model == "ovm" else "v0"


@dataclass(frozen=True)
class AvConfig(_Section):
    """``[av]``: which vehicles are AVs and how they drive.

    Parameters
    ----------
    ids : tuple of int or None
        AV ids (1-based); exclusive with ``formation``.  ``()`` is an all-human ring.
    formation : {"uniform", "platoon"} or None
    count : int or None
        Number of AVs of ``formation``.
    start : int or None
        Id of the first AV of ``formation`` (default 1).
    spacing : float or None
        AV equilibrium spacing [m]; None: the nominal HDV spacing s* at v*.
    tau, tau_spread : float
        Actuator lag and the half-width of its uniform spread [s].
    delay : float
        Communication delay of the cooperative controllers [s].
    controller : {"h2", "acc", "human", "file"}
    gamma : tuple of float
        ``(γs, γv, γu)`` of the H2 design and of the LQ cost (spec §5).
    ks, kv : float
        ACC gains [1/s^2], [1/s] (spec §4).
    gains_file : str or None
        Gains file of ``controller = "file"``.
    """

    ids: tuple | None = None
    formation: str | None = _word(None, _FORMATIONS)
    count: int | None = _int(None, minimum=1)
    start: int | None = _int(None, minimum=1)
    spacing: float | None = _num(None, "m", "positive")
    tau: float = _num(0.2, "s", "nonneg")
    tau_spread: float = _num(0.1, "s", "nonneg")
    delay: float = _num(0.2, "s", "nonneg")
    controller: str = _word("h2", _CONTROLLERS)
    gamma: tuple = (0.03, 0.15, 0.1)
    ks: float = _num(0.1, "1/s^2")
    kv: float = _num(1.0, "1/s")
    gains_file: str | None = None
    _name = "av"

    def _check(self):
        if self.ids is not None:
            if self.formation is not None or self.count is not None or self.start is not None:
                raise ScenarioError("give av.ids or av.formation (with av.count, av.start), "
                                    "not both")
            if not isinstance(self.ids, (list, tuple)):
                raise ScenarioError(f"av.ids must be an array of integer vehicle ids, got "
                                    f"{_type_name(self.ids)} {self.ids!r}")
            object.__setattr__(self, "ids", tuple(_integer(f"av.ids[{j}]", i)
                                                  for j, i in enumerate(self.ids)))
        elif self.formation is not None:
            if self.count is None:
                raise ScenarioError("av.formation needs av.count (the number of AVs)")
            if self.start is None:
                object.__setattr__(self, "start", 1)
        elif self.count is not None or self.start is not None:
            raise ScenarioError("av.count and av.start need av.formation")
        else:
            raise ScenarioError("the scenario has no formation: give av.ids = [...] or "
                                "av.formation = \"uniform\"|\"platoon\" with av.count")
        if self.tau_spread > self.tau:
            raise ScenarioError(f"av.tau_spread = {self.tau_spread:g} s exceeds av.tau = "
                                f"{self.tau:g} s: drawn lags would be negative")
        if not isinstance(self.gamma, (list, tuple)) or len(self.gamma) != 3:
            raise ScenarioError(f"av.gamma must be an array [gamma_s, gamma_v, gamma_u], got "
                                f"{self.gamma!r}")
        object.__setattr__(self, "gamma", tuple(
            _number(f"av.gamma[{j}]", g, u, "positive")
            for j, (g, u) in enumerate(zip(self.gamma, ("1/m^2", "s^2/m^2", "s^4/m^2")))))
        if self.controller == "file":
            if not isinstance(self.gains_file, str) or not self.gains_file:
                raise ScenarioError("av.controller = \"file\" needs av.gains_file, the path "
                                    "of a file written by ringsim design -o")
        elif self.gains_file is not None:
            raise ScenarioError(f"av.gains_file is only read by av.controller = \"file\" "
                                f"(controller is {self.controller!r}); remove it")
        if self.controller == "human" and self.spacing is not None:
            raise ScenarioError("av.spacing cannot be set with av.controller = \"human\": "
                                "human-driven AVs keep the nominal HDV spacing")


@dataclass(frozen=True)
class LimitsConfig(_Section):
    """``[limits]``: saturations and emergency braking (spec §7).

    Parameters
    ----------
    a_min, a_max : float
        Acceleration limits [m/s^2], ``a_min < 0 < a_max``.
    v_max : float
        Speed limit [m/s].
    emergency_braking : bool
    saturate_commands : bool
        Clip AV commands to ``[a_min, a_max]``.
    """

    a_min: float = _num(-5.0, "m/s^2", "negative")
    a_max: float = _num(2.0, "m/s^2", "positive")
    v_max: float = _num(30.0, "m/s", "positive")
    emergency_braking: bool = _flag(True)
    saturate_commands: bool = _flag(True)
    _name = "limits"


@dataclass(frozen=True)
class PerturbationConfig(_Section):
    """One ``[[perturbation]]``: a vehicle's acceleration forced over a time window.

    Parameters
    ----------
    vehicle : int
        Vehicle id (1-based).
    start : float
        Start time [s], >= 0.
    duration : float
        Length of the window [s], > 0.
    accel : float
        Forced acceleration [m/s^2] (overrides every other rule, spec §7).
    key : str
        Dotted name used in error messages (``perturbation.2``).
    """

    vehicle: int = _int(None)
    start: float = _num(30.0, "s", "nonneg")
    duration: float = _num(1.5, "s", "positive")
    accel: float = _num(-5.0, "m/s^2")
    key: str = field(default="perturbation", compare=False, repr=False)

    @property
    def _key(self):
        return self.key

    def _check(self):
        if self.vehicle is None:
            raise ScenarioError(f"{self.key}.vehicle is missing (the id of the perturbed "
                                f"vehicle)")


@dataclass(frozen=True)
class IntegratorConfig(_Section):
    """``[integrator]``: fixed-step integration (spec §7).

    Parameters
    ----------
    dt : float
        Step [s].
    horizon : float
        Simulated time [s], a whole number of steps.
    scheme : {"ballistic", "euler"}
    log_interval : float
        Time between logged states [s], a whole number of steps.
    stop_on_collision : bool
    """

    dt: float = _num(0.01, "s", "positive")
    horizon: float = _num(100.0, "s", "positive")
    scheme: str = _word("ballistic", _SCHEMES)
    log_interval: float = _num(0.1, "s", "positive")
    stop_on_collision: bool = _flag(True)
    _name = "integrator"

    def _check(self):
        _steps("integrator.horizon", self.horizon, self.dt)
        _steps("integrator.log_interval", self.log_interval, self.dt)
        if self.log_interval > self.horizon:
            raise ScenarioError(f"integrator.log_interval = {self.log_interval:g} s exceeds "
                                f"integrator.horizon = {self.horizon:g} s")

    @property
    def n_steps(self):
        """Number of integration steps."""
        return round(self.horizon / self.dt)

    @property
    def log_every(self):
        """Steps between logged states."""
        return round(self.log_interval / self.dt)


@dataclass(frozen=True)
class MetricsConfig(_Section):
    """``[metrics]``.

    Parameters
    ----------
    settling_band : float
        Speed band θ of the settling time [m/s] (spec §8).
    """

    settling_band: float = _num(0.75, "m/s", "positive")
    _name = "metrics"


@dataclass(frozen=True)
class Scenario:
    """A complete, validated simulation scenario (build with :func:`load_scenario`).

    Parameters
    ----------
    ring, hdv, av, limits, integrator, metrics : section dataclasses
    perturbations : tuple of PerturbationConfig
    description : str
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
                                f"{_type_name(self.description)}")
        object.__setattr__(self, "perturbations", tuple(self.perturbations))
        n, dt = self.ring.vehicles, self.integrator.dt
        avs = self._resolve_avs()
        object.__setattr__(self, "_avs", avs)
        if not avs and self.av.controller in ("h2", "file"):
            raise ScenarioError(f"av.controller = {self.av.controller!r} needs at least one "
                                f"AV; use controller = \"human\" for an all-human ring")
        _steps("av.delay", self.av.delay, dt)
        for j, pert in enumerate(self.perturbations, start=1):
            key = f"perturbation.{j}"
            if not 1 <= pert.vehicle <= n:
                raise ScenarioError(f"{key}.vehicle = {pert.vehicle} is out of range; vehicle "
                                    f"ids are 1..{n}")
            _steps(f"{key}.start", pert.start, dt)
            _steps(f"{key}.duration", pert.duration, dt)
            it = self.integrator
            last_log = it.n_steps // it.log_every * it.log_interval
            if pert.start >= it.horizon or pert.start > last_log + 1e-9:
                raise ScenarioError(f"{key}.start = {pert.start:g} s is not before "
                                    f"integrator.horizon = {it.horizon:g} s (last logged "
                                    f"time {last_log:g} s)")
        self._check_speeds()
        self._check_memory(len(avs))
        if self.ring.length is not None:
            from .simulation import draw_population, solve_equilibrium

            solve_equilibrium(self, draw_population(self))

    def _check_memory(self, k):
        """Refuse a scenario whose preallocated logs or delay buffer would not fit in memory."""
        n, it = self.ring.vehicles, self.integrator
        n_log = it.n_steps // it.log_every + 1
        log_bytes = 8 * n_log * (4 * n + k)  # position, velocity, acceleration, spacing, command
        delay_bytes = 8 * (self.delay_steps + 1) * 2 * n
        if log_bytes + delay_bytes > MAX_ALLOCATION:
            raise ScenarioError(
                f"the run would allocate {(log_bytes + delay_bytes) / 2 ** 30:.1f} GiB "
                f"(logs of {n_log} rows × {n} vehicles, delay buffer of {self.delay_steps + 1} "
                f"states); the limit is {MAX_ALLOCATION / 2 ** 30:g} GiB: raise "
                f"integrator.log_interval, shorten integrator.horizon or reduce ring.vehicles")

    def _check_speeds(self):
        lo, _ = self.hdv.bounds()
        free = lo[self.hdv.free_speed_key]
        if self.ring.v_eq is not None:
            v = self.ring.v_eq
            if not v < free:
                raise ScenarioError(f"ring.v_eq = {v:g} m/s must be below the slowest drawn "
                                    f"HDV free speed hdv.{self.hdv.free_speed_key} = {free:g} "
                                    f"m/s")
            if not v < self.limits.v_max:
                raise ScenarioError(f"ring.v_eq = {v:g} m/s must be below limits.v_max = "
                                    f"{self.limits.v_max:g} m/s")

    @property
    def n(self):
        """Number of vehicles."""
        return self.ring.vehicles

    @property
    def avs(self):
        """AV ids (sorted tuple, 1-based)."""
        return self._avs

    def _resolve_avs(self):
        from .formation import platoon, uniform, validate_ids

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
    def settling_start(self):
        """``t0`` of the settling time [s]: start of the first perturbation, else 0."""
        return min((p.start for p in self.perturbations), default=0.0)

    @property
    def delay_steps(self):
        """Communication delay [steps]."""
        return round(self.av.delay / self.integrator.dt)

    def with_overrides(self, overrides):
        """A new scenario with ``"key=value"`` overrides applied (see module docstring)."""
        return scenario_from_dict(apply_overrides(_to_dict(self), overrides))


# -- dict <-> dataclasses --------------------------------------------------------------------

_SECTIONS = ("ring", "hdv", "av", "limits", "perturbation", "integrator", "metrics")
_TOP_KEYS = ("description",) + _SECTIONS


def _field_names(cls):
    return [f.name for f in fields(cls) if f.name != "key"]


def _table(key, value):
    if not isinstance(value, dict):
        raise ScenarioError(f"{key} must be a table, got {_type_name(value)} {value!r}")
    return value


def _check_keys(key, table, valid):
    unknown = [k for k in table if k not in valid]
    if unknown:
        prefix = f"{key}." if key else ""
        where = f"[{key}]" if key else "the top level"
        raise ScenarioError(f"unknown key {prefix}{unknown[0]}; valid keys in {where}: "
                            f"{', '.join(valid)}")


def scenario_from_dict(d):
    """Validate a scenario document (as parsed from TOML) and build a :class:`Scenario`."""
    _table("scenario", d)
    _check_keys("", d, _TOP_KEYS)
    kw = {}
    for name, cls in (("ring", RingConfig), ("limits", LimitsConfig),
                      ("integrator", IntegratorConfig), ("metrics", MetricsConfig),
                      ("av", AvConfig)):
        if name in d:
            table = _table(name, d[name])
            _check_keys(name, table, _field_names(cls))
            kw[name] = cls(**table)
    if "hdv" in d:
        table = dict(_table("hdv", d["hdv"]))
        model = _convert("hdv.model", table.pop("model", "ovm"),
                         {"kind": "choice", "choices": tuple(_MODEL_DEFAULTS)})
        _check_keys("hdv", table, ["model", "seed", "spread", *_MODEL_DEFAULTS[model]])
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
                                f"got {_type_name(perts)}")
        out = []
        for j, p in enumerate(perts, start=1):
            key = f"perturbation.{j}"
            _table(key, p)
            _check_keys(key, p, _field_names(PerturbationConfig))
            out.append(PerturbationConfig(**p, key=key))
        kw["perturbations"] = tuple(out)
    if "description" in d:
        kw["description"] = d["description"]
    return Scenario(**kw)


def _to_dict(s):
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


def scenario_to_toml(s):
    """Full TOML text of a scenario: every resolved key, reads back to an equal scenario."""
    d = _to_dict(s)
    lines = [f"description = {toml_value(d.pop('description'))}"]
    perts = d.pop("perturbation", [])
    for name, table in d.items():
        sub = {k: v for k, v in table.items() if isinstance(v, dict)}
        lines += ["", f"[{name}]"]
        lines += [f"{k} = {toml_value(v)}" for k, v in table.items() if k not in sub]
        for sname, stable in sub.items():
            lines += ["", f"[{name}.{sname}]"]
            lines += [f"{k} = {toml_value(v)}" for k, v in stable.items()]
    for p in perts:
        lines += ["", "[[perturbation]]"] + [f"{k} = {toml_value(v)}" for k, v in p.items()]
    return "\n".join(lines) + "\n"


def load_scenario(path, overrides=()):
    """Read and validate a scenario file, applying ``"key=value"`` overrides.

    A relative ``av.gains_file`` is taken relative to the scenario file's folder.

    Returns
    -------
    Scenario
    """
    path = Path(path)
    text = read_text(path, "scenario file")
    try:
        d = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path} is not valid TOML: {exc}") from None
    d = apply_overrides(d, overrides)
    gains = d.get("av", {}).get("gains_file") if isinstance(d.get("av"), dict) else None
    if isinstance(gains, str) and gains and not Path(gains).is_absolute():
        d["av"]["gains_file"] = str((path.parent / gains).resolve())
    return scenario_from_dict(d)
