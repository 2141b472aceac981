"""The layout of the run file (format ``ringsim-run``, version 2): every attribute, dataset
and group, with its dimensions, units, type and meaning.

:func:`ringsim.sim.runfile.write_run` takes the units, dimensions and descriptions it writes
from this table, the readers check against it, and the user guide's table of the format is
generated from it, so the three cannot drift apart.
"""

from ..io.hdf5 import COMMON_ATTRIBUTES, FileItem

__all__ = ["LAYOUT", "ITEMS", "METRIC_ITEMS", "HDV_PARAMETER"]

_A, _D, _G = "attribute", "dataset", "group"

#: The metrics group: scalar datasets.
METRIC_ITEMS = (
    FileItem("metrics/settling_time", _D, (), "s", "float64", "settling time after the first "
             "perturbation (NaN: not settled or, under noise, not applicable)"),
    FileItem("metrics/settled", _D, (), "1", "int8", "1 if the ring is back in its band "
             "(speed spread and mean speed) before the horizon"),
    FileItem("metrics/settling_applicable", _D, (), "1", "int8", "0 under noise"),
    FileItem("metrics/lq_cost", _D, (), "1", "float64", "LQ cost, every integration step"),
    FileItem("metrics/lq_cost_rate", _D, (), "1/s", "float64", "LQ cost after the burn-in per "
             "second"),
    FileItem("metrics/speed_std", _D, (), "m/s", "float64", "time average after the burn-in "
             "of the standard deviation of the speeds"),
    FileItem("metrics/mean_speed", _D, (), "m/s", "float64", "time average after the burn-in "
             "of the mean speed"),
    FileItem("metrics/min_spacing", _D, (), "m", "float64", "smallest gap of any state reached "
             "(with stop_on_collision the collided state, which is not logged)"),
    FileItem("metrics/min_speed", _D, (), "m/s", "float64", "smallest speed"),
    FileItem("metrics/final_mean_speed", _D, (), "m/s", "float64", "mean speed of the last "
             "logged state"),
    FileItem("metrics/emergency_braking_steps", _D, (), "1", "int64", "steps in emergency "
             "braking, all vehicles"),
    FileItem("metrics/collided", _D, (), "1", "int8", "1 if a collision happened"),
    FileItem("metrics/events", _D, (), "1", "int64", "events (may exceed the rows stored)"),
    FileItem("metrics/steps", _D, (), "1", "int64", "integration steps done"),
    FileItem("metrics/settling_band", _D, (), "m/s", "float64", "speed band θ of the settling "
             "time"),
    FileItem("metrics/settling_start", _D, (), "s", "float64", "t0 of the settling time: the "
             "start of the first perturbation"),
    FileItem("metrics/burn_in", _D, (), "s", "float64", "start of the window of the cost rate "
             "and speed statistics"),
)

#: A per-vehicle driver parameter, ``hdv_<param>`` (``hdv_alpha``, ``hdv_v0``, …).
HDV_PARAMETER = FileItem("hdv_<param>", _D, ("vehicle",), "model units", "float64",
                         "drawn car-following parameter of each vehicle (NaN at controlled "
                         "AVs, nominal at human-driven AVs)")

#: Every item of the run file, in the order it is written.
LAYOUT = COMMON_ATTRIBUTES + (
    FileItem("scenario", _A, (), "1", "string", "the full scenario as TOML text (reproduces "
             "the run)"),
    FileItem("seed", _A, (), "1", "int64", "seed of the drawn drivers (hdv.seed)"),
    FileItem("seeds", _A, (), "1", "json", "the seed of every random stream"),
    FileItem("n", _A, (), "1", "int64", "number of vehicles"),
    FileItem("avs", _A, (), "1", "int64[]", "AV ids"),
    FileItem("formation", _A, (), "1", "string", "uniform | platoon | abnormal | none"),
    FileItem("formation_method", _A, (), "1", "string", "how the AV ids were chosen: ids, "
             "uniform, platoon, random, or the search exhaustive | greedy"),
    FileItem("formation_J", _A, (), "s^3/m^2", "float64", "J2 of a searched formation (NaN "
             "otherwise)"),
    FileItem("controller", _A, (), "1", "string", "h2 | acc | human | file"),
    FileItem("status", _A, (), "1", "string", "ok | collided"),
    FileItem("message", _A, (), "1", "string", "how the run ended, in words"),
    FileItem("v_eq", _A, (), "m/s", "float64", "equilibrium speed v*"),
    FileItem("length", _A, (), "m", "float64", "ring length L (vehicles included)"),
    FileItem("time", _D, ("time",), "s", "float64", "logged time (dimension scale)"),
    FileItem("vehicle", _D, ("vehicle",), "1", "int64", "vehicle id 1..n (dimension scale)"),
    FileItem("av", _D, ("av",), "1", "int64", "AV id (dimension scale: rows of K, columns of "
             "command)"),
    FileItem("position", _D, ("time", "vehicle"), "m", "float64", "unwrapped position of the "
             "front, decreasing along the ring"),
    FileItem("velocity", _D, ("time", "vehicle"), "m/s", "float64", "speed"),
    FileItem("acceleration", _D, ("time", "vehicle"), "m/s^2", "float64", "applied "
             "acceleration"),
    FileItem("spacing", _D, ("time", "vehicle"), "m", "float64", "gap to the leader's rear "
             "bumper (vehicle i follows i - 1)"),
    FileItem("command", _D, ("time", "av"), "m/s^2", "float64", "AV command u after "
             "saturation, before the actuator lag (NaN for controller human)"),
    FileItem("is_av", _D, ("vehicle",), "1", "int8", "1 for AVs, 0 for HDVs"),
    FileItem("s_eq", _D, ("vehicle",), "m", "float64", "equilibrium gap"),
    FileItem("vehicle_length", _D, ("vehicle",), "m", "float64", "vehicle length (0: point "
             "masses)"),
    HDV_PARAMETER,
    FileItem("tau", _D, ("av",), "s", "float64", "actuator lag (NaN for controller human)"),
    FileItem("emergency_braking_steps", _D, ("vehicle",), "1", "int64", "integration steps in "
             "emergency braking"),
    FileItem("state", _D, ("state",), "1", "int64", "state index 1..2n: spacing errors of "
             "vehicles 1..n, then speed errors (dimension scale)", "controller h2 or file"),
    FileItem("K", _D, ("av", "state"), "1/s^2 (spacing columns), 1/s (speed columns)",
             "float64", "gain of u = -K x(t - delay)", "controller h2 or file"),
    FileItem("acc_gain_spacing", _D, ("av",), "1/s^2", "float64", "ACC law coefficient c_s of "
             "u = c_s s~_i + c_v v~_i + c_l v~_(i-1)", "controller acc"),
    FileItem("acc_gain_speed", _D, ("av",), "1/s", "float64", "ACC law coefficient c_v",
             "controller acc"),
    FileItem("acc_gain_leader_speed", _D, ("av",), "1/s", "float64", "ACC law coefficient "
             "c_l", "controller acc"),
    FileItem("event", _D, ("event",), "1", "int64", "event number (dimension scale)"),
    FileItem("event_step", _D, ("event",), "1", "int64", "integration step of the event"),
    FileItem("event_time", _D, ("event",), "s", "float64", "time of the event"),
    FileItem("event_vehicle", _D, ("event",), "1", "int64", "vehicle id"),
    FileItem("event_kind", _D, ("event",), "1", "int8", "0 emergency-braking onset, "
             "1 collision onset (flag_values, flag_meanings)"),
    FileItem("metrics", _G, (), "1", "", "the scalar metrics"),
) + METRIC_ITEMS

#: The items by name.
ITEMS = {item.name: item for item in LAYOUT}
