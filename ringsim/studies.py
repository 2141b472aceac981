"""Formation studies on the linear ring: the set function J(S), optimal and worst formations,
pole invariance (spec §4–§6).

:class:`SetFunction` evaluates ``J1`` (noncooperative ACC, §4) or ``J2`` (H2-optimal
cooperative control, §5) for any AV set on a fixed ring.  ``J`` is invariant under rotations of
the ring, so values are cached per rotation class, and the studies enumerate one representative
per class.  Subsets are handled internally as integer bit masks (bit ``i − 1`` set ⇔ vehicle
``i`` is an AV).

The J2 evaluation has a private fast path: the reduced matrices are built directly (an AV's
reduced velocity row is zero, an ACC vehicle's row changes by its extra gains) and the CARE is
solved by one ordered real Schur form of the Hamiltonian matrix, with a residual check that
falls back to :func:`~ringsim.linear.cooperative_gain` whenever the result is not accurate to
about 1e-12 relative (e.g. for near-free control, γ_u = 1e-6).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla
from scipy.optimize import linear_sum_assignment

from .errors import DesignError, FormationError, ParameterError
from .formation import Formation, _check_k, necklace_count, rotation_classes, validate_ids
from .linear import (_HURWITZ_TOL, MixedRing, _check_gamma, _check_number, cooperative_gain,
                     h2_norm_squared, reduction)

__all__ = ["SetFunction", "ScoredFormation", "OptimalFormation", "optimal_formation",
           "optimal_for", "PoleSpread", "pole_invariance", "pole_distance", "GREEDY_THRESHOLD"]

GREEDY_THRESHOLD = 200_000
"""``method="auto"`` enumerates exhaustively while ``C(n−1, k−1)`` is at most this."""

EXHAUSTIVE_LIMIT = 20_000_000
"""``method="exhaustive"`` refuses rings with more subsets than this (hours of Riccati solves)."""

# Accept the Hamiltonian-Schur CARE solution only if its residual is this small relative to
# max|Q_r|; typical residuals are ~1e-14, ill-scaled problems (tiny γ_u) give ~1e-9.
_FAST_CARE_RTOL = 1e-12

_DEFAULT_GAMMA = {"J1": (0.01, 0.05), "J2": (0.03, 0.15, 0.1)}


def _mask_of(n, ids):
    m = 0
    for i in ids:
        m |= 1 << (i - 1)
    return m


def _ids_of(mask):
    ids, i = [], 1
    while mask:
        if mask & 1:
            ids.append(i)
        mask >>= 1
        i += 1
    return tuple(ids)


def _rotation_key(mask, n):
    """Smallest integer among the ``n`` rotations of ``mask``: equal for a whole class."""
    full = (1 << n) - 1
    return min(((mask << r) | (mask >> (n - r))) & full for r in range(n))


def _normalise_objective(objective):
    if not isinstance(objective, str) or objective.upper() not in ("J1", "J2"):
        raise ParameterError(f"objective must be 'J1' (ACC) or 'J2' (cooperative H2), got "
                             f"{objective!r}")
    return objective.upper()


@dataclass(frozen=True)
class SetFunction:
    """The set function ``S ↦ J(S)`` of a ring (spec §6); larger is better.

    Parameters
    ----------
    n : int
        Ring size, ``n >= 2``.
    alpha1, alpha2, alpha3 : float
        Linear HDV coefficients [1/s², 1/s, 1/s] (``α1 > 0``, ``α2 > α3 > 0``).
    objective : {"J2", "J1"}
        ``"J2"``: ``−min_K ‖G2(S)‖²₂`` of the H2-optimal cooperative controller (§5);
        ``"J1"``: ``−‖G1(S)‖²₂`` of the noncooperative ACC loop with gains ``ks``, ``kv`` (§4).
    gamma : tuple of float, optional
        ``(γ_s, γ_v, γ_u)`` for J2 (default ``(0.03, 0.15, 0.1)``), ``(γ_s, γ_v)`` for J1
        (default ``(0.01, 0.05)``); units 1/m², s²/m², s⁴/m².
    ks, kv : float, optional
        ACC extra spacing gain [1/s²] and speed gain [1/s]; required for J1, refused for J2.

    Notes
    -----
    ``J`` [s³/m²] is defined where the closed loop is asymptotically stable on ``Σ s̃ = 0``;
    elsewhere :meth:`__call__` raises :class:`DesignError` (the H2 norm is infinite).
    The empty formation: ``J1(∅)`` is the all-HDV ring under the ACC output weights, and
    ``J2(∅)`` is defined as ``−‖G‖²₂`` of the *uncontrolled* all-HDV ring with the state weight
    ``Q`` (there is no input to weight, so this is the k = 0 case of the H2 problem).  Both
    exist only if the all-HDV ring is stable on ``Σ s̃ = 0``; not every driver set is (e.g.
    (0.94, 1.5, 0.9) on n = 12 is not).
    """

    n: int
    alpha1: float
    alpha2: float
    alpha3: float
    objective: str = "J2"
    gamma: tuple = None
    ks: float = None
    kv: float = None
    _cache: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self):
        ring = MixedRing(self.n, (), self.alpha1, self.alpha2, self.alpha3)  # validates drivers
        for name in ("n", "alpha1", "alpha2", "alpha3"):
            object.__setattr__(self, name, getattr(ring, name))
        obj = _normalise_objective(self.objective)
        object.__setattr__(self, "objective", obj)
        gamma = _DEFAULT_GAMMA[obj] if self.gamma is None else self.gamma
        names = ("gamma_s", "gamma_v", "gamma_u") if obj == "J2" else ("gamma_s", "gamma_v")
        object.__setattr__(self, "gamma", _check_gamma(gamma, names))
        if obj == "J1":
            if self.ks is None or self.kv is None:
                raise ParameterError("objective J1 (ACC) needs the gains ks and kv")
            object.__setattr__(self, "ks", _check_number("ks", self.ks))
            object.__setattr__(self, "kv", _check_number("kv", self.kv))
        elif self.ks is not None or self.kv is not None:
            raise ParameterError("ks and kv are the ACC gains of objective J1; J2 designs its "
                                 "own gain")
        self._cache["ring"] = ring
        self._prepare()

    def _prepare(self):
        n = self.n
        T, _ = reduction(n)
        A_r, _, _ = self._cache["ring"].reduced()
        gs, gv = self.gamma[:2]
        Q_r = T.T @ np.diag(np.r_[np.full(n, gs), np.full(n, gv)]) @ T
        # reduced velocity row of vehicle i (0-based) is row n − 1 + i
        H_r = np.zeros((2 * n - 1, n))
        H_r[n - 1:] = np.eye(n)
        self._cache.update(A0=A_r, Q=Q_r, T=T, H=H_r, values={})

    @property
    def ring(self):
        """The all-HDV :class:`~ringsim.linear.MixedRing` with these drivers."""
        return self._cache["ring"]

    def describe(self):
        """Inputs as a flat dict (for result files and the CLI)."""
        d = {"n": self.n, "alpha1": self.alpha1, "alpha2": self.alpha2, "alpha3": self.alpha3,
             "objective": self.objective, "gamma": list(self.gamma)}
        if self.objective == "J1":
            d.update(ks=self.ks, kv=self.kv)
        return d

    # -- evaluation --------------------------------------------------------------------
    def __call__(self, avs):
        """``J(S)`` for AV ids ``avs`` (iterable of ints in 1..n, or a :class:`Formation`).

        Raises :class:`DesignError` where J is undefined (unstable closed loop).
        """
        if isinstance(avs, Formation):
            if avs.n != self.n:
                raise FormationError(f"formation is on a ring of {avs.n}, not {self.n}")
            avs = avs.avs
        ids = validate_ids(self.n, avs)
        value, reason = self._value(_mask_of(self.n, ids))
        if reason is not None:
            raise DesignError(reason)
        return value

    def value_or_nan(self, avs):
        """Like :meth:`__call__` but NaN where J is undefined."""
        return self._value(_mask_of(self.n, validate_ids(self.n, avs)))[0]

    def _value(self, mask):
        """``(J, None)`` or ``(nan, reason)``; cached per rotation class."""
        key = _rotation_key(mask, self.n)
        values = self._cache["values"]
        if key not in values:
            try:
                values[key] = (self._compute(key), None)
            except DesignError as exc:
                values[key] = (math.nan, str(exc))
        return values[key]

    def _reduced_matrix(self, ids0):
        """Reduced system matrix for 0-based AV indices: open loop (J2) or ACC loop (J1)."""
        n, A = self.n, self._cache["A0"].copy()
        rows = n - 1 + np.asarray(ids0, dtype=int)
        if self.objective == "J2":
            A[rows] = 0.0  # AV acceleration is the input
        else:
            T = self._cache["T"]
            # AV row of Â_S differs from the HDV row by −k_s e_i − k_v e_{n+i}; reduce with T
            A[rows] -= self.ks * T[ids0] + self.kv * T[n + np.asarray(ids0, dtype=int)]
        return A

    def _compute(self, mask):
        ids0 = [i - 1 for i in _ids_of(mask)]
        A_r = self._reduced_matrix(ids0)
        if self.objective == "J1" or not ids0:
            return -self._lyapunov_h2(A_r, ids0)
        h2 = _fast_care_h2(A_r, self.n - 1 + np.asarray(ids0), self._cache["Q"], self.gamma[2],
                           self.n)
        if h2 is None:  # not accurate enough: the reference design decides
            h2 = cooperative_gain(self.ring.with_avs(tuple(i + 1 for i in ids0)),
                                  self.gamma).h2_squared
        return -h2

    def _lyapunov_h2(self, A_r, ids0):
        try:
            h2, _ = h2_norm_squared(A_r, self._cache["H"], self._cache["Q"])
        except DesignError as exc:
            what = ("the all-HDV ring" if not ids0 else
                    f"the ACC loop with AVs {[i + 1 for i in ids0]}")
            raise DesignError(f"{what} is not stable on Σ s̃ = 0, so {self.objective} is "
                              f"undefined ({exc})") from None
        return h2

    def poles(self, avs):
        """Reduced closed-loop poles ``(2n−1,)`` (ACC loop for J1, optimal loop for J2)."""
        ids = validate_ids(self.n, avs)
        ids0 = [i - 1 for i in ids]
        if self.objective == "J1":
            return np.linalg.eigvals(self._reduced_matrix(ids0))
        if not ids:
            return np.linalg.eigvals(self._reduced_matrix(ids0))
        return cooperative_gain(self.ring.with_avs(ids), self.gamma).poles


def _fast_care_h2(A_r, rows, Q_r, gamma_u, n):
    """``trace(H_rᵀ P H_r)`` of the LQR CARE via the ordered Hamiltonian Schur form.

    ``B_r`` has unit columns at ``rows``, so ``B_r R⁻¹ B_rᵀ`` is diagonal.  Returns ``None``
    when the result cannot be trusted to ~1e-12 (wrong number of stable eigenvalues, singular
    basis, residual too large) or the closed loop is not clearly Hurwitz; the caller then lets
    :func:`~ringsim.linear.cooperative_gain` decide (and raise).
    """
    m = A_r.shape[0]
    G = np.zeros((m, m))
    G[rows, rows] = 1.0 / gamma_u
    Z = np.block([[A_r, -G], [-Q_r, -A_r.T]])
    try:
        T, U, sdim = sla.schur(Z, output="real", sort="lhp")
    except (np.linalg.LinAlgError, ValueError):
        return None
    if sdim != m:
        return None
    try:
        P = np.linalg.solve(U[:m, :m].T, U[m:, :m].T).T
    except np.linalg.LinAlgError:
        return None
    P = 0.5 * (P + P.T)
    res = A_r.T @ P + P @ A_r - P @ G @ P + Q_r
    if not np.isfinite(res).all() or np.abs(res).max() > _FAST_CARE_RTOL * np.abs(Q_r).max():
        return None
    # LAPACK's standardised Schur form keeps the real part on the diagonal of 2x2 blocks, so
    # the closed-loop poles' real parts are the first m diagonal entries
    if T.diagonal()[:m].max() >= -_HURWITZ_TOL:
        return None
    return float(np.trace(P[n - 1:, n - 1:]))


@dataclass(frozen=True)
class ScoredFormation:
    """A formation with its objective value.

    Attributes
    ----------
    formation : Formation
        Rotation-class representative (canonical ids).
    J : float
        Objective value [s³/m²].
    """

    formation: Formation
    J: float

    @property
    def avs(self):
        """AV ids (1-based)."""
        return self.formation.avs

    @property
    def kind(self):
        """``"platoon"``, ``"uniform"`` or ``"abnormal"``."""
        return self.formation.kind

    def as_dict(self):
        """``{"avs", "class", "J"}`` (the CLI's output)."""
        return {"avs": list(self.avs), "class": self.kind, "J": self.J}


@dataclass(frozen=True)
class OptimalFormation:
    """Result of :func:`optimal_formation`.

    Attributes
    ----------
    best, worst : ScoredFormation
        Largest and smallest J among the formations examined (first in lexicographic order
        of representatives on exact ties).
    table : tuple of (tuple of int, float)
        Every rotation-class representative with its J, lexicographic order (exhaustive only;
        empty for greedy).  NaN marks an undefined J.
    n_classes : int
        Number of rotation classes of k-subsets (Burnside's count).
    n_evaluated : int
        Distinct rotation classes whose J was computed.
    method : {"exhaustive", "greedy"}
    function : SetFunction
        The objective and its inputs.
    k : int
    """

    best: ScoredFormation
    worst: ScoredFormation
    table: tuple
    n_classes: int
    n_evaluated: int
    method: str
    function: SetFunction
    k: int


def optimal_formation(n, k, alpha1, alpha2, alpha3, gamma=None, objective="J2", ks=None,
                      kv=None, method="auto"):
    """Best and worst formation of ``k`` AVs on a ring of ``n`` (spec §6).

    Parameters
    ----------
    n, k : int
        Ring size and number of AVs, ``1 <= k <= n``.
    alpha1, alpha2, alpha3, gamma, objective, ks, kv
        As for :class:`SetFunction`.
    method : {"auto", "exhaustive", "greedy"}
        ``"exhaustive"`` evaluates one representative per rotation class; ``"greedy"`` starts
        from vehicle 1 (every single AV is equivalent) and adds the vehicle that raises
        (for ``best``) or lowers (for ``worst``) J most, ``k − 1`` times — a heuristic with no
        optimality guarantee (J2 is not submodular).  ``"auto"`` is exhaustive while
        ``C(n−1, k−1) <= GREEDY_THRESHOLD``.

    Returns
    -------
    OptimalFormation
    """
    f = SetFunction(n, alpha1, alpha2, alpha3, objective=objective, gamma=gamma, ks=ks, kv=kv)
    return optimal_for(f, k, method)


def optimal_for(f, k, method="auto"):
    """:func:`optimal_formation` for an existing :class:`SetFunction` ``f`` (reuses its cache)."""
    n = f.n
    k = _check_k(n, k)
    if method not in ("auto", "exhaustive", "greedy"):
        raise ParameterError(f"method must be 'auto', 'exhaustive' or 'greedy', got {method!r}")
    if method == "auto":
        method = "exhaustive" if math.comb(n - 1, k - 1) <= GREEDY_THRESHOLD else "greedy"
    before = len(f._cache["values"])
    if method == "exhaustive":
        subsets = math.comb(n - 1, k - 1)
        if subsets > EXHAUSTIVE_LIMIT:
            raise ParameterError(f"exhaustive search over C({n - 1}, {k - 1}) = {subsets:.3g} "
                                 f"subsets is beyond {EXHAUSTIVE_LIMIT:.0e}; use method "
                                 f"'greedy' (or 'auto')")
        classes = rotation_classes(n, k)
        values = np.array([f._value(_mask_of(n, c))[0] for c in classes])
        best, worst = _extremes(f, classes, values)
        table = tuple(zip(classes, values.tolist()))
    else:
        best = _greedy(f, k, +1)
        worst = _greedy(f, k, -1)
        table = ()
    return OptimalFormation(best=best, worst=worst, table=table,
                            n_classes=necklace_count(n, k),
                            n_evaluated=len(f._cache["values"]) - before, method=method,
                            function=f, k=k)


def _extremes(f, classes, values):
    ok = np.isfinite(values)
    if not ok.any():
        raise DesignError(f"{f.objective} is undefined for every formation of "
                          f"{len(classes[0])} AVs: {f._value(_mask_of(f.n, classes[0]))[1]}")
    idx = np.flatnonzero(ok)
    b = idx[np.argmax(values[idx])]  # argmax/argmin return the first of exact ties
    w = idx[np.argmin(values[idx])]
    return (ScoredFormation(Formation(f.n, classes[b]), float(values[b])),
            ScoredFormation(Formation(f.n, classes[w]), float(values[w])))


def _greedy(f, k, sign):
    n, mask = f.n, 1
    for _ in range(k - 1):
        best_val, best_mask = -math.inf, None
        for e in range(n):
            if mask >> e & 1:
                continue
            value = f._value(mask | 1 << e)[0]
            if np.isfinite(value) and sign * value > best_val:  # ties: smallest id wins
                best_val, best_mask = sign * value, mask | 1 << e
        if best_mask is None:
            raise DesignError(f"greedy search: {f.objective} is undefined for every "
                              f"extension of AVs {list(_ids_of(mask))}")
        mask = best_mask
    value, reason = f._value(mask)
    if reason is not None:
        raise DesignError(reason)
    return ScoredFormation(Formation(n, _ids_of(mask)).canonical(), float(value))


# -- pole invariance -------------------------------------------------------------------------
def pole_distance(p, q):
    """Largest distance between two pole sets after matching them one to one.

    The matching minimises ``Σ |p_i − q_π(i)|`` (Hungarian algorithm), which pairs each pole
    with its counterpart even when real parts are nearly equal — a lexicographic sort would
    pair the wrong ones there.

    Parameters
    ----------
    p, q : array_like of complex, shape (m,)

    Returns
    -------
    float
        ``max_i |p_i − q_π(i)|`` [1/s].
    """
    p, q = np.asarray(p), np.asarray(q)
    if p.shape != q.shape or p.ndim != 1:
        raise ParameterError(f"pole sets must be 1-D of equal length, got {p.shape} and "
                             f"{q.shape}")
    cost = np.abs(p[:, None] - q[None, :])
    rows, cols = linear_sum_assignment(cost)
    return float(cost[rows, cols].max())


@dataclass(frozen=True)
class PoleSpread:
    """Result of :func:`pole_invariance`.

    Attributes
    ----------
    max_distance : float
        Largest :func:`pole_distance` between the pole sets of any two rotation classes [1/s].
    pair : tuple of Formation
        Two classes at that distance.
    classes : tuple of tuple of int
        Rotation-class representatives, lexicographic.
    poles : ndarray, shape (n_classes, 2n−1), complex
        Reduced closed-loop poles of each class.
    loop : {"acc", "cooperative"}
    function : SetFunction
    """

    max_distance: float
    pair: tuple
    classes: tuple
    poles: np.ndarray
    loop: str
    function: SetFunction

    @property
    def n_classes(self):
        """Number of rotation classes compared."""
        return len(self.classes)


def pole_invariance(n, k, alpha1, alpha2, alpha3, loop="acc", ks=None, kv=None, gamma=None):
    """How much the closed-loop poles move between formations of the same size.

    Spec §4: the ACC loop's poles depend only on ``|S|`` (an ACC vehicle is a human driver with
    other coefficients, and the ring's characteristic polynomial is symmetric in the
    vehicles); the H2-optimal cooperative loop's poles are not invariant.

    Parameters
    ----------
    n, k : int
    alpha1, alpha2, alpha3 : float
        Linear HDV coefficients.
    loop : {"acc", "cooperative"}
    ks, kv : float
        ACC gains (``loop="acc"``).
    gamma : (float, float, float), optional
        Cooperative weights (``loop="cooperative"``, default (0.03, 0.15, 0.1)).

    Returns
    -------
    PoleSpread
        Compares every pair of rotation classes (``O(C²)`` matchings for ``C`` classes).
    """
    if loop == "acc":
        f = SetFunction(n, alpha1, alpha2, alpha3, objective="J1", ks=ks, kv=kv)
    elif loop == "cooperative":
        if ks is not None or kv is not None:
            raise ParameterError("ks and kv are ACC gains; the cooperative loop designs its own")
        f = SetFunction(n, alpha1, alpha2, alpha3, objective="J2", gamma=gamma)
    else:
        raise ParameterError(f"loop must be 'acc' or 'cooperative', got {loop!r}")
    classes = tuple(rotation_classes(f.n, _check_k(f.n, k)))
    poles = np.array([f.poles(c) for c in classes])
    best, pair = 0.0, (0, 0)
    for a in range(len(classes)):
        for b in range(a + 1, len(classes)):
            d = pole_distance(poles[a], poles[b])
            if d > best:
                best, pair = d, (a, b)
    return PoleSpread(max_distance=best, pair=tuple(Formation(f.n, classes[i]) for i in pair),
                      classes=classes, poles=poles, loop=loop, function=f)
