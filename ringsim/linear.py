"""The linearised mixed-traffic ring and its H2 designs (spec §3–§5).

State ``x = [s̃_1..s̃_n, ṽ_1..ṽ_n]``, input ``u`` = accelerations of the AVs in increasing id
order, disturbance ``w`` on every acceleration: ``ẋ = A_S x + B_S u + H w``.

Every H2 quantity is computed on the invariant subspace ``Σ s̃_i = 0`` (the conserved total
spacing is an uncontrollable, undisturbed zero mode): ``x = T x_r`` with
``x_r = [s̃_1..s̃_{n−1}, ṽ_1..ṽ_n]``, ``A_r = T⁺ A T`` etc.  Full-state gains are recovered as
``K = K_r T⁺`` with the Moore–Penrose ``T⁺``, which makes them blind to the conserved direction.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
import scipy.linalg as sla

from .errors import DesignError, ParameterError
from .formation import validate_ids

__all__ = ["MixedRing", "CooperativeDesign", "AccPerformance", "cooperative_gain", "acc_closed_loop",
           "acc_performance", "h2_norm_squared", "reduction"]

_HURWITZ_TOL = 1e-9  # a reduced pole with real part above -tol is not called stable


def _check_number(name, value, positive=False):
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ParameterError(f"{name} must be a number, got {value!r}")
    value = float(value)
    if not np.isfinite(value):
        raise ParameterError(f"{name} must be finite, got {value!r}")
    if positive and value <= 0:
        raise ParameterError(f"{name} must be > 0, got {value:g}")
    return value


@lru_cache(maxsize=64)
def reduction(n):
    """Basis of the subspace ``Σ s̃ = 0`` and its Moore–Penrose left inverse.

    Returns
    -------
    T : ndarray, shape (2n, 2n−1)
        ``x = T x_r``; the last spacing is ``−Σ_{i<n} s̃_i``.
    T_pinv : ndarray, shape (2n−1, 2n)
        ``T⁺ = (TᵀT)⁻¹Tᵀ``; ``T⁺ [1_n; 0_n] = 0``.
    """
    T = np.zeros((2 * n, 2 * n - 1))
    T[: n - 1, : n - 1] = np.eye(n - 1)
    T[n - 1, : n - 1] = -1.0
    T[n:, n - 1:] = np.eye(n)
    T_pinv = np.linalg.pinv(T)
    T.setflags(write=False)
    T_pinv.setflags(write=False)
    return T, T_pinv


def _shift(n):
    """``(i, i−1)`` ones with the ring closure at ``(1, n)`` (0-based (0, n−1))."""
    return np.roll(np.eye(n), 1, axis=0)


@dataclass(frozen=True)
class MixedRing:
    """Linear mixed-traffic ring of ``n`` vehicles with AVs at ``avs`` (spec §3).

    Parameters
    ----------
    n : int
        Number of vehicles, ``n >= 2``.
    avs : tuple of int
        AV ids in 1..n (may be empty: an all-human ring).
    alpha1, alpha2, alpha3 : float
        Linear HDV coefficients [1/s², 1/s, 1/s]; need ``α1 > 0`` and ``α2 > α3 > 0``.
    """

    n: int
    avs: tuple
    alpha1: float
    alpha2: float
    alpha3: float
    _cache: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self):
        if isinstance(self.n, bool) or not isinstance(self.n, (int, np.integer)) or self.n < 2:
            raise ParameterError(f"ring size n must be an integer >= 2, got {self.n!r}")
        object.__setattr__(self, "n", int(self.n))
        object.__setattr__(self, "avs", validate_ids(self.n, self.avs))
        for name in ("alpha1", "alpha2", "alpha3"):
            object.__setattr__(self, name, _check_number(name, getattr(self, name)))
        if not self.alpha1 > 0:
            raise ParameterError(f"alpha1 must be > 0 (drivers react to spacing), got "
                                 f"{self.alpha1:g}")
        if not self.alpha2 > self.alpha3 > 0:
            raise ParameterError(f"need alpha2 > alpha3 > 0 for physical drivers, got "
                                 f"alpha2={self.alpha2:g}, alpha3={self.alpha3:g}")

    @classmethod
    def from_hdv(cls, n, avs, hdv, v_eq=None, s_eq=None):
        """Ring linearised around the equilibrium of a nominal car-following model.

        Parameters
        ----------
        hdv : OVM or IDM
            Nominal (scalar) driver model.
        v_eq, s_eq : float
            Equilibrium speed [m/s] or spacing [m]; exactly one.
        """
        c = hdv.linear_coefficients(v_eq=v_eq, s_eq=s_eq)
        return cls(n, avs, c.alpha1, c.alpha2, c.alpha3)

    @property
    def k(self):
        """Number of AVs."""
        return len(self.avs)

    @property
    def av_mask(self):
        """Boolean ``(n,)``: True at AV indices (0-based)."""
        m = np.zeros(self.n, dtype=bool)
        m[np.asarray(self.avs, dtype=int) - 1] = True
        return m

    def with_avs(self, avs):
        """The same drivers with another formation."""
        return MixedRing(self.n, avs, self.alpha1, self.alpha2, self.alpha3)

    # -- full model --------------------------------------------------------------------
    def M1(self):
        """Spacing-rate block ``(n, n)``: ``ds̃_i/dt = ṽ_{i−1} − ṽ_i``."""
        return _shift(self.n) - np.eye(self.n)

    def hdv_velocity_block(self):
        """``M2 = −α2 I + α3 (shift)``: the velocity block if every vehicle were human."""
        return -self.alpha2 * np.eye(self.n) + self.alpha3 * _shift(self.n)

    @property
    def A(self):
        """``A_S`` ``(2n, 2n)``: AV rows are zero (their acceleration is the input)."""
        if "A" not in self._cache:
            n, hdv = self.n, ~self.av_mask
            A = np.zeros((2 * n, 2 * n))
            A[:n, n:] = self.M1()
            A[n:, :n] = self.alpha1 * np.diag(hdv.astype(float))
            A[n:, n:] = self.hdv_velocity_block() * hdv[:, None]
            A.setflags(write=False)
            self._cache["A"] = A
        return self._cache["A"]

    @property
    def B(self):
        """``B_S`` ``(2n, k)``: a 1 in row ``n + i − 1`` (0-based) of AV i's column."""
        B = np.zeros((2 * self.n, self.k))
        B[self.n + np.asarray(self.avs, dtype=int) - 1, np.arange(self.k)] = 1.0
        return B

    @property
    def H(self):
        """``H = [0; I_n]`` ``(2n, n)``."""
        return np.vstack([np.zeros((self.n, self.n)), np.eye(self.n)])

    def weights(self, gamma_s, gamma_v):
        """``Q = diag(γ_s 1_n, γ_v 1_n)`` ``(2n, 2n)``."""
        return np.diag(np.r_[np.full(self.n, gamma_s), np.full(self.n, gamma_v)])

    # -- reduced model -----------------------------------------------------------------
    def reduced(self):
        """``(A_r, B_r, H_r)`` on the subspace ``Σ s̃ = 0``, shapes ``(2n−1, ·)``."""
        T, Tp = reduction(self.n)
        return Tp @ self.A @ T, Tp @ self.B, Tp @ self.H

    def reduce_weight(self, Q):
        """``Q_r = Tᵀ Q T``."""
        T, _ = reduction(self.n)
        return T.T @ Q @ T


def h2_norm_squared(A_r, H_r, Q_r):
    """Squared H2 norm ``trace(H_rᵀ P H_r)`` of ``ẋ = A_r x + H_r w``, ``z = Q_r^{1/2} x``.

    ``P`` solves ``A_rᵀ P + P A_r + Q_r = 0``.  Raises :class:`DesignError` unless ``A_r`` is
    Hurwitz (the norm is infinite otherwise).

    Returns
    -------
    h2 : float
    P : ndarray, shape like ``A_r``
    """
    poles = np.linalg.eigvals(A_r)
    if poles.real.max() >= -_HURWITZ_TOL:
        raise DesignError(f"the closed loop is not asymptotically stable on Σ s̃ = 0 (largest "
                          f"pole real part {poles.real.max():.3g}); its H2 norm is infinite")
    P = sla.solve_continuous_lyapunov(A_r.T, -Q_r)
    P = 0.5 * (P + P.T)
    return float(np.trace(H_r.T @ P @ H_r)), P


def _check_gamma(gamma, names):
    try:
        values = tuple(gamma)
    except TypeError:
        raise ParameterError(f"gamma must be a tuple ({', '.join(names)}), got {gamma!r}") from None
    if len(values) != len(names):
        raise ParameterError(f"gamma must have {len(names)} entries ({', '.join(names)}), "
                             f"got {len(values)}")
    return tuple(_check_number(nm, v, positive=True) for nm, v in zip(names, values))


@dataclass(frozen=True)
class CooperativeDesign:
    """Result of :func:`cooperative_gain`.

    Attributes
    ----------
    J : float
        ``J2(S) = −h2_squared`` (larger is better).
    h2_squared : float
        Optimal squared H2 norm from ``w`` to ``z`` on the reduced system.
    K : ndarray, shape (k, 2n)
        Full-state gain, ``u = −K x``; ``K [1_n; 0_n] = 0``.
    K_reduced : ndarray, shape (k, 2n−1)
        Gain on the reduced state.
    P : ndarray, shape (2n−1, 2n−1)
        Riccati solution (for ``method="lmi"``: the closed-loop cost Gramian of the LMI gain).
    poles : ndarray, shape (2n−1,)
        Reduced closed-loop poles, sorted by real part.
    ring : MixedRing
    gamma : tuple of float
        ``(γ_s, γ_v, γ_u)``.
    method : str
    """

    J: float
    h2_squared: float
    K: np.ndarray
    K_reduced: np.ndarray
    P: np.ndarray
    poles: np.ndarray
    ring: MixedRing
    gamma: tuple
    method: str

    @property
    def max_real_pole(self):
        """Largest real part of the reduced closed-loop poles [1/s] (negative)."""
        return float(self.poles.real.max())


def _sorted_poles(M):
    p = np.linalg.eigvals(M)
    return p[np.lexsort((p.imag, p.real))]


def cooperative_gain(ring, gamma=(0.03, 0.15, 0.1), method="riccati"):
    """H2-optimal cooperative state feedback ``u = −K_S x`` (spec §5).

    Parameters
    ----------
    ring : MixedRing
        Must contain at least one AV.
    gamma : (float, float, float)
        ``(γ_s, γ_v, γ_u)``: weights of spacing error [1/m²], speed error [s²/m²] and AV
        acceleration [s⁴/m²] in ``xᵀQx + uᵀRu`` (not squared).
    method : {"riccati", "lmi"}
        ``"riccati"`` (default) solves the CARE of the reduced system; ``"lmi"`` solves the SDP
        of the spec with cvxpy + clarabel (extra ``lmi``) as a cross-check.

    Returns
    -------
    CooperativeDesign
    """
    if not isinstance(ring, MixedRing):
        raise ParameterError(f"ring must be a MixedRing, got {type(ring).__name__}")
    gs, gv, gu = _check_gamma(gamma, ("gamma_s", "gamma_v", "gamma_u"))
    if ring.k == 0:
        raise DesignError("cooperative_gain needs at least one AV in the formation")
    if method not in ("riccati", "lmi"):
        raise ParameterError(f"method must be 'riccati' or 'lmi', got {method!r}")
    A_r, B_r, H_r = ring.reduced()
    Q_r = ring.reduce_weight(ring.weights(gs, gv))
    R = gu * np.eye(ring.k)
    if method == "riccati":
        try:
            P = sla.solve_continuous_are(A_r, B_r, Q_r, R)
        except (np.linalg.LinAlgError, ValueError) as exc:
            raise DesignError(f"no stabilising gain for AVs {list(ring.avs)}: the Riccati "
                              f"equation has no stabilising solution ({exc})") from None
        P = 0.5 * (P + P.T)
        K_r = B_r.T @ P / gu
        h2 = float(np.trace(H_r.T @ P @ H_r))
    else:
        from ._lmi import h2_lmi
        K_r, h2 = h2_lmi(A_r, B_r, H_r, Q_r, R)
        _, P = h2_norm_squared(A_r - B_r @ K_r, H_r, Q_r + K_r.T @ R @ K_r)
    poles = _sorted_poles(A_r - B_r @ K_r)
    if poles.real.max() >= -_HURWITZ_TOL:
        raise DesignError(f"the {method} gain does not stabilise the ring (largest reduced "
                          f"pole real part {poles.real.max():.3g})")
    _, Tp = reduction(ring.n)
    return CooperativeDesign(J=-h2, h2_squared=h2, K=K_r @ Tp, K_reduced=K_r, P=P, poles=poles,
                             ring=ring, gamma=(gs, gv, gu), method=method)


@dataclass(frozen=True)
class AccPerformance:
    """Result of :func:`acc_performance`.

    Attributes
    ----------
    J : float
        ``J1(S) = −h2_squared``.
    h2_squared : float
    poles : ndarray, shape (2n−1,)
        Reduced closed-loop poles, sorted by real part.
    A_cl : ndarray, shape (2n, 2n)
        Full closed-loop matrix ``Â_S``.
    ring : MixedRing
    ks, kv : float
    gamma : (float, float)
    """

    J: float
    h2_squared: float
    poles: np.ndarray
    A_cl: np.ndarray
    ring: MixedRing
    ks: float
    kv: float
    gamma: tuple

    @property
    def max_real_pole(self):
        """Largest real part of the reduced closed-loop poles [1/s]."""
        return float(self.poles.real.max())


def acc_closed_loop(ring, ks, kv):
    """``Â_S = [[0, M1], [α1 I − k_s D_S, M2 − k_v D_S]]`` ``(2n, 2n)`` (spec §4)."""
    n, D = ring.n, np.diag(ring.av_mask.astype(float))
    A = np.zeros((2 * n, 2 * n))
    A[:n, n:] = ring.M1()
    A[n:, :n] = ring.alpha1 * np.eye(n) - ks * D
    A[n:, n:] = ring.hdv_velocity_block() - kv * D
    return A


def acc_performance(ring, ks, kv, gamma=(0.01, 0.05)):
    """Noncooperative ACC baseline J1 (spec §4).

    Each AV applies ``u_i = (α1 − k_s) s̃_i − (α2 + k_v) ṽ_i + α3 ṽ_{i−1}``.

    Parameters
    ----------
    ring : MixedRing
    ks : float
        Extra spacing gain [1/s²].
    kv : float
        Extra speed gain [1/s].
    gamma : (float, float)
        ``(γ_s, γ_v)`` output weights.

    Returns
    -------
    AccPerformance
        Raises :class:`DesignError` if the closed loop is not stable on ``Σ s̃ = 0``.
    """
    if not isinstance(ring, MixedRing):
        raise ParameterError(f"ring must be a MixedRing, got {type(ring).__name__}")
    ks = _check_number("ks", ks)
    kv = _check_number("kv", kv)
    gs, gv = _check_gamma(gamma, ("gamma_s", "gamma_v"))
    A = acc_closed_loop(ring, ks, kv)
    T, Tp = reduction(ring.n)
    A_r = Tp @ A @ T
    poles = _sorted_poles(A_r)
    h2, _ = h2_norm_squared(A_r, Tp @ ring.H, ring.reduce_weight(ring.weights(gs, gv)))
    return AccPerformance(J=-h2, h2_squared=h2, poles=poles, A_cl=A, ring=ring, ks=ks, kv=kv,
                          gamma=(gs, gv))
