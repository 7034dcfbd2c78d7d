"""
The reference form-closure test: a linear program through scipy's HiGHS.

W is (6, N) (columns: primitive wrenches, torque divided by L, see ``wrench``). The grasp is
form-closure iff W positively spans R^6, i.e. iff rank(W) = 6 and W alpha = 0 for some alpha with
every entry strictly positive (the origin strictly inside the convex hull of the columns).

The LP margin is ``t* = max t  s.t.  W alpha = 0, sum(alpha) = 1, alpha_i >= t``. t* > 0 iff a
strictly positive alpha exists; t* <= 1/N. It is reported so callers see how far from the
boundary a grasp is. Closure is claimed only when rank(W) = 6 and t* > ``tol.closure_margin``, and
only after the LP's alpha is checked again (``verify_certificate``): trust, then verify.
"""

from dataclasses import dataclass
from typing import Optional

import numpy as np
from scipy.optimize import linprog

from formclosure_core.tolerances import DEFAULT_TOLERANCES


@dataclass(frozen=True)
class ClosureVerdict:
    """
    Outcome of the reference test.

    Attributes
    ----------
    form_closure : bool
        True only when rank 6, margin above tolerance and the certificate re-checks.
    margin : float
        The LP margin t* (dimensionless); ``-inf`` when the LP is infeasible (all wrenches in an
        open half-space), ``nan`` when the solver failed.
    rank : int
        Numerical rank of W.
    alpha : (N,) float or None
        Optimal weights (sum 1), when the LP was solved.
    status : str
        ``'ok'``, ``'infeasible'`` or ``'numerical_failure'``.

    """

    form_closure: bool
    margin: float
    rank: int
    alpha: Optional[np.ndarray]
    status: str


def wrench_rank(W, tol=DEFAULT_TOLERANCES):
    """Return the numerical rank of a (6, N) wrench matrix (relative singular value cut-off)."""
    s = np.linalg.svd(np.asarray(W, dtype=float), compute_uv=False)
    if s.size == 0 or s[0] <= tol.zero:
        return 0
    return int(np.sum(s > tol.rank_relative * s[0]))


def lp_margin(W):
    """
    Solve the margin LP with HiGHS.

    Parameters
    ----------
    W : (6, N) float
        Wrench matrix.

    Returns
    -------
    margin : float
        t*, ``-inf`` if infeasible, ``nan`` on solver failure.
    alpha : (N,) float or None
        The optimal weights.

    """
    W = np.asarray(W, dtype=float)
    d, n = W.shape
    # Substitute alpha = s + t 1 with s >= 0: the 6 + N rows shrink to 7 equality rows,
    #   W s + t (W 1) = 0,  1's + N t = 1,  s >= 0,  t <= 1/N (t free below);  maximize t.
    # HiGHS's presolve costs more than it saves on an LP this small (measured: 1.8 ms per call
    # with the original form and presolve, 1.1 ms with this one and none; same margins to 1e-15).
    a_eq = np.empty((d + 1, n + 1))
    a_eq[:d, :n] = W
    a_eq[:d, n] = W.sum(axis=1)
    a_eq[d, :n] = 1.0
    a_eq[d, n] = n
    b_eq = np.zeros(d + 1)
    b_eq[d] = 1.0
    cost = np.zeros(n + 1)
    cost[n] = -1.0
    bounds = [(0.0, None)] * n + [(None, 1.0 / n)]
    res = linprog(cost, A_eq=a_eq, b_eq=b_eq, bounds=bounds, method='highs',
                  options={'presolve': False})
    if res.status == 2:
        return -np.inf, None
    if res.status != 0:
        return np.nan, None
    t = float(res.x[n])
    return t, res.x[:n] + t


def verify_certificate(W, alpha, margin, tol=DEFAULT_TOLERANCES):
    """
    Re-check a closure certificate: alpha >= margin > 0, sum(alpha) = 1, W alpha = 0.

    Parameters
    ----------
    W : (6, N) float
        Wrench matrix (torque divided by L).
    alpha : (N,) float
        Weights claimed to satisfy the conditions (dimensionless).
    margin : float
        The LP margin t claimed for alpha.
    tol : Tolerances
        ``closure_margin``, ``certificate_alpha_slack``, ``certificate_sum`` and
        ``certificate_residual`` (the same fields as ``closure_batched.verify_certificates``).

    Returns
    -------
    bool
        True when margin > ``closure_margin``, min(alpha) >= margin - ``certificate_alpha_slack``,
        |sum(alpha) - 1| <= ``certificate_sum`` and max|W alpha| / max(1, max|W|) <=
        ``certificate_residual`` * margin.

    """
    W = np.asarray(W, dtype=float)
    scale = max(1.0, float(np.max(np.abs(W))))
    residual = np.max(np.abs(W @ alpha)) / scale
    return bool(margin > tol.closure_margin
                and np.min(alpha) >= margin - tol.certificate_alpha_slack
                and abs(np.sum(alpha) - 1.0) <= tol.certificate_sum
                and residual <= tol.certificate_residual * margin)


def reference_closure(W, tol=DEFAULT_TOLERANCES):
    """
    Decide form-closure of a wrench matrix with the reference LP.

    Parameters
    ----------
    W : (6, N) float
        Wrench matrix (torque divided by L).
    tol : Tolerances
        ``closure_margin``, ``rank_relative``.

    Returns
    -------
    ClosureVerdict

    Examples
    --------
    >>> import numpy as np
    >>> reference_closure(np.hstack([np.eye(6), -np.ones((6, 1))])).form_closure
    True
    >>> reference_closure(np.eye(6)).form_closure
    False

    """
    W = np.asarray(W, dtype=float)
    if W.ndim != 2 or W.shape[0] != 6 or not np.all(np.isfinite(W)):
        raise ValueError('W must be a finite (6, N) array')
    rank = wrench_rank(W, tol)
    if W.shape[1] == 0:
        return ClosureVerdict(False, -np.inf, rank, None, 'infeasible')
    margin, alpha = lp_margin(W)
    if alpha is None:
        status = 'infeasible' if margin == -np.inf else 'numerical_failure'
        return ClosureVerdict(False, margin, rank, None, status)
    closure = rank == 6 and margin > tol.closure_margin
    status = 'ok'
    if closure and not verify_certificate(W, alpha, margin, tol):
        closure, status = False, 'numerical_failure'
    return ClosureVerdict(closure, margin, rank, alpha, status)
