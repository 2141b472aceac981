"""The sections of a scenario file, one frozen dataclass each (spec §7–§9).

Every field is declared with its kind, unit, range and a short description
(:mod:`ringsim.config.fields`), so it is validated on construction and documented by the same
declaration (the user guide's key tables are generated from it).  Defaults come from
:mod:`ringsim.presets`.  The cross-section rules are checked by
:class:`~ringsim.sim.scenario.Scenario`.  The sections that move the ring away from its
equilibrium (perturbations, noise, the initial deviations) live in
:mod:`ringsim.sim.disturbances`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

from .. import presets, validate
from ..config.fields import Section, convert, flag, integer, num, steps, word
from ..design.search import SEARCH_METHODS
from ..errors import ParameterError, ScenarioError
from .disturbances import NOISE_GROUPS, InitialConfig, NoiseConfig, PerturbationConfig

__all__ = ["RingConfig", "HdvConfig", "AvConfig", "LimitsConfig", "PerturbationConfig",
           "IntegratorConfig", "MetricsConfig", "NoiseConfig", "InitialConfig",
           "SECTION_CLASSES", "CONTROLLERS", "FORMATIONS", "SEARCHED", "SCHEMES",
           "NOISE_GROUPS", "check_keys"]

CONTROLLERS = ("h2", "acc", "human", "file")
#: Formations by kind: built ones, the ones the design half's search finds, a seeded draw.
FORMATIONS = ("uniform", "platoon", "optimal", "worst", "random")
SEARCHED = ("optimal", "worst")

SCHEMES = ("ballistic", "semi-implicit", "euler")
_AV, _LIM, _INT = presets.AV_DEFAULTS, presets.LIMITS, presets.INTEGRATOR


@dataclass(frozen=True)
class RingConfig(Section):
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

    vehicles: int = integer(presets.RING_VEHICLES, minimum=2, doc="number of vehicles n")
    length: float | None = num(None, "m", "positive", doc="ring length L (v* is solved for)")
    v_eq: float | None = num(None, "m/s", "positive", doc="equilibrium speed v* (default 15)")
    _name = "ring"

    def _check(self):
        if self.length is not None and self.v_eq is not None:
            raise ScenarioError("give ring.length or ring.v_eq, not both (with a length the "
                                "equilibrium speed is solved for)")
        if self.length is None and self.v_eq is None:
            object.__setattr__(self, "v_eq", presets.V_EQ)


@dataclass(frozen=True)
class HdvConfig:
    """``[hdv]``: the human drivers.

    Parameters
    ----------
    model : {"ovm", "idm"}
        Car-following law of the human drivers: the optimal velocity model or the intelligent
        driver model (spec §2).
    params : tuple of (str, float)
        Nominal parameters in the model's field order (missing ones take the defaults of
        :data:`ringsim.presets.HDV_NOMINAL`); units as in :data:`ringsim.presets.HDV_UNITS`.
    spread : tuple of (str, float) or None
        Uniform half-width per parameter (same order and units); None: the model default.
    seed : int
        Seed of :func:`numpy.random.default_rng` for the drawn drivers and lags.
    length : float
        Vehicle length [m] (0: point masses); the spacing a driver sees is the gap to its
        leader's rear bumper.
    """

    model: str = "ovm"
    params: tuple = ()
    spread: tuple | None = None
    seed: int = 0
    length: float = 0.0

    def __post_init__(self):
        model = convert("hdv.model", self.model,
                        {"kind": "choice", "choices": tuple(presets.HDV_NOMINAL)})
        defaults = presets.HDV_NOMINAL[model]
        given = dict(self.params)
        spread = dict(presets.HDV_SPREAD[model] if self.spread is None else self.spread)
        check_keys("hdv", given, list(defaults))
        check_keys("hdv.spread", spread, list(defaults))
        units = presets.HDV_UNITS
        rng = validate.PHYSICAL_RANGE
        params = tuple((k, validate.number(f"hdv.{k}", given.get(k, d), units[k], "positive",
                                           ScenarioError, rng)) for k, d in defaults.items())
        spread = tuple((k, validate.number(f"hdv.spread.{k}", spread.get(k, 0.0), units[k],
                                           "nonneg", ScenarioError, rng)) for k in defaults)
        object.__setattr__(self, "model", model)
        object.__setattr__(self, "params", params)
        object.__setattr__(self, "spread", spread)
        seed = validate.integer("hdv.seed", self.seed, 0, 2 ** 63 - 1, ScenarioError)
        object.__setattr__(self, "seed", seed)
        object.__setattr__(self, "length", _length("hdv.length", self.length))
        for (k, p), (_, h) in zip(params, spread):
            if not p - h > 0:
                raise ScenarioError(f"hdv.spread.{k} = {h:.6g} reaches hdv.{k} = {p:.6g}: the "
                                    f"drawn {k} must stay > 0")
        try:
            self.nominal_model()
        except ParameterError as exc:
            raise ScenarioError(f"hdv: {exc}") from None
        lo, hi = self.bounds()
        if model == "ovm" and not lo["s_go"] > hi["s_st"]:
            raise ScenarioError(f"hdv.spread: drawn s_go (down to {lo['s_go']:.6g} m) must "
                                f"stay above drawn s_st (up to {hi['s_st']:.6g} m)")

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
        """The nominal :class:`~ringsim.model.OVM` or :class:`~ringsim.model.IDM`."""
        return _nominal_model(self.model, self.params)

    @property
    def free_speed_key(self):
        """Name of the model's free-speed parameter (``v_max`` or ``v0``)."""
        return "v_max" if self.model == "ovm" else "v0"


def _length(key, value):
    length = validate.number(key, value, "m", "nonneg", ScenarioError,
                             validate.PHYSICAL_RANGE)
    if length > 1e3:
        raise ScenarioError(f"{key} = {validate.short(length)} m is not a vehicle length "
                            f"(at most 1000 m)")
    return length


@lru_cache(maxsize=64)
def _nominal_model(model, params):
    from ..model.carfollow import hdv_model

    return hdv_model(model, **dict(params))


@dataclass(frozen=True)
class AvConfig(Section):
    """``[av]``: which vehicles are AVs and how they drive.

    Parameters
    ----------
    ids : tuple of int or None
        AV ids (1-based); exclusive with ``formation``.  ``()`` is an all-human ring.
    formation : {"uniform", "platoon", "optimal", "worst", "random"} or None
        ``"optimal"``/``"worst"``: the best/worst formation of ``count`` AVs by the H2 design
        (J2 with ``gamma`` on the nominal linearisation, spec §6); ``"random"``: a seeded
        draw of ``count`` distinct ids.
    count : int or None
        Number of AVs of ``formation``.
    start : int or None
        Id of the first AV of ``"uniform"`` and ``"platoon"`` (default 1).
    formation_search : {"auto", "exhaustive", "greedy"}
        Search of ``"optimal"``/``"worst"``: exhaustive over rotation classes, greedy followed
        by pairwise-swap local search, or exhaustive while feasible.
    formation_seed : int
        Seed of the ``"random"`` formation.
    length : float
        AV length [m] (0: point masses).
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
    formation: str | None = word(None, FORMATIONS, doc="formation kind (with count, start)")
    count: int | None = integer(None, minimum=1, doc="number of AVs of the formation")
    start: int | None = integer(None, minimum=1, doc="id of the first AV (default 1)")
    spacing: float | None = num(None, "m", "positive", doc="AV equilibrium spacing "
                                "(default: the nominal HDV s*)")
    tau: float = num(_AV["tau"], "s", "nonneg", doc="nominal actuator lag")
    tau_spread: float = num(_AV["tau_spread"], "s", "nonneg", doc="half-width of the lags")
    delay: float = num(_AV["delay"], "s", "nonneg", doc="communication delay (h2, file)")
    controller: str = word(_AV["controller"], CONTROLLERS, doc="AV controller")
    gamma: tuple = _AV["gamma"]
    ks: float = num(_AV["ks"], "1/s^2", doc="ACC spacing gain")
    kv: float = num(_AV["kv"], "1/s", doc="ACC speed gain")
    gains_file: str | None = None
    formation_search: str = word("auto", SEARCH_METHODS, doc="search of the optimal/worst "
                                 "formation")
    formation_seed: int = integer(0, minimum=0, doc="seed of the random formation")
    length: float = num(0.0, "m", "nonneg", doc="AV length (0: point masses)")
    _name = "av"

    def _check(self):
        if self.ids is not None:
            if self.formation is not None or self.count is not None or self.start is not None:
                raise ScenarioError("give av.ids or av.formation (with av.count, av.start), "
                                    "not both")
            if not isinstance(self.ids, (list, tuple)):
                raise ScenarioError(f"av.ids must be an array of integer vehicle ids, got "
                                    f"{validate.type_name(self.ids)} {validate.short(self.ids)}")
            object.__setattr__(self, "ids", tuple(
                validate.integer(f"av.ids[{j}]", i, error=ScenarioError)
                for j, i in enumerate(self.ids)))
        elif self.formation is not None:
            if self.count is None:
                raise ScenarioError("av.formation needs av.count (the number of AVs)")
            if self.formation in ("uniform", "platoon"):
                if self.start is None:
                    object.__setattr__(self, "start", 1)
            elif self.start is not None:
                raise ScenarioError(f"av.start places a uniform or platoon formation; the "
                                    f"{self.formation} formation places its own AVs")
        elif self.count is not None or self.start is not None:
            raise ScenarioError("av.count and av.start need av.formation")
        else:
            raise ScenarioError("the scenario has no formation: give av.ids = [...] or "
                                "av.formation = \"uniform\"|\"platoon\" with av.count")
        if self.tau_spread > self.tau:
            raise ScenarioError(f"av.tau_spread = {self.tau_spread:.6g} s exceeds av.tau = "
                                f"{self.tau:.6g} s: drawn lags would be negative")
        if not isinstance(self.gamma, (list, tuple)) or len(self.gamma) != 3:
            raise ScenarioError(f"av.gamma must be an array [gamma_s, gamma_v, gamma_u], got "
                                f"{validate.short(self.gamma)}")
        object.__setattr__(self, "gamma", tuple(
            validate.number(f"av.gamma[{j}]", g, u, "positive", ScenarioError,
                            validate.PHYSICAL_RANGE)
            for j, (g, u) in enumerate(zip(self.gamma, ("1/m^2", "s^2/m^2", "s^4/m^2")))))
        if self.controller == "file":
            if not isinstance(self.gains_file, str) or not self.gains_file:
                raise ScenarioError("av.controller = \"file\" needs av.gains_file, the path "
                                    "of a file written by ringsim design -o")
            if "\x00" in self.gains_file:
                raise ScenarioError("av.gains_file contains a NUL character")
        elif self.gains_file is not None:
            raise ScenarioError(f"av.gains_file is only read by av.controller = \"file\" "
                                f"(controller is {self.controller!r}); remove it")
        if self.formation_seed >= 2 ** 63:
            raise ScenarioError(f"av.formation_seed must be in [0, {2 ** 63 - 1}], got "
                                f"{validate.short(self.formation_seed)}")
        object.__setattr__(self, "length", _length("av.length", self.length))
        if self.controller == "human" and self.spacing is not None:
            raise ScenarioError("av.spacing cannot be set with av.controller = \"human\": "
                                "human-driven AVs keep the nominal HDV spacing")


@dataclass(frozen=True)
class LimitsConfig(Section):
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

    a_min: float = num(_LIM["a_min"], "m/s^2", "negative", doc="strongest deceleration")
    a_max: float = num(_LIM["a_max"], "m/s^2", "positive", doc="strongest acceleration")
    v_max: float = num(_LIM["v_max"], "m/s", "positive", doc="speed limit")
    emergency_braking: bool = flag(_LIM["emergency_braking"], doc="brake at a_min when "
                                   "(v_i² − v_(i−1)²)/(2 s_i) ≥ |a_min|")
    saturate_commands: bool = flag(_LIM["saturate_commands"], doc="clip AV commands to "
                                   "[a_min, a_max]")
    _name = "limits"


@dataclass(frozen=True)
class IntegratorConfig(Section):
    """``[integrator]``: fixed-step integration (spec §7).

    Parameters
    ----------
    dt : float
        Step [s].
    horizon : float
        Simulated time [s], a whole number of steps.
    scheme : {"ballistic", "semi-implicit", "euler"}
        Position update: trapezoidal ``p += (v_k + v_(k+1)) dt / 2`` (SUMO's ballistic),
        ``p += v_(k+1) dt`` (SUMO's default Euler) or explicit ``p += v_k dt``.
    log_interval : float
        Time between logged states [s], a whole number of steps.
    stop_on_collision : bool
        End the run at the first collision; otherwise a collided vehicle is held at zero
        spacing behind its leader (at most at its leader's speed) and the run goes on.
    """

    dt: float = num(_INT["dt"], "s", "positive", doc="time step")
    horizon: float = num(_INT["horizon"], "s", "positive", doc="simulated time")
    scheme: str = word(_INT["scheme"], SCHEMES, doc="integration scheme")
    log_interval: float = num(_INT["log_interval"], "s", "positive", doc="time between "
                              "logged states")
    stop_on_collision: bool = flag(_INT["stop_on_collision"], doc="end the run at the first "
                                   "collision")
    _name = "integrator"

    def _check(self):
        n_steps = steps("integrator.horizon", self.horizon, self.dt)
        log_every = steps("integrator.log_interval", self.log_interval, self.dt)
        if n_steps < 1:
            raise ScenarioError(f"integrator.horizon = {self.horizon:.6g} s is shorter than "
                                f"one step of integrator.dt = {self.dt:.6g} s")
        if log_every > n_steps:
            raise ScenarioError(f"integrator.log_interval = {self.log_interval:.6g} s exceeds "
                                f"integrator.horizon = {self.horizon:.6g} s")
        object.__setattr__(self, "_steps", (n_steps, log_every))

    @property
    def n_steps(self):
        """Number of integration steps."""
        return self._steps[0]

    @property
    def log_every(self):
        """Steps between logged states."""
        return self._steps[1]

    @property
    def n_log(self):
        """Number of logged states (``n_steps // log_every + 1``)."""
        return self._steps[0] // self._steps[1] + 1


@dataclass(frozen=True)
class MetricsConfig(Section):
    """``[metrics]``.

    Parameters
    ----------
    settling_band : float
        Speed band θ of the settling time [m/s] (spec §8).
    burn_in : float
        Start of the window of the persistent-disturbance metrics (LQ cost rate, speed
        spread, mean speed) [s].
    """

    settling_band: float = num(presets.SETTLING_BAND, "m/s", "positive",
                               doc="speed band θ of the settling time")
    burn_in: float = num(0.0, "s", "nonneg", doc="start of the window of the cost rate and "
                         "speed statistics")
    _name = "metrics"


def check_keys(key, table, valid):
    """ScenarioError naming the first key of ``table`` not in ``valid``."""
    unknown = [k for k in table if k not in valid]
    if unknown:
        prefix = f"{key}." if key else ""
        where = f"[{key}]" if key else "the top level"
        name = str(unknown[0])
        name = name if len(name) <= 60 else name[:57] + "..."
        raise ScenarioError(f"unknown key {prefix}{name}; valid keys in {where}: "
                            f"{', '.join(valid)}")


#: Section name -> class (the table sections of a scenario file).
SECTION_CLASSES = {"ring": RingConfig, "hdv": HdvConfig, "av": AvConfig,
                   "limits": LimitsConfig, "perturbation": PerturbationConfig,
                   "integrator": IntegratorConfig, "metrics": MetricsConfig,
                   "noise": NoiseConfig, "initial": InitialConfig}
