"""Codes the kernel writes and the Python side reads: run status, event kinds, the ``out``
vector (the one place they are defined; the kernel reads them as compile-time constants)."""

__all__ = ["STATUS_OK", "STATUS_COLLISION", "STATUS_NONFINITE", "STATUS_NAMES",
           "EVENT_EMERGENCY_BRAKING", "EVENT_COLLISION", "EVENT_KINDS", "OUT_COST",
           "OUT_STATUS", "OUT_STOP_STEP", "OUT_STOP_VEHICLE", "OUT_EVENTS", "OUT_STEPS",
           "OUT_MIN_SPACING", "OUT_MIN_SPEED", "OUT_COST_WINDOW", "OUT_SPREAD_SUM",
           "OUT_MEAN_SUM", "OUT_SIZE", "SCHEME_CODES", "MODEL_CODES",
           "CONTROL_FEEDBACK", "CONTROL_LOCAL"]

#: ``out[OUT_STATUS]`` values.
STATUS_OK = 0
STATUS_COLLISION = 1
STATUS_NONFINITE = 2
#: Run status names by code (a non-finite state is raised, never returned).
STATUS_NAMES = ("ok", "collided", "nonfinite")

#: ``events[:, 2]`` values, and their names (the ``event_kind`` flags of the run file).
EVENT_EMERGENCY_BRAKING = 0
EVENT_COLLISION = 1
EVENT_KINDS = ("emergency_braking", "collision")

#: Entries of the kernel's ``out`` vector.
OUT_COST = 0          # LQ cost, left Riemann sum over the integrated steps
OUT_STATUS = 1        # a STATUS_* code
OUT_STOP_STEP = 2     # step of the first collision / the non-finite state; -1 if ok
OUT_STOP_VEHICLE = 3  # vehicle index of it; -1 if ok
OUT_EVENTS = 4        # number of events (may exceed the rows stored)
OUT_STEPS = 5         # steps integrated
OUT_MIN_SPACING = 6   # smallest spacing over every state reached [m]
OUT_MIN_SPEED = 7     # smallest speed over every state reached [m/s]
OUT_COST_WINDOW = 8   # LQ cost accumulated over the steps k >= burn_in
OUT_SPREAD_SUM = 9    # sum over those steps of the standard deviation of the speeds [m/s]
OUT_MEAN_SUM = 10     # sum over those steps of the mean speed [m/s]
OUT_SIZE = 11

#: Integration schemes and HDV laws by name.
SCHEME_CODES = {"ballistic": 0, "euler": 1, "semi-implicit": 2}
MODEL_CODES = {"ovm": 0, "idm": 1}

#: AV controller kinds of the kernel: global delayed feedback ``u = -K x(t - τd)``, or the
#: local undelayed law ``u = c_s s~_i + c_v v~_i + c_l v~_(i-1)`` (ACC; zero for "human").
CONTROL_FEEDBACK = 0
CONTROL_LOCAL = 1
