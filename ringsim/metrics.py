"""Metrics of a simulated run, computed from plain arrays (spec section 8).

Everything here works on the logged arrays of a run (NumPy only, no numba):

- :func:`speed_spread` -- the speed band statistic ``max_i |v_i(t) - mean_i v(t)|``;
- :func:`settling_time` -- how long after the perturbation the ring stays outside the band;
- :func:`lq_cost` -- the LQ cost recomputed from a log (an approximation; the kernel's value is
  accumulated at every integration step and is the one reported);
- :func:`summarise` -- the scalar summary of a kernel run.
"""

import numpy as np

from ringsim.errors import ParameterError, SimulationError

__all__ = ["DEFAULT_BAND", "speed_spread", "settling_time", "lq_cost", "summarise"]

#: Default speed band theta [m/s] of the settling time.
DEFAULT_BAND = 0.75


def _real_array(value, name, ndim):
    """``value`` as a float64 array with ``ndim`` dimensions, else ParameterError."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"{name} must be an array of numbers ({exc})") from None
    if arr.ndim != ndim:
        raise ParameterError(f"{name} must be {ndim}-dimensional, got shape {arr.shape}")
    return arr


def _real_scalar(value, name):
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a real number, got {value!r}") from None
    if not np.isfinite(x):
        raise ParameterError(f"{name} must be finite, got {x}")
    return x


def _time_axis(time, name="time"):
    t = _real_array(time, name, 1)
    if t.size == 0:
        raise ParameterError(f"{name} must not be empty")
    if not np.all(np.isfinite(t)):
        raise ParameterError(f"{name} must be finite")
    if t.size > 1 and not np.all(np.diff(t) > 0):
        raise ParameterError(f"{name} must be strictly increasing")
    return t


def speed_spread(velocity):
    """Largest deviation from the mean speed at each time.

    Parameters
    ----------
    velocity : array_like, (T, n)
        Speeds [m/s] of the ``n`` vehicles at ``T`` times.

    Returns
    -------
    ndarray, (T,)
        ``max_i |v_i(t) - mean_i v(t)|`` [m/s]; NaN for rows that contain a NaN (e.g. the log
        rows after a run stopped at a collision).
    """
    v = _real_array(velocity, "velocity", 2)
    if v.shape[1] == 0:
        raise ParameterError("velocity must have at least one vehicle (column)")
    with np.errstate(invalid="ignore"):
        return np.abs(v - v.mean(axis=1, keepdims=True)).max(axis=1)


def settling_time(time, velocity, t0, band=DEFAULT_BAND):
    """Settling time after a perturbation (spec section 8).

    ``t_last`` is the last logged time ``>= t0`` at which the speed spread
    ``max_i |v_i - mean v|`` exceeds ``band``; the settling time is ``t_last - t0``. A row
    containing NaN (the log after a run stopped early) counts as outside the band.

    Parameters
    ----------
    time : array_like, (T,)
        Logged times [s], strictly increasing.
    velocity : array_like, (T, n)
        Logged speeds [m/s].
    t0 : float
        Start of the first perturbation [s]; must not exceed ``time[-1]``.
    band : float, optional
        Speed band theta [m/s], > 0 (default 0.75).

    Returns
    -------
    settling : float
        Settling time [s]; 0.0 when the band is never exceeded from ``t0`` on; NaN when the
        spread is still outside the band at the last logged sample.
    settled : bool
        False exactly when ``settling`` is NaN.

    Raises
    ------
    ParameterError
        Wrong shapes, non-finite or unordered ``time``, ``band <= 0``, ``t0`` after the log.
    """
    t = _time_axis(time)
    v = _real_array(velocity, "velocity", 2)
    if v.shape[0] != t.size:
        raise ParameterError(
            f"velocity must have one row per time sample: shape {v.shape}, {t.size} times")
    t0 = _real_scalar(t0, "t0")
    band = _real_scalar(band, "band")
    if band <= 0.0:
        raise ParameterError(f"band must be > 0, got {band}")
    if t0 > t[-1]:
        raise ParameterError(f"t0 = {t0} s is after the last logged time {t[-1]} s")

    spread = speed_spread(v)
    outside = ~(spread <= band)  # NaN rows count as outside the band
    outside &= t >= t0
    if not outside.any():
        return 0.0, True
    last = int(np.flatnonzero(outside)[-1])
    if last == t.size - 1:
        return float("nan"), False
    return float(t[last] - t0), True


def lq_cost(time, spacing_error, velocity_error, av_accel, gamma):
    """LQ cost of a logged run, left Riemann sum over the log samples.

    ``sum_r (t_{r+1} - t_r) (gamma_s |s~_r|^2 + gamma_v |v~_r|^2 + gamma_u |u_r|^2)`` over
    ``r = 0 .. T-2``. This is the kernel's per-step sum (``out[0]``) when the log has every
    step; with a decimated log it is only an approximation of it, for logs without the kernel
    value (the kernel value is the one to report, spec section 8).

    Parameters
    ----------
    time : array_like, (T,)
        Logged times [s], strictly increasing.
    spacing_error, velocity_error : array_like, (T, n)
        ``s - s_eq`` [m] and ``v - v_eq`` [m/s].
    av_accel : array_like, (T, k)
        Applied accelerations of the AVs [m/s^2] (``k`` may be 0).
    gamma : sequence of 3 floats
        Weights ``(gamma_s, gamma_v, gamma_u)``, each >= 0.

    Returns
    -------
    float
        The cost [dimensionless with the weights' units]. NaN if the log contains NaN.
    """
    t = _time_axis(time)
    es = _real_array(spacing_error, "spacing_error", 2)
    ev = _real_array(velocity_error, "velocity_error", 2)
    ua = _real_array(av_accel, "av_accel", 2)
    for name, arr in (("spacing_error", es), ("velocity_error", ev), ("av_accel", ua)):
        if arr.shape[0] != t.size:
            raise ParameterError(f"{name} must have one row per time sample: shape "
                                 f"{arr.shape}, {t.size} times")
    if es.shape != ev.shape:
        raise ParameterError(f"spacing_error {es.shape} and velocity_error {ev.shape} must "
                             "have the same shape")
    try:
        g = [float(x) for x in gamma]
    except (TypeError, ValueError):
        raise ParameterError(f"gamma must be three numbers, got {gamma!r}") from None
    if len(g) != 3 or not all(np.isfinite(x) and x >= 0.0 for x in g):
        raise ParameterError(f"gamma must be three finite numbers >= 0, got {gamma!r}")
    per_sample = (g[0] * np.sum(es ** 2, axis=1) + g[1] * np.sum(ev ** 2, axis=1)
                  + g[2] * np.sum(ua ** 2, axis=1))
    return float(np.sum(np.diff(t) * per_sample[:-1]))


def summarise(time, velocity, out, eb_steps, t0, band=DEFAULT_BAND):
    """Scalar summary of one kernel run.

    Parameters
    ----------
    time : array_like, (T,)
        Logged times [s].
    velocity : array_like, (T, n)
        Logged speeds [m/s]; rows after an early stop are NaN.
    out : array_like, (8,)
        The kernel's ``out`` array (see ``ringsim._kernel.simulate_kernel``).
    eb_steps : array_like, (n,)
        The kernel's per-vehicle emergency-braking step counts.
    t0 : float or None
        Start of the first perturbation [s]; None (no perturbation) measures from ``time[0]``.
    band : float, optional
        Speed band [m/s] of the settling time (default 0.75).

    Returns
    -------
    dict
        ``settling_time`` [s] (NaN if not settled), ``settled`` (bool), ``lq_cost``,
        ``min_spacing`` [m], ``min_speed`` [m/s], ``emergency_braking_steps`` (total over the
        vehicles, int), ``collided`` (bool).

    Raises
    ------
    SimulationError
        The run ended on a non-finite state (status 2): there is nothing valid to summarise.
    ParameterError
        Malformed inputs.
    """
    o = _real_array(out, "out", 1)
    if o.size != 8:
        raise ParameterError(f"out must have 8 entries, got {o.size}")
    status = int(o[1])
    if status == 2:
        raise SimulationError(f"non-finite state at step {int(o[2])}, vehicle id {int(o[3]) + 1}")
    if status not in (0, 1):
        raise ParameterError(f"out[1] is not a kernel status: {o[1]}")
    eb = np.asarray(eb_steps)
    if eb.ndim != 1:
        raise ParameterError(f"eb_steps must be 1-dimensional, got shape {eb.shape}")
    t = _time_axis(time)
    if t0 is None:
        t0 = t[0]
    settling, settled = settling_time(t, velocity, t0, band)
    return {
        "settling_time": settling,
        "settled": settled,
        "lq_cost": float(o[0]),
        "min_spacing": float(o[6]),
        "min_speed": float(o[7]),
        "emergency_braking_steps": int(eb.sum()),
        "collided": status == 1,
    }
