"""The kernel's inputs, as named groups (namedtuples built by keyword).

:func:`ringsim.sim._kernel.simulate_kernel` takes one of each, in the order of :data:`ORDER`;
:func:`ringsim.sim.prepare.prepare` builds them from a scenario.  Grouping by name means no
argument can be swapped or shifted silently (a test of every key of a scenario checks that
each reaches the kernel: ``tests/test_wiring.py``).  This module is plain Python, so building
the inputs does not load numba.
"""

from collections import namedtuple

__all__ = ["State", "Vehicles", "Controller", "Limits", "Perturbations", "Noise", "Integrator",
           "Weights", "Outputs", "ORDER"]

#: Initial positions [m], speeds [m/s], acceleration states [m/s^2], (n,) float64, updated in
#: place to the final state.  An AV's ``acceleration`` is its actuator state; an HDV's input is
#: ignored and receives the applied acceleration of the last evaluated state.
State = namedtuple("State", ["position", "velocity", "acceleration"])

#: The ring and its vehicles.
#: ``length`` L [m]; ``lengths`` (n,) vehicle lengths [m] (a spacing is the gap to the
#: leader's rear: ``s_i = p[i-1] - p[i] - lengths[i-1]``); ``model`` HDV law (0 OVM, 1 IDM); ``hdv_par`` (n, 6) per-vehicle
#: parameters (OVM: alpha, beta, v_max, s_st, s_go, -; IDM: a, b, v0, s0, T, delta; rows of
#: controlled AVs ignored); ``role`` (n,) int8, 0 HDV / 1 AV (a human-driven AV has role 0 but
#: is in ``av_index``); ``av_index`` (k,) int64, increasing; ``tau`` (k,) actuator lag per AV
#: [s] (0: the applied acceleration is the command); ``s_eq`` (n,) equilibrium spacing [m];
#: ``v_eq`` equilibrium speed [m/s].
Vehicles = namedtuple("Vehicles", ["length", "lengths", "model", "hdv_par", "role",
                                   "av_index", "tau", "s_eq", "v_eq"])

#: The AV controller.  ``kind`` 0: ``u = -K x(t - delay_steps dt)`` with ``K`` (k, 2n) for
#: ``x = [s - s_eq, v - v_eq]`` (while ``k < delay_steps`` the delayed state is the state at
#: step 0); ``kind`` 1: the local law ``u_j = c0 s~_i + c1 v~_i + c2 v~_(i-1)`` with
#: ``acc_gain`` (k, 3), undelayed.
Controller = namedtuple("Controller", ["kind", "K", "acc_gain", "delay_steps"])

#: Saturations [m/s^2], [m/s] and the two switches of spec section 7.
Limits = namedtuple("Limits", ["a_min", "a_max", "v_max", "emergency_braking",
                               "saturate_commands"])

#: Forced accelerations: vehicle index, step window ``start <= k < stop`` (int64 arrays) and
#: the acceleration [m/s^2] (not clipped; of overlapping windows of a vehicle the later wins).
Perturbations = namedtuple("Perturbations", ["vehicle", "start", "stop", "accel"])

#: Acceleration noise: vehicle indices (m,) int64 and the pre-drawn, pre-scaled samples
#: ``w`` (n_steps, m) [m/s^2] added to their accelerations at each integrated step.
Noise = namedtuple("Noise", ["vehicle", "w"])

#: ``dt`` [s]; ``n_steps`` to integrate; ``scheme`` 0 ballistic (exact lag, trapezoidal
#: positions), 1 explicit Euler (``p += v_k dt``, Euler lag), 2 semi-implicit (exact lag,
#: ``p += v_(k+1) dt``, SUMO's default); ``log_every`` steps between logged states;
#: ``stop_on_collision`` end the run at the first collision (else the collided vehicle is held
#: at zero spacing behind its leader, at no more than its leader's speed).
Integrator = namedtuple("Integrator", ["dt", "n_steps", "scheme", "log_every",
                                       "stop_on_collision"])

#: LQ-cost weights ``(γs, γv, γu)`` [1/(m^2 s)], [1/(m^2/s)], [s^3/m^2], and ``burn_in``, the
#: first step of the window of the persistent-disturbance metrics (cost, speed spread and mean
#: speed accumulated over the integrated steps ``k >= burn_in``).
Weights = namedtuple("Weights", ["gamma_s", "gamma_v", "gamma_u", "burn_in"])

#: Preallocated outputs.  ``position, velocity, acceleration, spacing`` (n_log, n) and
#: ``command`` (n_log, k): row ``r`` holds step ``r * log_every`` (applied accelerations,
#: commands after saturation and before the lag); ``eb_steps`` (n,) int64 steps in emergency
#: braking (a vehicle under a perturbation is not braking by the rule); ``events``
#: (max_events, 3) int64 rows ``(step, vehicle, kind)`` in time order (kind 0: emergency
#: braking onset; kind 1: collision onset, spacing <= 0 at ``step`` and > 0 at ``step - 1``);
#: ``out`` (11,) float64, the scalars indexed by the ``OUT_*`` codes of ``codes.py`` (the cost is
#: the left Riemann sum ``sum_k dt (γs|s~_k|^2 + γv|v~_k|^2 + γu|a_AV,k|^2)``, ``a_AV`` without
#: the noise).  When a run stops after ``m`` steps, rows ``0 .. (m - 1) // log_every`` were
#: written; the rest are untouched.  After a non-finite state the state arrays are garbage.
Outputs = namedtuple("Outputs", ["position", "velocity", "acceleration", "spacing",
                                 "command", "eb_steps", "events", "out"])


#: Argument order of the kernel: field names of ``ringsim.sim.prepare.Prepared.groups``.
ORDER = ("state", "veh", "ctrl", "lim", "pert", "noise", "integ", "weights", "out")
