"""Car-following models of human drivers: OVM and IDM.

Both models are frozen dataclasses whose fields may be scalars or arrays of per-vehicle values
(broadcast against each other and against the arguments), so the simulator can hold a whole
heterogeneous population in one object.  Units: spacing [m], speed [m/s], acceleration [m/s²].

The linear coefficients follow spec §2: with ``F(s, ṡ, v)`` the acceleration,
``α1 = ∂F/∂s``, ``α2 = ∂F/∂ṡ − ∂F/∂v``, ``α3 = ∂F/∂ṡ`` at the equilibrium ``(s*, v*)``.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from .. import validate
from ..errors import ParameterError
from ..presets import IDM_NOMINAL, OVM_NOMINAL

__all__ = ["OVM", "IDM", "LinearCoefficients", "hdv_model"]

_PARAMS_PER_VEHICLE = 6  # width of the per-vehicle parameter table the kernel reads


def _as_param(name, value, positive=True):
    """Float or float array, finite, optionally strictly positive."""
    sign = "positive" if positive else None
    if isinstance(value, (list, tuple, np.ndarray)):
        arr = validate.real_array(name, value)
        if positive and not np.all(arr > 0):
            raise ParameterError(f"{name} must be > 0, got {validate.short(value)}")
        return float(arr) if arr.ndim == 0 else arr
    return validate.number(name, value, sign=sign)


@dataclass(frozen=True)
class LinearCoefficients:
    """Linearised car-following coefficients (spec §2).

    Attributes
    ----------
    alpha1 : float
        ``∂F/∂s`` [1/s²].
    alpha2 : float
        ``∂F/∂ṡ − ∂F/∂v`` [1/s].
    alpha3 : float
        ``∂F/∂ṡ`` [1/s].
    """

    alpha1: float
    alpha2: float
    alpha3: float

    def as_tuple(self):
        """``(alpha1, alpha2, alpha3)``."""
        return (self.alpha1, self.alpha2, self.alpha3)


class _Model:
    """Shared behaviour of the car-following dataclasses."""

    name = ""

    def __post_init__(self):
        for f in fields(self):
            object.__setattr__(self, f.name, _as_param(f.name, getattr(self, f.name)))

    def _check_speed(self, v_eq):
        v = np.asarray(v_eq, dtype=float)
        if not np.all(np.isfinite(v)) or np.any(v <= 0) or np.any(v >= self.v_limit):
            raise ParameterError(
                f"equilibrium speed v_eq must be in (0, {_fmt(self.v_limit)}) m/s "
                f"(below the {self.name} free speed), got {_fmt(v_eq)}")
        return v

    def linear_coefficients(self, v_eq=None, s_eq=None):
        """Linear coefficients at the equilibrium given by ``v_eq`` [m/s] or ``s_eq`` [m].

        Parameters
        ----------
        v_eq : float or array, optional
            Equilibrium speed v* [m/s], ``0 < v_eq <`` the free speed.
        s_eq : float or array, optional
            Equilibrium spacing s* [m]; give exactly one of ``v_eq`` and ``s_eq``.

        Returns
        -------
        LinearCoefficients
            Scalars, or arrays shaped like the broadcast parameters.
        """
        v, s = self._equilibrium(v_eq, s_eq)
        a1, a2, a3 = self._partials_to_coefficients(*self._partials(s, v))
        return LinearCoefficients(_scalar(a1), _scalar(a2), _scalar(a3))

    @staticmethod
    def _partials_to_coefficients(f_s, f_sdot, f_v):
        return f_s, f_sdot - f_v, f_sdot

    def _equilibrium(self, v_eq, s_eq):
        if (v_eq is None) == (s_eq is None):
            raise ParameterError("give exactly one of v_eq (equilibrium speed) and s_eq "
                                 "(equilibrium spacing)")
        if v_eq is not None:
            v = self._check_speed(v_eq)
            return v, self.equilibrium_spacing(v)
        s = np.asarray(s_eq, dtype=float)
        v = self.equilibrium_speed(s)
        return v, s

    def kernel_parameters(self, n):
        """Per-vehicle parameter table ``(n, 6)`` in the column order the kernel reads.

        Parameters
        ----------
        n : int
            Number of vehicles (rows); scalar parameters are broadcast to every row.

        Returns
        -------
        numpy.ndarray
            ``(n, 6)``: the model's fields in declaration order, zero-padded.
        """
        cols = [np.broadcast_to(np.asarray(getattr(self, f.name), dtype=float), (n,))
                for f in fields(self)]
        table = np.zeros((n, _PARAMS_PER_VEHICLE))
        table[:, :len(cols)] = np.stack(cols, axis=1)
        return table

    def nominal_partials(self, s, sdot, v, h=1e-6):
        """Central finite-difference partials of :meth:`accel` (for checks) ``(F_s, F_ṡ, F_v)``.

        Parameters
        ----------
        s : float or array
            Spacing [m].
        sdot : float or array
            Relative speed ``ṡ = v_(i−1) − v_i`` [m/s].
        v : float or array
            Speed [m/s].
        h : float
            Finite-difference step, in the unit of each argument.

        Returns
        -------
        tuple
            ``(∂F/∂s [1/s²], ∂F/∂ṡ [1/s], ∂F/∂v [1/s])``.
        """
        return ((self.accel(s + h, sdot, v) - self.accel(s - h, sdot, v)) / (2 * h),
                (self.accel(s, sdot + h, v) - self.accel(s, sdot - h, v)) / (2 * h),
                (self.accel(s, sdot, v + h) - self.accel(s, sdot, v - h)) / (2 * h))


def _scalar(x):
    x = np.asarray(x, dtype=float)
    return float(x) if x.ndim == 0 else x


def _fmt(x):
    x = np.asarray(x, dtype=float)
    return f"{float(x):g}" if x.ndim == 0 else f"[{x.min():g} .. {x.max():g}]"


@dataclass(frozen=True)
class OVM(_Model):
    """Optimal velocity model ``F = α (V(s) − v) + β ṡ`` (spec §2).

    Parameters
    ----------
    alpha : float or array
        Sensitivity to the optimal-velocity error [1/s].
    beta : float or array
        Sensitivity to the relative speed [1/s].
    v_max : float or array
        Free-flow speed [m/s].
    s_st : float or array
        Spacing below which the desired speed is 0 [m].
    s_go : float or array
        Spacing above which the desired speed is ``v_max`` [m].
    """

    alpha: float = OVM_NOMINAL["alpha"]
    beta: float = OVM_NOMINAL["beta"]
    v_max: float = OVM_NOMINAL["v_max"]
    s_st: float = OVM_NOMINAL["s_st"]
    s_go: float = OVM_NOMINAL["s_go"]

    name = "OVM"

    def __post_init__(self):
        super().__post_init__()
        if np.any(np.asarray(self.s_go) <= np.asarray(self.s_st)):
            raise ParameterError(f"OVM needs s_go > s_st, got s_st={_fmt(self.s_st)}, "
                                 f"s_go={_fmt(self.s_go)}")

    @property
    def v_limit(self):
        """Free speed ``v_max`` [m/s]: equilibrium speeds must lie below it."""
        return self.v_max

    def desired_speed(self, s):
        """Optimal velocity ``V(s)`` [m/s] for spacing ``s`` [m].

        Parameters
        ----------
        s : float or array
            Spacing [m].
        """
        s = np.asarray(s, dtype=float)
        x = np.clip((s - self.s_st) / (self.s_go - self.s_st), 0.0, 1.0)
        return _scalar(0.5 * self.v_max * (1.0 - np.cos(np.pi * x)))

    def desired_speed_slope(self, s):
        """``V'(s)`` [1/s]; zero outside ``(s_st, s_go)``.

        Parameters
        ----------
        s : float or array
            Spacing [m].
        """
        s = np.asarray(s, dtype=float)
        width = self.s_go - self.s_st
        x = (s - self.s_st) / width
        inside = (x > 0) & (x < 1)
        return _scalar(np.where(inside, 0.5 * self.v_max * np.pi / width * np.sin(np.pi * x), 0.0))

    def accel(self, s, sdot, v):
        """Acceleration ``F(s, ṡ, v)`` [m/s²].

        Parameters
        ----------
        s : float or array
            Spacing [m].
        sdot : float or array
            Relative speed ``ṡ = v_(i−1) − v_i`` [m/s].
        v : float or array
            Speed [m/s].
        """
        return _scalar(self.alpha * (self.desired_speed(s) - np.asarray(v, dtype=float))
                       + self.beta * np.asarray(sdot, dtype=float))

    def equilibrium_spacing(self, v_eq):
        """Spacing ``s*`` [m] at which ``V(s*) = v_eq``; ``0 < v_eq < v_max``.

        Parameters
        ----------
        v_eq : float or array
            Equilibrium speed v* [m/s].

        Raises
        ------
        ParameterError
            ``v_eq`` outside ``(0, v_max)``.
        """
        v = self._check_speed(v_eq)
        return _scalar(self.s_st + (self.s_go - self.s_st) / np.pi
                       * np.arccos(1.0 - 2.0 * v / self.v_max))

    def equilibrium_speed(self, s_eq):
        """Speed ``V(s_eq)`` [m/s]; ``s_eq`` must lie strictly inside ``(s_st, s_go)``.

        Parameters
        ----------
        s_eq : float or array
            Equilibrium spacing s* [m].

        Raises
        ------
        ParameterError
            ``s_eq`` outside ``(s_st, s_go)``.
        """
        s = np.asarray(s_eq, dtype=float)
        if not np.all(np.isfinite(s)) or np.any(s <= self.s_st) or np.any(s >= self.s_go):
            raise ParameterError(f"equilibrium spacing s_eq must be in (s_st, s_go) = "
                                 f"({_fmt(self.s_st)}, {_fmt(self.s_go)}) m, got {_fmt(s_eq)}")
        return self.desired_speed(s)

    def _partials(self, s, v):
        f_s = self.alpha * np.asarray(self.desired_speed_slope(s))
        return f_s, self.beta + 0 * f_s, -self.alpha + 0 * f_s

    def string_stability_index(self, v_eq=None, s_eq=None):
        """``ξ = α + 2β − 2 V'(s*)`` [1/s] (spec §2); ``ξ ≥ 0`` is string stable.

        Parameters
        ----------
        v_eq : float or array, optional
            Equilibrium speed v* [m/s].
        s_eq : float or array, optional
            Equilibrium spacing s* [m]; give exactly one of ``v_eq`` and ``s_eq``.
        """
        v, s = self._equilibrium(v_eq, s_eq)
        return _scalar(self.alpha + 2 * self.beta - 2 * np.asarray(self.desired_speed_slope(s)))


@dataclass(frozen=True)
class IDM(_Model):
    """Intelligent driver model ``F = a [1 − (v/v0)^δ − (s_d/s)²]`` (Treiber).

    ``s_d = s0 + max(0, v T − v ṡ / (2 √(a b)))``.

    Parameters
    ----------
    a : float or array
        Maximum acceleration [m/s²].
    b : float or array
        Comfortable deceleration [m/s²].
    v0 : float or array
        Desired (free) speed [m/s].
    s0 : float or array
        Jam distance [m].
    T : float or array
        Safe time headway [s].
    delta : float or array
        Acceleration exponent [-].
    """

    a: float = IDM_NOMINAL["a"]
    b: float = IDM_NOMINAL["b"]
    v0: float = IDM_NOMINAL["v0"]
    s0: float = IDM_NOMINAL["s0"]
    T: float = IDM_NOMINAL["T"]
    delta: float = IDM_NOMINAL["delta"]

    name = "IDM"

    @property
    def v_limit(self):
        """Free speed ``v0`` [m/s]: equilibrium speeds must lie below it."""
        return self.v0

    def accel(self, s, sdot, v):
        """Acceleration ``F(s, ṡ, v)`` [m/s²].

        Parameters
        ----------
        s : float or array
            Spacing [m], > 0.
        sdot : float or array
            Relative speed ``ṡ = v_(i−1) − v_i`` [m/s].
        v : float or array
            Speed [m/s].
        """
        s, sdot, v = (np.asarray(x, dtype=float) for x in (s, sdot, v))
        s_d = self.s0 + np.maximum(0.0, v * self.T - v * sdot / (2 * np.sqrt(self.a * self.b)))
        return _scalar(self.a * (1 - (v / self.v0) ** self.delta - (s_d / s) ** 2))

    def equilibrium_spacing(self, v_eq):
        """Spacing ``s*`` [m] at which ``F(s*, 0, v_eq) = 0``; ``0 < v_eq < v0``.

        Parameters
        ----------
        v_eq : float or array
            Equilibrium speed v* [m/s].

        Raises
        ------
        ParameterError
            ``v_eq`` outside ``(0, v0)``.
        """
        v = self._check_speed(v_eq)
        return _scalar((self.s0 + v * self.T) / np.sqrt(1 - (v / self.v0) ** self.delta))

    def equilibrium_speed(self, s_eq):
        """Speed ``v*`` [m/s] at which ``F(s_eq, 0, v*) = 0``; needs ``s_eq > s0``.

        Parameters
        ----------
        s_eq : float or array
            Equilibrium spacing s* [m].

        Raises
        ------
        ParameterError
            ``s_eq <= s0``.
        """
        s = np.asarray(s_eq, dtype=float)
        if not np.all(np.isfinite(s)) or np.any(s <= self.s0):
            raise ParameterError(f"equilibrium spacing s_eq must be > s0 = {_fmt(self.s0)} m, "
                                 f"got {_fmt(s_eq)}")
        shape = np.broadcast_shapes(s.shape, *(np.shape(getattr(self, f.name))
                                               for f in fields(self)))
        par = {f.name: np.broadcast_to(getattr(self, f.name), shape) for f in fields(self)}
        ss = np.broadcast_to(s, shape)
        from scipy.optimize import brentq  # lazy: scipy.optimize costs 0.3 s of CLI start-up

        out = np.empty(shape)
        for idx in np.ndindex(shape):
            p = {k: float(x[idx]) for k, x in par.items()}
            # F(s, 0, v) decreases strictly in v on (0, v0): a unique root
            g = lambda v: 1 - (v / p["v0"]) ** p["delta"] - ((p["s0"] + v * p["T"]) / ss[idx]) ** 2
            out[idx] = brentq(g, 0.0, p["v0"], xtol=1e-14, rtol=1e-15)
        return _scalar(out)

    def _partials(self, s, v):
        s_d = self.s0 + v * self.T
        root = np.sqrt(self.a * self.b)
        f_s = 2 * self.a * s_d ** 2 / s ** 3
        f_sdot = self.a * s_d * v / (s ** 2 * root)
        f_v = (-self.a * self.delta * v ** (self.delta - 1) / self.v0 ** self.delta
               - 2 * self.a * s_d * self.T / s ** 2)
        return f_s, f_sdot, f_v


def hdv_model(name, **params):
    """Build a car-following model by name (``"ovm"`` or ``"idm"``) with keyword parameters.

    Parameters
    ----------
    name : {"ovm", "idm"}
        Model name (case-insensitive).
    **params : float or array
        Fields of :class:`OVM` or :class:`IDM` (the others keep their nominal values).

    Returns
    -------
    OVM or IDM

    Raises
    ------
    ParameterError
        An unknown model or parameter name, or an invalid value.

    Examples
    --------
    >>> import ringsim
    >>> ringsim.hdv_model("ovm", alpha=0.5).linear_coefficients(v_eq=15.0).alpha2
    1.4
    """
    models = {"ovm": OVM, "idm": IDM}
    try:
        cls = models[str(name).lower()]
    except KeyError:
        raise ParameterError(f"unknown HDV model {name!r}; valid: {', '.join(models)}") from None
    valid = [f.name for f in fields(cls)]
    unknown = sorted(set(params) - set(valid))
    if unknown:
        raise ParameterError(f"unknown {cls.name} parameter {unknown[0]!r}; valid: "
                             f"{', '.join(valid)}")
    return cls(**params)
