"""Fixed-step integration loop of the nonlinear ring simulation (private).

The entry point :func:`simulate_kernel` takes its inputs as named groups (the namedtuples of
:mod:`ringsim.sim.groups`, built by keyword in :mod:`ringsim.sim.prepare`), so no argument can
be swapped or shifted silently; the time loop is split into small ``@njit`` helpers in
QuantEcon's style.
The kernel validates nothing, draws no random numbers (noise arrives pre-drawn) and allocates
nothing inside the loop; the caller reads the codes of :mod:`ringsim.sim.codes` back.  It runs
unchanged under ``NUMBA_DISABLE_JIT=1`` (pure Python, bit-identical, slow), which is how the
tests check the jitted code.

The physics is spec section 7 (``model.md``); the LQ cost is spec section 8.

Vehicle index ``i`` (id ``i + 1``) follows index ``i - 1``; index 0 follows ``n - 1``.
Positions (fronts) are unwrapped and decrease along the platoon: ``s_i = p[i-1] - p[i] -
l[i-1]`` (the gap to the leader's rear; ``l`` the lengths, 0 for point masses) and
``s_0 = p[n-1] + L - p[0] - l[n-1]``; ``sdot_i = v[i-1] - v[i]``.

Per step ``k`` (state at ``t_k = k dt``): accelerations are computed from the state at ``t_k``
(HDV car-following law clipped to [a_min, a_max]; AV actuator state clipped, its command
coming from the state at step ``k - delay_steps``; plus the noise; then emergency braking; then
the perturbation, which overrides every other rule), the state is logged when
``k % log_every == 0``, the LQ cost is accumulated with the step-``k`` values, and the state is
advanced to ``t_{k+1}``.  The new state is then checked for non-finite values and for
collisions.  The state at ``t_{n_steps}`` is evaluated (accelerations, commands) and logged but
not integrated, and it does not count towards the emergency-braking steps, events or cost.
"""

import math

import numba
import numpy as np

from .codes import (CONTROL_FEEDBACK, EVENT_COLLISION, EVENT_EMERGENCY_BRAKING, OUT_COST,
                    OUT_COST_WINDOW, OUT_EVENTS, OUT_MEAN_SUM, OUT_MIN_SPACING, OUT_MIN_SPEED,
                    OUT_SPREAD_SUM, OUT_STATUS, OUT_STEPS, OUT_STOP_STEP, OUT_STOP_VEHICLE,
                    STATUS_COLLISION, STATUS_NONFINITE)

__all__ = ["simulate_kernel"]

# error_model="numpy": a division by zero (only from an invalid state) gives inf/nan for the
# non-finite check.  No fastmath: the results must be bit-identical to the pure Python run.
_JIT = numba.njit(cache=True, error_model="numpy")


@_JIT
def _clip(x, lo, hi):
    # Written out rather than min/max so that NaN passes through unchanged (and is reported by
    # the non-finite check) identically in numba and in pure Python.
    if x < lo:
        return lo
    if x > hi:
        return hi
    return x


@_JIT
def _ovm(s, sdot, v, alpha, beta, half_vmax, s_st, s_go, w):
    """OVM acceleration [m/s^2]; ``w = pi / (s_go - s_st)`` [1/m], ``half_vmax = v_max / 2``."""
    if s <= s_st:
        vopt = 0.0
    elif s >= s_go:
        vopt = 2.0 * half_vmax
    else:
        vopt = half_vmax * (1.0 - math.cos(w * (s - s_st)))
    return alpha * (vopt - v) + beta * sdot


@_JIT
def _idm(s, sdot, v, a, v0, s0, t_head, delta, two_sqrt_ab):
    """IDM acceleration [m/s^2]; ``two_sqrt_ab = 2 sqrt(a b)`` [m/s^2]."""
    dyn = v * t_head - v * sdot / two_sqrt_ab
    if dyn < 0.0:
        dyn = 0.0
    ratio = (s0 + dyn) / s
    return a * (1.0 - (v / v0) ** delta - ratio * ratio)


@_JIT
def _law_constants(veh, c_w, c_b):
    """Per-vehicle constants of the car-following laws, so the loop does no divisions."""
    par = veh.hdv_par
    for i in range(par.shape[0]):
        if veh.model == 0:
            c_w[i] = math.pi / (par[i, 4] - par[i, 3])
            c_b[i] = 0.5 * par[i, 2]
        else:
            c_b[i] = 2.0 * math.sqrt(par[i, 0] * par[i, 1])


@_JIT
def _lag_factors(tau, dt, exact, lag):
    """Actuator factor per AV: ``exp(-dt/τ)`` (exact for a held command) or ``dt/τ``
    (explicit Euler); ``τ == 0`` is flagged by a negative factor."""
    for j in range(tau.shape[0]):
        if tau[j] <= 0.0:
            lag[j] = -1.0
        elif exact:
            lag[j] = math.exp(-dt / tau[j])
        else:
            lag[j] = dt / tau[j]


@_JIT
def _gap(p, L, lengths, i):
    """Gap of vehicle index ``i`` to its leader's rear [m]."""
    n = p.shape[0]
    if i > 0:
        return p[i - 1] - p[i] - lengths[i - 1]
    return p[n - 1] + L - p[0] - lengths[n - 1]


@_JIT
def _spacings(p, L, lengths, s):
    for i in range(p.shape[0]):
        s[i] = _gap(p, L, lengths, i)


@_JIT
def _error_state(s, v, veh, xrow):
    """Write the error state at the current step into ``xrow``; ``(Σ s~², Σ v~², Σ v~)``."""
    n = s.shape[0]
    sum_s2 = 0.0
    sum_v2 = 0.0
    sum_v = 0.0
    for i in range(n):
        es = s[i] - veh.s_eq[i]
        ev = v[i] - veh.v_eq
        xrow[i] = es
        xrow[n + i] = ev
        sum_s2 += es * es
        sum_v2 += ev * ev
        sum_v += ev
    return sum_s2, sum_v2, sum_v


@_JIT
def _feedback(xd, kt, kx, u):
    """``u = -K x_d`` with ``K`` transposed (``kt``, (2n, k)).

    Each command is a sequential sum over the state index (the same order for any k, so the
    results do not depend on the blocking); four commands are summed at once in registers,
    which keeps four independent chains of additions in flight.
    """
    k_av = u.shape[0]
    m = xd.shape[0]
    j = 0
    while j + 4 <= k_av:
        a0 = a1 = a2 = a3 = 0.0
        for c in range(m):
            xc = xd[c]
            a0 += kt[c, j] * xc
            a1 += kt[c, j + 1] * xc
            a2 += kt[c, j + 2] * xc
            a3 += kt[c, j + 3] * xc
        u[j], u[j + 1], u[j + 2], u[j + 3] = -a0, -a1, -a2, -a3
        j += 4
    while j < k_av:
        a0 = 0.0
        for c in range(m):
            a0 += kt[c, j] * xd[c]
        u[j] = -a0
        j += 1


@_JIT
def _local(x, ctrl, av_index, u):
    """``u_j = c0 s~_i + c1 v~_i + c2 v~_(i-1)`` of the local (ACC) law, undelayed."""
    n = x.shape[0] // 2
    g = ctrl.acc_gain
    for j in range(av_index.shape[0]):
        i = av_index[j]
        il = i - 1 if i > 0 else n - 1
        u[j] = g[j, 0] * x[i] + g[j, 1] * x[n + i] + g[j, 2] * x[n + il]


@_JIT
def _set_forced(pert, k, forced, forced_val, on):
    """Mark (``on``) or clear the perturbations active at step ``k``."""
    for e in range(pert.vehicle.shape[0]):
        if on:
            if pert.start[e] <= k < pert.stop[e]:
                forced[pert.vehicle[e]] = True
                forced_val[pert.vehicle[e]] = pert.accel[e]
        else:
            forced[pert.vehicle[e]] = False


@_JIT
def _accelerations(k, integrate, s, v, a, u, veh, lim, c_w, c_b, slot, lag, forced,
                   forced_val, noise_slot, noise_row, eb_prev, acc, own, out):
    """Applied (``acc``) and noise-free (``own``) accelerations from the state at step ``k``;
    updates the AV actuator states, the emergency-braking counts and events.  Returns the
    number of events so far."""
    n = s.shape[0]
    abs_amin = abs(lim.a_min)
    par = veh.hdv_par
    n_events = int(out.out[OUT_EVENTS])
    max_events = out.events.shape[0]
    for i in range(n):
        il = i - 1 if i > 0 else n - 1
        si = s[i]
        vi = v[i]
        vl = v[il]
        if veh.role[i] == 0:
            if veh.model == 0:
                f = _ovm(si, vl - vi, vi, par[i, 0], par[i, 1], c_b[i], par[i, 3], par[i, 4],
                         c_w[i])
            else:
                f = _idm(si, vl - vi, vi, par[i, 0], par[i, 2], par[i, 3], par[i, 4],
                         par[i, 5], c_b[i])
            ai = _clip(f, lim.a_min, lim.a_max)
        else:
            j = slot[i]
            if lag[j] < 0.0:
                a[i] = u[j]
            ai = _clip(a[i], lim.a_min, lim.a_max)
        own_i = ai
        if noise_slot[i] >= 0 and integrate:
            ai += noise_row[noise_slot[i]]

        # Overrides.  At the final (not integrated) state they show in the log only, so the
        # returned actuator state is the integrated one.
        braking = False
        if forced[i]:
            ai = forced_val[i]
            own_i = ai
            if veh.role[i] == 1 and integrate:
                a[i] = ai
        elif lim.emergency_braking and (vi * vi - vl * vl) / (2.0 * si) >= abs_amin:
            braking = True
            ai = lim.a_min
            own_i = ai
            if veh.role[i] == 1 and integrate:
                a[i] = ai
        if integrate:
            if braking:
                out.eb_steps[i] += 1
                if not eb_prev[i]:
                    if n_events < max_events:
                        out.events[n_events, 0] = k
                        out.events[n_events, 1] = i
                        out.events[n_events, 2] = EVENT_EMERGENCY_BRAKING
                    n_events += 1
            eb_prev[i] = braking
        acc[i] = ai
        own[i] = own_i
        if veh.role[i] == 0:
            a[i] = ai
    out.out[OUT_EVENTS] = n_events


@_JIT
def _log(row, p, v, acc, s, u, out):
    for i in range(p.shape[0]):
        out.position[row, i] = p[i]
        out.velocity[row, i] = v[i]
        out.acceleration[row, i] = acc[i]
        out.spacing[row, i] = s[i]
    for j in range(u.shape[0]):
        out.command[row, j] = u[j]


@_JIT
def _step_cost(sum_s2, sum_v2, own, av_index, dt, w):
    """LQ cost of one step with the step-k values (left Riemann sum, spec section 8)."""
    sum_u2 = 0.0
    for j in range(av_index.shape[0]):
        aj = own[av_index[j]]
        sum_u2 += aj * aj
    return dt * (w.gamma_s * sum_s2 + w.gamma_v * sum_v2 + w.gamma_u * sum_u2)


@_JIT
def _window(sum_v2, sum_v, n, v_eq, o):
    """Add one step to the persistent-disturbance sums (speed spread and mean speed)."""
    mean = sum_v / n
    var = sum_v2 / n - mean * mean
    o[OUT_SPREAD_SUM] += math.sqrt(var) if var > 0.0 else 0.0
    o[OUT_MEAN_SUM] += v_eq + mean


@_JIT
def _advance(p, v, a, acc, u, av_index, lag, dt, v_max, scheme):
    """State at ``t_{k+1}``.  The speed clamp changes v only (the logged acceleration is the
    one used); the ballistic and semi-implicit position updates use the clamped speed."""
    for i in range(p.shape[0]):
        vi = v[i]
        vn = _clip(vi + acc[i] * dt, 0.0, v_max)
        if scheme == 0:
            p[i] += (vi + vn) * 0.5 * dt
        elif scheme == 2:
            p[i] += vn * dt
        else:
            p[i] += vi * dt
        v[i] = vn
    for j in range(av_index.shape[0]):
        i = av_index[j]
        f = lag[j]
        if f < 0.0:
            continue
        if scheme != 1:
            a[i] = u[j] + (a[i] - u[j]) * f
        else:
            a[i] = a[i] + f * (u[j] - a[i])


@_JIT
def _first_nonfinite(p, v, a):
    """Index of the first vehicle with a non-finite state, or -1."""
    for i in range(p.shape[0]):
        if not (math.isfinite(p[i]) and math.isfinite(v[i]) and math.isfinite(a[i])):
            return i
    return -1


@_JIT
def _collisions(step, p, v, s, L, lengths, hold, out):
    """Spacings of the new state (into ``s``), collision events, minima.  With ``hold`` a
    vehicle at or past its leader's rear is put at zero gap, at most at its leader's speed.
    Returns whether a collision began at ``step``."""
    n = p.shape[0]
    collided = False
    n_events = int(out.out[OUT_EVENTS])
    for i in range(n):
        sn = _gap(p, L, lengths, i)
        if sn <= 0.0 and s[i] > 0.0:
            if n_events < out.events.shape[0]:
                out.events[n_events, 0] = step
                out.events[n_events, 1] = i
                out.events[n_events, 2] = EVENT_COLLISION
            n_events += 1
            if out.out[OUT_STATUS] == 0:
                out.out[OUT_STATUS] = STATUS_COLLISION
                out.out[OUT_STOP_STEP] = step
                out.out[OUT_STOP_VEHICLE] = i
            collided = True
        if hold and sn < 0.0:
            il = i - 1 if i > 0 else n - 1
            p[i] = (p[il] if i > 0 else p[n - 1] + L) - lengths[il]
            if v[i] > v[il]:
                v[i] = v[il]
            sn = 0.0
        s[i] = sn
        if sn < out.out[OUT_MIN_SPACING]:
            out.out[OUT_MIN_SPACING] = sn
        if v[i] < out.out[OUT_MIN_SPEED]:
            out.out[OUT_MIN_SPEED] = v[i]
    out.out[OUT_EVENTS] = n_events
    return collided


@_JIT
def simulate_kernel(state, veh, ctrl, lim, pert, noise, integ, weights, out):
    """Integrate the nonlinear ring with a fixed step and log the trajectory.

    Parameters
    ----------
    state : State
    veh : Vehicles
    ctrl : Controller
    lim : Limits
    pert : Perturbations
    noise : Noise
    integ : Integrator
    weights : Weights
    out : Outputs
        See :mod:`ringsim.sim.groups` for every field, its shape and units.
    """
    p, v, a = state.position, state.velocity, state.acceleration
    n = p.shape[0]
    k_av = veh.av_index.shape[0]
    scheme = integ.scheme
    dt = integ.dt
    n_steps = integ.n_steps

    # Work arrays (allocated once, before the loop).
    s = np.empty(n)
    acc = np.empty(n)
    own = np.empty(n)
    u = np.empty(k_av)
    kx = np.empty(k_av)
    eb_prev = np.zeros(n, dtype=np.bool_)
    forced = np.zeros(n, dtype=np.bool_)
    forced_val = np.zeros(n)
    slot = np.full(n, -1, dtype=np.int64)
    for j in range(k_av):
        slot[veh.av_index[j]] = j
    noise_slot = np.full(n, -1, dtype=np.int64)
    for j in range(noise.vehicle.shape[0]):
        noise_slot[noise.vehicle[j]] = j
    c_w = np.zeros(n)
    c_b = np.zeros(n)
    _law_constants(veh, c_w, c_b)
    lag = np.empty(k_av)
    _lag_factors(veh.tau, dt, scheme != 1, lag)

    # Ring buffer of error states; row (step % n_buf).  The local law needs only the current
    # state.
    feedback = ctrl.kind == CONTROL_FEEDBACK
    delay = ctrl.delay_steps if feedback else 0
    n_buf = delay + 1
    xbuf = np.empty((n_buf, 2 * n))
    if feedback:
        kt = np.empty((2 * n, k_av))
        for j in range(k_av):
            for c in range(2 * n):
                kt[c, j] = ctrl.K[j, c]
    else:
        kt = np.empty((0, k_av))
    no_noise = np.zeros(max(noise.vehicle.shape[0], 1))

    _spacings(p, veh.length, veh.lengths, s)
    o = out.out
    o[OUT_COST] = 0.0
    o[OUT_STATUS] = 0
    o[OUT_STOP_STEP] = -1
    o[OUT_STOP_VEHICLE] = -1
    o[OUT_EVENTS] = 0
    o[OUT_STEPS] = n_steps
    o[OUT_MIN_SPACING] = s[0]
    o[OUT_MIN_SPEED] = v[0]
    o[OUT_COST_WINDOW] = 0.0
    o[OUT_SPREAD_SUM] = 0.0
    o[OUT_MEAN_SUM] = 0.0
    for i in range(n):
        if s[i] < o[OUT_MIN_SPACING]:
            o[OUT_MIN_SPACING] = s[i]
        if v[i] < o[OUT_MIN_SPEED]:
            o[OUT_MIN_SPEED] = v[i]

    cost = 0.0
    cost_window = 0.0
    log_row = 0
    log_count = 0
    # Rows of step k and of step k - delay in the ring buffer, advanced without a modulo (an
    # integer division per step); while k < delay the delayed row is step 0's, which is not
    # overwritten before step delay + 1.
    row = 0
    row_d = 0
    for k in range(n_steps + 1):
        integrate = k < n_steps
        sum_s2, sum_v2, sum_v = _error_state(s, v, veh, xbuf[row])
        if feedback:
            _feedback(xbuf[row_d], kt, kx, u)
        else:
            _local(xbuf[row], ctrl, veh.av_index, u)
        if lim.saturate_commands:
            for j in range(k_av):
                u[j] = _clip(u[j], lim.a_min, lim.a_max)

        _set_forced(pert, k, forced, forced_val, True)
        noise_row = noise.w[k] if integrate and noise.vehicle.shape[0] > 0 else no_noise
        _accelerations(k, integrate, s, v, a, u, veh, lim, c_w, c_b, slot, lag, forced,
                       forced_val, noise_slot, noise_row, eb_prev, acc, own, out)
        _set_forced(pert, k, forced, forced_val, False)

        # Logged after the acceleration rules, so the applied values are logged.
        if log_count == 0:
            _log(log_row, p, v, acc, s, u, out)
            log_row += 1
        log_count += 1
        if log_count == integ.log_every:
            log_count = 0

        if not integrate:
            break
        row = row + 1 if row + 1 < n_buf else 0
        if k >= delay:
            row_d = row_d + 1 if row_d + 1 < n_buf else 0
        step_cost = _step_cost(sum_s2, sum_v2, own, veh.av_index, dt, weights)
        cost += step_cost
        if k >= weights.burn_in:
            cost_window += step_cost
            _window(sum_v2, sum_v, n, veh.v_eq, o)
        _advance(p, v, a, acc, u, veh.av_index, lag, dt, lim.v_max, scheme)

        # Checks on the new state (step k + 1); its spacings are reused by the next step.
        bad = _first_nonfinite(p, v, a)
        if bad >= 0:
            o[OUT_STATUS] = STATUS_NONFINITE
            o[OUT_STOP_STEP] = k + 1
            o[OUT_STOP_VEHICLE] = bad
            o[OUT_STEPS] = k + 1
            break
        collided = _collisions(k + 1, p, v, s, veh.length, veh.lengths,
                               not integ.stop_on_collision, out)
        if collided and integ.stop_on_collision:
            o[OUT_STEPS] = k + 1
            break
    o[OUT_COST] = cost
    o[OUT_COST_WINDOW] = cost_window
