"""Fixed-step integration loop of the nonlinear ring simulation (private).

The only entry point is :func:`simulate_kernel`. It is a numba ``njit`` function that works on
plain arrays: the caller (``ringsim.simulation``) validates every input, builds the parameter
arrays, preallocates the outputs and turns the status codes in ``out`` into results or errors.
The kernel itself validates nothing, draws no random numbers and allocates nothing inside the
time loop. It runs unchanged under ``NUMBA_DISABLE_JIT=1`` (pure Python, same results, much
slower), which is how the tests check the jitted code.

The physics is spec section 7 (``model.md``); the LQ cost is spec section 8.
"""

import math

import numba
import numpy as np

__all__ = ["simulate_kernel", "OUT_SIZE", "STATUS_OK", "STATUS_COLLISION", "STATUS_NONFINITE",
           "EVENT_EMERGENCY_BRAKING", "EVENT_COLLISION"]

#: Length of the ``out`` array.
OUT_SIZE = 8

#: ``out[1]`` values.
STATUS_OK = 0
STATUS_COLLISION = 1
STATUS_NONFINITE = 2

#: ``events[:, 2]`` values.
EVENT_EMERGENCY_BRAKING = 0
EVENT_COLLISION = 1

# error_model="numpy": a division by zero (only reachable from an invalid state, e.g. a zero
# spacing after a collision when the run continues) must give inf/nan, which the non-finite
# check reports, instead of raising ZeroDivisionError from inside the loop. No fastmath: the
# results must be bit-identical to the pure Python run.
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
def simulate_kernel(p, v, a, L, model, hdv_par, role, av_index, ctrl, K, acc_gain,
                    delay_steps, tau, s_eq, v_eq, a_min, a_max, v_max, emergency,
                    saturate_cmd, pert_vehicle, pert_start, pert_stop, pert_acc, dt, n_steps,
                    scheme, log_every, stop_on_collision, gamma_s, gamma_v, gamma_u,
                    log_p, log_v, log_a, log_s, log_u, eb_steps, events, out):
    """Integrate the nonlinear ring with a fixed step and log the trajectory.

    Vehicle index ``i`` (id ``i + 1``) follows index ``i - 1``; index 0 follows ``n - 1``.
    Positions are unwrapped and decrease along the platoon: ``s_i = p[i-1] - p[i]`` and
    ``s_0 = p[n-1] + L - p[0]``; ``sdot_i = v[i-1] - v[i]``.

    Per step ``k`` (state at ``t_k = k dt``): accelerations are computed from the state at
    ``t_k`` (HDV car-following law clipped to [a_min, a_max]; AV actuator state, the command
    coming from the state at step ``k - delay_steps``; then emergency braking; then the
    perturbation, which overrides every other rule), the state is logged when
    ``k % log_every == 0``, the LQ cost is accumulated with the step-``k`` values, and the
    state is advanced to ``t_{k+1}``. The new state is then checked for non-finite values and
    for collisions. The state at ``t_{n_steps}`` is evaluated (accelerations, commands) and
    logged but not integrated, and it does not count towards ``eb_steps``, ``events`` or the
    cost.

    Parameters
    ----------
    p, v, a : ndarray, (n,) float64
        Initial positions [m], speeds [m/s] and acceleration states [m/s^2]; updated in place
        to the final (or stopped) state. For an AV ``a[i]`` is its actuator state (for
        ``tau == 0`` the command); emergency braking or a perturbation at the final state shows
        in ``log_a`` but does not change it. For an HDV the input is ignored and ``a[i]``
        receives the applied acceleration of the last evaluated state.
    L : float
        Ring length [m].
    model : int
        HDV car-following law: 0 = OVM, 1 = IDM.
    hdv_par : ndarray, (n, 6) float64
        Per-vehicle parameters (rows of AVs are ignored). OVM: alpha [1/s], beta [1/s],
        v_max [m/s], s_st [m], s_go [m], unused. IDM: a [m/s^2], b [m/s^2], v0 [m/s], s0 [m],
        T [s], delta [-].
    role : ndarray, (n,) int8
        0 = HDV, 1 = AV. An ``av_index`` entry may have role 0 (a human-driven AV: ``ctrl`` 1,
        zero ``acc_gain``, tau 0): it follows the HDV law of its ``hdv_par`` row and its
        applied acceleration still enters the ``gamma_u`` term of the cost.
    av_index : ndarray, (k,) int64
        Indices of the AVs in increasing order (``k`` may be 0).
    ctrl : int
        AV controller: 0 = global state feedback ``u = -K x(t - tau_d)``; 1 = local ACC
        (undelayed).
    K : ndarray, (k, 2n) float64
        Feedback gain for ``x = [s - s_eq, v - v_eq]`` (used when ``ctrl == 0``).
    acc_gain : ndarray, (k, 3) float64
        ACC gains (used when ``ctrl == 1``): AV ``j`` at index ``i`` commands
        ``u_j = c0 s~_i + c1 v~_i + c2 v~_{i-1}``.
    delay_steps : int
        Communication delay [steps] (``ctrl == 0`` only). While ``k < delay_steps`` the
        delayed state is the state at step 0.
    tau : ndarray, (k,) float64
        Actuator lag per AV [s]; 0 means the applied acceleration is the command.
    s_eq : ndarray, (n,) float64
        Equilibrium spacing per vehicle [m].
    v_eq : float
        Equilibrium speed [m/s].
    a_min, a_max : float
        Acceleration limits [m/s^2] (``a_min < 0 < a_max``).
    v_max : float
        Speed limit [m/s]; speeds are kept in [0, v_max].
    emergency : bool
        Emergency braking on (every vehicle).
    saturate_cmd : bool
        AV commands clipped to [a_min, a_max].
    pert_vehicle, pert_start, pert_stop : ndarray, (m,) int64
        Perturbations: vehicle index and step window ``pert_start <= k < pert_stop``.
    pert_acc : ndarray, (m,) float64
        Forced acceleration [m/s^2] (not clipped). When windows of one vehicle overlap, the
        later entry wins.
    dt : float
        Time step [s].
    n_steps : int
        Number of steps to integrate.
    scheme : int
        0 = ballistic (exact lag), 1 = explicit Euler.
    log_every : int
        Log the steps ``0, log_every, 2 log_every, ...``; row ``r`` holds step
        ``r * log_every``.
    stop_on_collision : bool
        End the run at the first collision.
    gamma_s, gamma_v, gamma_u : float
        LQ-cost weights [1/(m^2 s)], [1/(m^2/s)], [s^3/m^2].
    log_p, log_v, log_a, log_s : ndarray, (n_steps // log_every + 1, n) float64
        Output: position [m], speed [m/s], applied acceleration [m/s^2], spacing [m].
    log_u : ndarray, (n_steps // log_every + 1, k) float64
        Output: AV command [m/s^2] (after saturation, before the lag).
    eb_steps : ndarray, (n,) int64
        Output: number of integrated steps each vehicle spent in emergency braking. A vehicle
        under a perturbation is not braking by the emergency rule (the perturbation overrides).
    events : ndarray, (max_events, 3) int64
        Output rows ``(step, vehicle index, kind)``, in time order. Kind 0: emergency-braking
        onset (rule holds at ``step``, did not at ``step - 1``). Kind 1: collision onset
        (spacing ``<= 0`` at state ``step``, ``> 0`` at ``step - 1``).
    out : ndarray, (8,) float64
        Output scalars:

        - ``[0]`` LQ cost, left Riemann sum over the integrated steps
          ``sum_k dt (gamma_s |s~_k|^2 + gamma_v |v~_k|^2 + gamma_u |a_AV,k|^2)``.
        - ``[1]`` status: 0 ok, 1 collision, 2 non-finite state (2 overrides 1).
        - ``[2]`` step index of the state where the first collision (status 1) or the
          non-finite value (status 2) was found; -1 when status is 0.
        - ``[3]`` vehicle index of that collision / non-finite value; -1 when status is 0.
        - ``[4]`` number of events (may exceed ``max_events``; only the first are stored).
        - ``[5]`` number of steps integrated (``n_steps`` unless the run stopped).
        - ``[6]`` minimum spacing [m] over every state reached (including a collided one).
        - ``[7]`` minimum speed [m/s] over every state reached.

    Notes
    -----
    Log rows written: all ``n_steps // log_every + 1`` when the run completes; when it stops
    after ``m = out[5]`` steps the states ``0 .. m - 1`` were logged, i.e. rows
    ``0 .. (m - 1) // log_every``, and the rows beyond are left untouched. The stopped state
    itself is in ``p, v, a``. After status 2 the state arrays are garbage.
    """
    n = p.shape[0]
    k_av = av_index.shape[0]
    abs_amin = abs(a_min)
    ballistic = scheme == 0

    # Work arrays (allocated once, before the loop).
    s = np.empty(n)
    acc = np.empty(n)
    u = np.empty(k_av)
    kx = np.empty(k_av)
    eb_prev = np.zeros(n, dtype=np.bool_)
    forced = np.zeros(n, dtype=np.bool_)
    forced_val = np.zeros(n)
    slot = np.full(n, -1, dtype=np.int64)
    for j in range(k_av):
        slot[av_index[j]] = j

    # Per-vehicle constants of the car-following laws, so the loop does no divisions for them.
    c_w = np.zeros(n)
    c_b = np.zeros(n)
    for i in range(n):
        if model == 0:
            c_w[i] = math.pi / (hdv_par[i, 4] - hdv_par[i, 3])
            c_b[i] = 0.5 * hdv_par[i, 2]
        else:
            c_b[i] = 2.0 * math.sqrt(hdv_par[i, 0] * hdv_par[i, 1])

    # Actuator factor per AV: ballistic integrates the first-order lag exactly for a command held
    # over the step; Euler uses the explicit update. tau == 0 is flagged by a negative factor.
    lag = np.empty(k_av)
    for j in range(k_av):
        if tau[j] <= 0.0:
            lag[j] = -1.0
        elif ballistic:
            lag[j] = math.exp(-dt / tau[j])
        else:
            lag[j] = dt / tau[j]

    # Ring buffer of error states; row (step % n_buf). ctrl 1 needs only the current state.
    delay = delay_steps if ctrl == 0 else 0
    n_buf = delay + 1
    xbuf = np.empty((n_buf, 2 * n))
    # K transposed so the product runs over contiguous rows with k independent accumulators; the
    # summation order per command stays sequential in the state index.
    if ctrl == 0:
        kt = np.empty((2 * n, k_av))
        for j in range(k_av):
            for c in range(2 * n):
                kt[c, j] = K[j, c]
    else:
        kt = np.empty((0, k_av))

    for i in range(n):
        s[i] = p[i - 1] - p[i] if i > 0 else p[n - 1] + L - p[0]
    min_s = s[0]
    min_v = v[0]
    for i in range(n):
        if s[i] < min_s:
            min_s = s[i]
        if v[i] < min_v:
            min_v = v[i]

    cost = 0.0
    status = 0
    stop_step = -1
    stop_vehicle = -1
    n_events = 0
    max_events = events.shape[0]
    steps_done = n_steps
    log_row = 0
    log_count = 0

    for k in range(n_steps + 1):
        integrate = k < n_steps

        # Error state at t_k (also the LQ-cost terms).
        row = k % n_buf
        sum_s2 = 0.0
        sum_v2 = 0.0
        for i in range(n):
            es = s[i] - s_eq[i]
            ev = v[i] - v_eq
            xbuf[row, i] = es
            xbuf[row, n + i] = ev
            sum_s2 += es * es
            sum_v2 += ev * ev

        if ctrl == 0:
            # Row of step k - delay; while k < delay that is step 0, whose row is not
            # overwritten before step delay + 1.
            kd = k - delay
            if kd < 0:
                kd = 0
            drow = kd % n_buf
            for j in range(k_av):
                kx[j] = 0.0
            for c in range(2 * n):
                xc = xbuf[drow, c]
                for j in range(k_av):
                    kx[j] += kt[c, j] * xc
            for j in range(k_av):
                u[j] = -kx[j]
        else:
            for j in range(k_av):
                i = av_index[j]
                il = i - 1 if i > 0 else n - 1
                u[j] = (acc_gain[j, 0] * xbuf[row, i] + acc_gain[j, 1] * xbuf[row, n + i]
                        + acc_gain[j, 2] * xbuf[row, n + il])
        if saturate_cmd:
            for j in range(k_av):
                u[j] = _clip(u[j], a_min, a_max)

        # Perturbations active at this step (cleared again at the end of the step).
        for e in range(pert_vehicle.shape[0]):
            if pert_start[e] <= k < pert_stop[e]:
                forced[pert_vehicle[e]] = True
                forced_val[pert_vehicle[e]] = pert_acc[e]

        # Applied accelerations from the state at t_k.
        for i in range(n):
            il = i - 1 if i > 0 else n - 1
            si = s[i]
            vi = v[i]
            vl = v[il]
            if role[i] == 0:
                if model == 0:
                    f = _ovm(si, vl - vi, vi, hdv_par[i, 0], hdv_par[i, 1], c_b[i],
                             hdv_par[i, 3], hdv_par[i, 4], c_w[i])
                else:
                    f = _idm(si, vl - vi, vi, hdv_par[i, 0], hdv_par[i, 2], hdv_par[i, 3],
                             hdv_par[i, 4], hdv_par[i, 5], c_b[i])
                ai = _clip(f, a_min, a_max)
            else:
                j = slot[i]
                if lag[j] < 0.0:
                    a[i] = u[j]
                ai = _clip(a[i], a_min, a_max)

            # Overrides. At the final (not integrated) state they show in the log only, so the
            # returned actuator state is the integrated one.
            braking = False
            if forced[i]:
                ai = forced_val[i]
                if role[i] == 1 and integrate:
                    a[i] = ai
            elif emergency and (vi * vi - vl * vl) / (2.0 * si) >= abs_amin:
                braking = True
                ai = a_min
                if role[i] == 1 and integrate:
                    a[i] = ai
            if integrate:
                if braking:
                    eb_steps[i] += 1
                    if not eb_prev[i]:
                        if n_events < max_events:
                            events[n_events, 0] = k
                            events[n_events, 1] = i
                            events[n_events, 2] = 0
                        n_events += 1
                eb_prev[i] = braking
            acc[i] = ai
            if role[i] == 0:
                a[i] = ai

        for e in range(pert_vehicle.shape[0]):
            forced[pert_vehicle[e]] = False

        # Logged after the acceleration rules, so the applied values are logged.
        if log_count == 0:
            for i in range(n):
                log_p[log_row, i] = p[i]
                log_v[log_row, i] = v[i]
                log_a[log_row, i] = acc[i]
                log_s[log_row, i] = s[i]
            for j in range(k_av):
                log_u[log_row, j] = u[j]
            log_row += 1
        log_count += 1
        if log_count == log_every:
            log_count = 0

        if not integrate:
            break

        # LQ cost with the step-k values (left Riemann sum, spec section 8).
        sum_u2 = 0.0
        for j in range(k_av):
            aj = acc[av_index[j]]
            sum_u2 += aj * aj
        cost += dt * (gamma_s * sum_s2 + gamma_v * sum_v2 + gamma_u * sum_u2)

        # The speed clamp changes v only (the logged acceleration is the one used); the
        # ballistic position update uses the clamped speed.
        for i in range(n):
            vi = v[i]
            vn = _clip(vi + acc[i] * dt, 0.0, v_max)
            if ballistic:
                p[i] += (vi + vn) * 0.5 * dt
            else:
                p[i] += vi * dt
            v[i] = vn
        for j in range(k_av):
            i = av_index[j]
            f = lag[j]
            if f < 0.0:
                continue
            if ballistic:
                a[i] = u[j] + (a[i] - u[j]) * f
            else:
                a[i] = a[i] + f * (u[j] - a[i])

        # Checks on the new state (step k + 1); its spacings are reused by the next step.
        bad = -1
        for i in range(n):
            if not (math.isfinite(p[i]) and math.isfinite(v[i]) and math.isfinite(a[i])):
                bad = i
                break
        if bad >= 0:
            status = 2
            stop_step = k + 1
            stop_vehicle = bad
            steps_done = k + 1
            break

        collided = False
        for i in range(n):
            sn = p[i - 1] - p[i] if i > 0 else p[n - 1] + L - p[0]
            if sn <= 0.0 and s[i] > 0.0:
                if n_events < max_events:
                    events[n_events, 0] = k + 1
                    events[n_events, 1] = i
                    events[n_events, 2] = 1
                n_events += 1
                if status == 0:
                    status = 1
                    stop_step = k + 1
                    stop_vehicle = i
                collided = True
            s[i] = sn
            if sn < min_s:
                min_s = sn
            if v[i] < min_v:
                min_v = v[i]
        if collided and stop_on_collision:
            steps_done = k + 1
            break

    out[0] = cost
    out[1] = status
    out[2] = stop_step
    out[3] = stop_vehicle
    out[4] = n_events
    out[5] = steps_done
    out[6] = min_s
    out[7] = min_v
