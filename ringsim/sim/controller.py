"""The AV controller of a scenario: the H2 gain from the design half, a gains file, the ACC
law or human driving (spec §7).

- ``"h2"``: ``K`` designed on the nominal linearisation at v* (:func:`design_ring`,
  :func:`design_gain`), looked up in the design cache of :mod:`ringsim.design.cache`, so
  repeated runs of one formation design it once;
- ``"file"``: ``K`` read from a gains file (checked against n and the AV ids);
- ``"acc"``: the local law of spec §4 with the nominal α1..α3;
- ``"human"``: the AVs drive as nominal HDVs (no lag, no command) but are still reported as
  AVs, and their accelerations still enter the ``uᵀRu`` term of the LQ cost.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import validate
from ..design.acc import acc_law
from ..design.cache import cached_gain
from ..design.ring import MixedRing
from ..errors import DesignError, ParameterError, ScenarioError
from .codes import CONTROL_FEEDBACK, CONTROL_LOCAL
from .scenario import Scenario

__all__ = ["design_ring", "design_gain", "controller_inputs", "ControllerInputs",
           "MAX_H2_RING"]

MAX_H2_RING = 1000
"""Largest ring for which :func:`design_gain` designs the dense H2 gain (minutes beyond)."""


def design_ring(scenario):
    """The nominal linearisation of the scenario's ring at its v* with its AVs.

    Parameters
    ----------
    scenario : Scenario

    Returns
    -------
    MixedRing

    Raises
    ------
    ScenarioError
        The nominal drivers cannot be linearised at v* (naming the keys involved).
    """
    v_eq = scenario.equilibrium.v_eq
    try:
        return MixedRing.from_hdv(scenario.n, scenario.avs, scenario.hdv.nominal_model(),
                                  v_eq=v_eq)
    except ParameterError as exc:
        raise ScenarioError(f"the nominal drivers (hdv.*) linearised at v* = {v_eq:.6g} m/s "
                            f"(ring.v_eq or ring.length) are not physical drivers: "
                            f"{exc}") from None


def design_gain(scenario):
    """H2-optimal gain of the scenario's formation on the nominal linearisation (spec §5).

    Parameters
    ----------
    scenario : Scenario

    Returns
    -------
    CooperativeDesign
        Pass it to :func:`~ringsim.sim.simulation.simulate` as ``gains=`` to use it for other
        runs (simulate also finds it in the design cache by itself).
    """
    if not isinstance(scenario, Scenario):
        raise ParameterError(f"scenario must be a Scenario, got {type(scenario).__name__}")
    if scenario.n > MAX_H2_RING:
        raise ScenarioError(f"av.controller = \"h2\" solves a Riccati equation of size 2n - 1 "
                            f"= {2 * scenario.n - 1}; ring.vehicles = {scenario.n} is beyond "
                            f"{MAX_H2_RING}: use av.controller = \"acc\" (local, any size)")
    ring = design_ring(scenario)
    try:
        return cached_gain(ring, scenario.av.gamma)
    except DesignError as exc:
        raise ScenarioError(f"the H2 design of the scenario (av.ids {list(scenario.avs)}, "
                            f"av.gamma {list(scenario.av.gamma)}, the nominal drivers hdv.* at "
                            f"v* = {scenario.equilibrium.v_eq:.6g} m/s) failed: {exc}") from None


def _gain_matrix(scenario, gains):
    """``K`` (k, 2n) from ``gains`` (design, gains file or array) or from the scenario."""
    n, avs = scenario.n, scenario.avs
    if gains is None and scenario.av.controller == "h2":
        return design_gain(scenario).K
    if gains is None:
        from ..design.gainsfile import read_gains  # h5py: imported only when a file is read

        g = read_gains(scenario.av.gains_file)
        where, error = f"av.gains_file = {scenario.av.gains_file}", ScenarioError
        K, for_n, for_avs = g.K, g.n, tuple(g.avs)
    else:
        where, error = "gains", ParameterError
        if hasattr(gains, "ring") and hasattr(gains, "K"):  # a CooperativeDesign
            K, for_n, for_avs = gains.K, gains.ring.n, tuple(gains.ring.avs)
        elif hasattr(gains, "avs") and hasattr(gains, "K"):  # a Gains read from a file
            K, for_n, for_avs = gains.K, gains.n, tuple(gains.avs)
        elif isinstance(gains, (np.ndarray, list, tuple)):
            K, for_n, for_avs = gains, n, avs
        else:
            raise ParameterError(f"gains must be a CooperativeDesign, a Gains read from a "
                                 f"gains file or a (k, 2n) array, got "
                                 f"{type(gains).__name__}")
    if (for_n, for_avs) != (n, avs):
        raise error(f"{where} is for n = {for_n} with AVs {list(for_avs)}; the scenario has "
                    f"n = {n} with AVs {list(avs)}")
    return validate.real_array(f"{where}: K", K, shape=(len(avs), 2 * n), error=error)


@dataclass(frozen=True, eq=False)
class ControllerInputs:
    """What the kernel needs of the controller.

    Attributes
    ----------
    kind : int
        ``CONTROL_FEEDBACK`` or ``CONTROL_LOCAL`` (:mod:`ringsim.sim.codes`).
    K : ndarray, shape (k, 2n)
        Feedback gain (zeros for the local laws).
    acc_gain : ndarray, shape (k, 3)
        Local-law coefficients ``(c_s, c_v, c_leader)`` (zeros for human driving).
    """

    kind: int
    K: np.ndarray
    acc_gain: np.ndarray


def controller_inputs(scenario, gains=None):
    """The kernel's controller inputs for ``scenario`` (see the module docstring).

    Parameters
    ----------
    scenario : Scenario
    gains : CooperativeDesign, Gains or ndarray (k, 2n), optional
        Gain to use instead of designing (``"h2"``) or reading it (``"file"``).

    Returns
    -------
    ControllerInputs
    """
    k, n, controller = scenario.k, scenario.n, scenario.av.controller
    if gains is not None and controller not in ("h2", "file"):
        raise ParameterError(f"gains= is only used by the h2 and file controllers, not "
                             f"{controller!r}")
    if controller in ("h2", "file"):
        K = np.array(_gain_matrix(scenario, gains), dtype=float, order="C")  # writable copy
        return ControllerInputs(kind=CONTROL_FEEDBACK, K=K, acc_gain=np.zeros((k, 3)))
    acc = np.zeros((k, 3))
    if controller == "acc":
        c = scenario.hdv.nominal_model().linear_coefficients(v_eq=scenario.equilibrium.v_eq)
        acc[:] = acc_law(c.alpha1, c.alpha2, c.alpha3, scenario.av.ks, scenario.av.kv)
    # "human": zero local gains and no lag; the vehicles drive by their HDV rows (role 0).
    return ControllerInputs(kind=CONTROL_LOCAL, K=np.zeros((k, 2 * n)), acc_gain=acc)
