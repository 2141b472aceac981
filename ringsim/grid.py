"""Parameter studies of formations (spec §9): best and worst formation over an OVM grid, and
uniform vs platoon against the ring size; HDF5 writers and readers.

Both studies split into independent tasks that run in-process (``workers=1``) or in a
:class:`~concurrent.futures.ProcessPoolExecutor`; every task's result is placed by its index,
so the output does not depend on ``workers`` or on completion order.
"""

from __future__ import annotations

import contextlib
import math
import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass

import h5py
import numpy as np
from tqdm import tqdm

from ._h5util import add_dataset, as_str, atomic_h5, open_checked, write_root_attrs
from .carfollow import OVM
from .errors import FormationError, ParameterError
from .formation import _check_k, classify, platoon, rotation_classes, uniform
from .studies import GREEDY_THRESHOLD, SetFunction, _mask_of

__all__ = ["FormationGrid", "formation_grid", "write_formation_grid", "read_formation_grid",
           "SizeStudy", "size_study", "write_size_study", "read_size_study", "KINDS"]

GRID_FORMAT = "ringsim-formation-grid"
SIZE_FORMAT = "ringsim-size-study"
FORMAT_VERSION = 1
KINDS = ("platoon", "uniform", "abnormal")
J_UNITS = "s^3/m^2"
_J_LONG = ("J = -(squared H2 norm) from the acceleration disturbance to the weighted output "
           "(larger is better)")


def _axis(name, values):
    try:
        arr = np.asarray(values, dtype=float).ravel()
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a list of numbers, got {values!r}") from None
    if arr.size == 0:
        raise ParameterError(f"the {name} grid is empty; give at least one value")
    if not np.isfinite(arr).all():
        raise ParameterError(f"the {name} grid must be finite, got {values!r}")
    if np.unique(arr).size != arr.size:
        raise ParameterError(f"the {name} grid repeats a value: {arr.tolist()}")
    return arr


def _check_workers(workers):
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise ParameterError(f"workers must be an integer >= 1, got {workers!r}")
    return int(workers)


_BLAS_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


@contextlib.contextmanager
def _single_threaded_blas():
    """Environment for spawned workers: one BLAS thread each.

    The tasks are many small dense solves; with every worker running a multi-threaded BLAS
    the threads outnumber the cores and spin against each other (a grid ran several times
    slower than serial).  Spawned children read these variables when they import numpy.
    """
    saved = {k: os.environ.get(k) for k in _BLAS_THREAD_VARS}
    os.environ.update({k: "1" for k in _BLAS_THREAD_VARS})
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _run_tasks(func, tasks, workers, progress, desc):
    """``[func(*t) for t in tasks]``, in parallel if ``workers > 1``, results in task order."""
    out = [None] * len(tasks)
    with tqdm(total=len(tasks), desc=desc, disable=not progress, leave=False) as bar:
        if workers == 1 or len(tasks) == 1:
            for i, t in enumerate(tasks):
                out[i] = func(*t)
                bar.update()
        else:
            ctx = multiprocessing.get_context("spawn")
            with _single_threaded_blas(), ProcessPoolExecutor(
                    max_workers=min(workers, len(tasks)), mp_context=ctx) as ex:
                futures = {ex.submit(func, *t): i for i, t in enumerate(tasks)}
                for fut in as_completed(futures):
                    out[futures[fut]] = fut.result()
                    bar.update()
    return out


def _objective_inputs(objective, gamma, ks, kv):
    """Validate the objective once, before any task starts (dummy stable drivers)."""
    f = SetFunction(2, 1.0, 2.0, 1.0, objective=objective, gamma=gamma, ks=ks, kv=kv)
    return f.objective, f.gamma, f.ks, f.kv


# -- OVM grid --------------------------------------------------------------------------------
@dataclass(frozen=True)
class FormationGrid:
    """Best and worst formation at every point of an OVM ``(α, β, s*)`` grid.

    Attributes
    ----------
    alpha, beta : ndarray, shape (na,), (nb,)
        OVM sensitivities [1/s].
    s_eq : ndarray, shape (ns,)
        Equilibrium spacings [m].
    classes : tuple of tuple of int
        Rotation-class representatives (C of them), lexicographic.
    J : ndarray, shape (na, nb, ns, C)
        Objective of every class at every grid point [s³/m²]; NaN where undefined.
    xi : ndarray, shape (na, nb, ns)
        OVM string-stability index ``α + 2β − 2V'(s*)`` [1/s].
    alpha1, alpha2, alpha3 : ndarray, shape (na, nb, ns)
        Linear coefficients [1/s², 1/s, 1/s].
    inputs : dict
        ``n``, ``k``, objective, gamma (and ks, kv for J1), OVM ``v_max``, ``s_st``, ``s_go``.
    """

    alpha: np.ndarray
    beta: np.ndarray
    s_eq: np.ndarray
    classes: tuple
    J: np.ndarray
    xi: np.ndarray
    alpha1: np.ndarray
    alpha2: np.ndarray
    alpha3: np.ndarray
    inputs: dict

    @property
    def kinds(self):
        """Kind of each class (``"platoon"``, ``"uniform"``, ``"abnormal"``)."""
        return tuple(classify(self.inputs["n"], c) for c in self.classes)

    def _extreme(self, which):
        if which not in ("best", "worst"):
            raise ParameterError(f"which must be 'best' or 'worst', got {which!r}")
        J = np.where(np.isnan(self.J), -np.inf if which == "best" else np.inf, self.J)
        idx = J.argmax(axis=-1) if which == "best" else J.argmin(axis=-1)
        return np.where(np.isnan(self.J).all(axis=-1), -1, idx)

    @property
    def best(self):
        """Index into :attr:`classes` of the best class, ``(na, nb, ns)``; −1 if undefined."""
        return self._extreme("best")

    @property
    def worst(self):
        """Index of the worst class, ``(na, nb, ns)``; −1 if undefined."""
        return self._extreme("worst")

    def extreme_J(self, which):
        """J of the best or worst class ``(na, nb, ns)`` [s³/m²] (NaN if undefined)."""
        idx = self._extreme(which)
        J = np.take_along_axis(self.J, np.maximum(idx, 0)[..., None], axis=-1)[..., 0]
        return np.where(idx < 0, np.nan, J)

    def extreme_kinds(self, which):
        """Kind of the best or worst class per point ``(na, nb, ns)`` (``"undefined"`` if none)."""
        kinds = np.array(self.kinds + ("undefined",), dtype=object)
        return kinds[self._extreme(which)]

    def kind_counts(self, which):
        """``{kind: count}`` of the best or worst class over the grid."""
        kinds = self.extreme_kinds(which)
        counts = {kind: int((kinds == kind).sum()) for kind in KINDS}
        if (kinds == "undefined").any():
            counts["undefined"] = int((kinds == "undefined").sum())
        return counts

    def kind_shares(self, which):
        """``{kind: share}`` (fractions summing to 1) of the best or worst class."""
        counts = self.kind_counts(which)
        total = sum(counts.values())
        return {kind: c / total for kind, c in counts.items()}


def _grid_task(n, k, masks, alpha, beta, s_eqs, ovm, func_kw):
    """J of every class for one ``(α, β)`` and every ``s*``: ``(J (ns, C), coeffs (ns, 3))``."""
    model = OVM(alpha=alpha, beta=beta, **ovm)
    J = np.empty((len(s_eqs), len(masks)))
    coeffs = np.empty((len(s_eqs), 3))
    for l, s in enumerate(s_eqs):
        coeffs[l] = model.linear_coefficients(s_eq=float(s)).as_tuple()
        f = SetFunction(n, *coeffs[l], **func_kw)
        J[l] = [f._value(m)[0] for m in masks]
    return J, coeffs


def formation_grid(n, k, alphas, betas, s_eqs, gamma=None, objective="J2", ks=None, kv=None,
                   v_max=30.0, s_st=5.0, s_go=35.0, workers=1, progress=False):
    """Best and worst formation over an OVM grid, linearised at ``s*`` (spec §9).

    Parameters
    ----------
    n, k : int
        Ring size and number of AVs (every rotation class is evaluated).
    alphas, betas : sequence of float
        OVM ``α`` and ``β`` values [1/s].
    s_eqs : sequence of float
        Equilibrium spacings ``s*`` [m], inside ``(s_st, s_go)``.
    gamma, objective, ks, kv
        As for :class:`~ringsim.studies.SetFunction`.
    v_max, s_st, s_go : float
        Nominal OVM parameters [m/s, m, m].
    workers : int
        Processes (1: in this process).  The result does not depend on it.
    progress : bool
        Show a tqdm bar on stderr.

    Returns
    -------
    FormationGrid
    """
    SetFunction(n, 1.0, 2.0, 1.0)  # validates n with stand-in drivers
    k = _check_k(n, k)
    alphas, betas, s_eqs = _axis("alpha", alphas), _axis("beta", betas), _axis("s_eq", s_eqs)
    workers = _check_workers(workers)
    ovm = {"v_max": v_max, "s_st": s_st, "s_go": s_go}
    for a in alphas:  # fail on bad physics before starting any process
        for b in betas:
            OVM(alpha=a, beta=b, **ovm).linear_coefficients(s_eq=s_eqs)
    objective, gamma, ks, kv = _objective_inputs(objective, gamma, ks, kv)
    if math.comb(n - 1, k - 1) > GREEDY_THRESHOLD:
        raise FormationError(f"the grid evaluates every rotation class; C({n - 1}, {k - 1}) "
                             f"subsets is above {GREEDY_THRESHOLD}")
    classes = tuple(rotation_classes(n, k))
    masks = [_mask_of(n, c) for c in classes]
    func_kw = {"objective": objective, "gamma": gamma, "ks": ks, "kv": kv}
    tasks = [(n, k, masks, float(a), float(b), s_eqs, ovm, func_kw) for a in alphas for b in betas]
    results = _run_tasks(_grid_task, tasks, workers, progress, "formation grid")
    shape = (alphas.size, betas.size, s_eqs.size)
    J = np.stack([r[0] for r in results]).reshape(shape + (len(classes),))
    coeffs = np.stack([r[1] for r in results]).reshape(shape + (3,))
    xi = np.stack([OVM(alpha=a, beta=b, **ovm).string_stability_index(s_eq=s_eqs)
                   for a in alphas for b in betas]).reshape(shape)
    inputs = {"n": int(n), "k": k, "objective": objective, "gamma": list(gamma),
              "v_max": float(v_max), "s_st": float(s_st), "s_go": float(s_go)}
    if objective == "J1":
        inputs.update(ks=ks, kv=kv)
    return FormationGrid(alpha=alphas, beta=betas, s_eq=s_eqs, classes=classes, J=J, xi=xi,
                         alpha1=coeffs[..., 0], alpha2=coeffs[..., 1], alpha3=coeffs[..., 2],
                         inputs=inputs)


def _root_inputs(inputs):
    return {k: np.asarray(v) if isinstance(v, list) else v for k, v in inputs.items()}


def _read_inputs(f):
    out = {}
    for key, v in f.attrs.items():
        if key in ("format", "format_version", "software", "software_version", "created"):
            continue
        if isinstance(v, (bytes, str)):
            out[key] = as_str(v)
        elif isinstance(v, np.ndarray):
            out[key] = v.tolist()
        elif isinstance(v, np.integer):
            out[key] = int(v)
        elif isinstance(v, np.floating):
            out[key] = float(v)
        else:
            out[key] = v
    return out


def write_formation_grid(path, grid, force=False):
    """Write a :class:`FormationGrid` to ``path`` (HDF5 format ``ringsim-formation-grid``).

    The axes ``alpha``, ``beta``, ``s_eq``, ``class`` and ``av_slot`` are dimension scales;
    every dataset has a ``units`` attribute; the inputs are root attributes.
    """
    if not isinstance(grid, FormationGrid):
        raise ParameterError(f"grid must be a FormationGrid, got {type(grid).__name__}")
    k = grid.inputs["k"]
    axes = ("alpha", "beta", "s_eq")
    strs = h5py.string_dtype()
    with atomic_h5(path, force=force) as f:
        write_root_attrs(f, GRID_FORMAT, FORMAT_VERSION, hdv="ovm", **_root_inputs(grid.inputs))
        add_dataset(f, "alpha", grid.alpha, "1/s", description="OVM alpha")
        add_dataset(f, "beta", grid.beta, "1/s", description="OVM beta")
        add_dataset(f, "s_eq", grid.s_eq, "m", description="equilibrium spacing s*")
        add_dataset(f, "class", np.arange(len(grid.classes), dtype=np.int64), "1",
                    description="rotation-class index")
        add_dataset(f, "av_slot", np.arange(1, k + 1, dtype=np.int64), "1",
                    description="position of an AV id within a class representative")
        for name in (*axes, "class", "av_slot"):
            f[name].make_scale(name)
        add_dataset(f, "class_avs", np.asarray(grid.classes, dtype=np.int64), "1",
                    dims=("class", "av_slot"), description="AV ids (1-based) of each class")
        add_dataset(f, "class_kind", np.array(grid.kinds, dtype=object), "1", dims=("class",),
                    dtype=strs, description="platoon, uniform or abnormal")
        add_dataset(f, "J", grid.J, J_UNITS, dims=(*axes, "class"), description=_J_LONG)
        for which in ("best", "worst"):
            add_dataset(f, f"{which}_class", grid._extreme(which), "1", dims=axes,
                        description=f"index of the {which} class (-1: undefined)")
            add_dataset(f, f"{which}_kind", grid.extreme_kinds(which).astype(object), "1",
                        dims=axes, dtype=strs, description=f"kind of the {which} class")
            add_dataset(f, f"J_{which}", grid.extreme_J(which), J_UNITS, dims=axes,
                        description=f"J of the {which} class")
        add_dataset(f, "xi", grid.xi, "1/s", dims=axes,
                    description="OVM string-stability index alpha + 2 beta - 2 V'(s*)")
        for name, units in (("alpha1", "1/s^2"), ("alpha2", "1/s"), ("alpha3", "1/s")):
            add_dataset(f, name, getattr(grid, name), units, dims=axes,
                        description=f"linear coefficient {name}")




def read_formation_grid(path):
    """Read a file written by :func:`write_formation_grid` into a :class:`FormationGrid`."""
    with open_checked(path, GRID_FORMAT, "formation-grid file") as f:
        inputs = _read_inputs(f)
        inputs.pop("hdv", None)
        return FormationGrid(
            alpha=f["alpha"][()], beta=f["beta"][()], s_eq=f["s_eq"][()],
            classes=tuple(tuple(int(i) for i in row) for row in f["class_avs"][()]),
            J=f["J"][()], xi=f["xi"][()], alpha1=f["alpha1"][()], alpha2=f["alpha2"][()],
            alpha3=f["alpha3"][()], inputs=inputs)


# -- ring size study -------------------------------------------------------------------------
@dataclass(frozen=True)
class SizeStudy:
    """J of the uniform and the platoon formation against the ring size.

    Attributes
    ----------
    k_values : ndarray of int, shape (nk,)
    sizes : ndarray of int, shape (nn,)
    J_uniform, J_platoon : ndarray, shape (nk, nn)
        [s³/m²]; NaN where undefined.
    inputs : dict
        Drivers, objective, gamma (and ks, kv for J1).
    """

    k_values: np.ndarray
    sizes: np.ndarray
    J_uniform: np.ndarray
    J_platoon: np.ndarray
    inputs: dict

    @property
    def uniform_better(self):
        """``J_uniform > J_platoon`` ``(nk, nn)``."""
        return self.J_uniform > self.J_platoon


def _size_task(n, k, drivers, func_kw):
    f = SetFunction(n, *drivers, **func_kw)
    return (f._value(_mask_of(n, uniform(n, k).avs))[0],
            f._value(_mask_of(n, platoon(n, k).avs))[0])


MAX_RING = 2000
"""Largest ring of the size study: one Riccati equation of size 2n − 1 per formation."""


def _int_axis(name, values, minimum, maximum=MAX_RING):
    arr = _axis(name, values)
    if not np.all(arr == np.round(arr)) or arr.min() < minimum or arr.max() > maximum:
        raise ParameterError(f"{name} must be integers in [{minimum}, {maximum}], got "
                             f"{arr.tolist()}")
    return arr.astype(np.int64)


def size_study(k_values, sizes, alpha1, alpha2, alpha3, gamma=None, objective="J2", ks=None,
               kv=None, workers=1, progress=False):
    """J of :func:`~ringsim.formation.uniform` vs :func:`~ringsim.formation.platoon` formations
    for every ring size and number of AVs (spec §9: n = 8, 12, …, 40 with k = 2 and 4).

    Parameters
    ----------
    k_values : sequence of int
        Numbers of AVs, each ``1 <= k <= min(sizes)``.
    sizes : sequence of int
        Ring sizes ``n >= 2``.
    alpha1, alpha2, alpha3, gamma, objective, ks, kv
        As for :class:`~ringsim.studies.SetFunction`.
    workers : int
    progress : bool

    Returns
    -------
    SizeStudy
    """
    k_values = _int_axis("k", k_values, 1)
    sizes = _int_axis("sizes", sizes, 2)
    workers = _check_workers(workers)
    if k_values.max() > sizes.min():
        raise FormationError(f"k = {int(k_values.max())} AVs do not fit on a ring of "
                             f"{int(sizes.min())} vehicles")
    SetFunction(2, alpha1, alpha2, alpha3)  # validates the drivers
    objective, gamma, ks, kv = _objective_inputs(objective, gamma, ks, kv)
    func_kw = {"objective": objective, "gamma": gamma, "ks": ks, "kv": kv}
    drivers = (float(alpha1), float(alpha2), float(alpha3))
    tasks = [(int(n), int(k), drivers, func_kw) for k in k_values for n in sizes]
    results = np.array(_run_tasks(_size_task, tasks, workers, progress, "size study"))
    shape = (k_values.size, sizes.size)
    inputs = {"alpha1": drivers[0], "alpha2": drivers[1], "alpha3": drivers[2],
              "objective": objective, "gamma": list(gamma)}
    if objective == "J1":
        inputs.update(ks=ks, kv=kv)
    return SizeStudy(k_values=k_values, sizes=sizes, J_uniform=results[:, 0].reshape(shape),
                     J_platoon=results[:, 1].reshape(shape), inputs=inputs)


def write_size_study(path, study, force=False, **attrs):
    """Write a :class:`SizeStudy` to ``path`` (HDF5 format ``ringsim-size-study``).

    ``attrs`` are further root attributes (e.g. the car-following model the drivers were
    linearised from); ``None`` values are dropped.
    """
    if not isinstance(study, SizeStudy):
        raise ParameterError(f"study must be a SizeStudy, got {type(study).__name__}")
    extra = {k: v for k, v in attrs.items() if v is not None}
    with atomic_h5(path, force=force) as f:
        write_root_attrs(f, SIZE_FORMAT, FORMAT_VERSION,
                         **_root_inputs({**extra, **study.inputs}))
        add_dataset(f, "k", study.k_values, "1", description="number of AVs")
        add_dataset(f, "n", study.sizes, "1", description="ring size (vehicles)")
        for name in ("k", "n"):
            f[name].make_scale(name)
        add_dataset(f, "J_uniform", study.J_uniform, J_UNITS, dims=("k", "n"),
                    description="J of the uniform formation; " + _J_LONG)
        add_dataset(f, "J_platoon", study.J_platoon, J_UNITS, dims=("k", "n"),
                    description="J of the platoon formation; " + _J_LONG)


def read_size_study(path):
    """Read a file written by :func:`write_size_study` into a :class:`SizeStudy`."""
    with open_checked(path, SIZE_FORMAT, "size-study file") as f:
        return SizeStudy(k_values=f["k"][()], sizes=f["n"][()], J_uniform=f["J_uniform"][()],
                         J_platoon=f["J_platoon"][()], inputs=_read_inputs(f))
