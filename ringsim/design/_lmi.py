"""The LMI (SDP) form of the H2-optimal state-feedback problem, solved with cvxpy + clarabel.

A cross-check of the Riccati design, never the default: it is orders of magnitude slower.
"""

from __future__ import annotations

import numpy as np

from ..errors import DesignError, OptionalDependencyError


def h2_lmi(A, B, H, Q, R):
    """Minimise ``tr(QX) + tr(RY)`` s.t. ``AX − BZ + (AX − BZ)ᵀ + HHᵀ ⪯ 0``, ``[[Y, Z], [Zᵀ, X]] ⪰ 0``.

    Parameters
    ----------
    A : ndarray, shape (m, m)
    B : ndarray, shape (m, k)
    H : ndarray, shape (m, q)
    Q : ndarray, shape (m, m)
    R : ndarray, shape (k, k)

    Returns
    -------
    K : ndarray, shape (k, m)
        ``K = Z X⁻¹``.
    h2 : float
        Optimal objective (the squared H2 norm).
    """
    try:
        import cvxpy as cp
    except ImportError:
        raise OptionalDependencyError("method='lmi' needs the optional extra: "
                                      "pip install 'ringsim[lmi]'") from None
    m, k = B.shape
    X = cp.Variable((m, m), symmetric=True)
    Y = cp.Variable((k, k), symmetric=True)
    Z = cp.Variable((k, m))
    AXBZ = A @ X - B @ Z
    lyap = AXBZ + AXBZ.T + H @ H.T
    constraints = [0.5 * (lyap + lyap.T) << 0, cp.bmat([[Y, Z], [Z.T, X]]) >> 0, X >> 0]
    problem = cp.Problem(cp.Minimize(cp.trace(Q @ X) + cp.trace(R @ Y)), constraints)
    try:
        problem.solve(solver=cp.CLARABEL, tol_gap_abs=1e-12, tol_gap_rel=1e-12,
                      tol_feas=1e-12, max_iter=500)
    except cp.error.SolverError as exc:
        raise DesignError(f"the LMI solver failed: {exc}") from None
    if problem.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
        raise DesignError(f"the LMI problem is {problem.status}: no stabilising gain")
    K = np.linalg.solve(X.value.T, Z.value.T).T
    return K, float(problem.value)
