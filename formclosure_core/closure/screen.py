"""
Margin screen: does the LP margin of a wrench matrix reach a target? One NNLS, no LP.

W is (6, N) as in ``closure.lp`` (columns: primitive wrenches, torque divided by L), with the
LP margin ``t* = max t  s.t.  W alpha = 0, sum(alpha) = 1, alpha_i >= t``. Substituting
alpha = target 1 + beta turns "t* >= target" into the feasibility of

    [W; 1^T] beta = [-target W 1; 1 - N target],   beta >= 0,

i.e. into a nonnegative least-squares problem whose residual is 0 exactly when t* >= target.
Lawson and Hanson's active-set method (``scipy.optimize.nnls``) solves it exactly on its final
passive set: a feasible system leaves a residual at rounding level (measured: 0.0 on 166 box
grasps with t* >= 2e-5), an infeasible one a residual that grows with the shortfall (at least
5.9e-6 on 434 grasps, about 5 (target - t*) near the boundary).

It answers a yes/no question that the LP answers with more (the exact margin, its gradient
through the twist), at a fraction of the cost: 25-40 us against 210-290 us for the HiGHS LP on
32 wrenches (same machine, same loop). Searches use it to place a point before paying for an LP
there (``boundary_descent``, ``direction_seeds``). It checks no rank, and it decides no answer:
the one place a search takes its word (with a rank check) for closure is a direction seed's
first iterate in ``boundary_descent``, and every answer is confirmed by the reference LP test.
"""

from typing import NamedTuple

import numpy as np
from scipy.optimize import nnls

# A residual at most this times max(1, |right-hand side|) means "feasible" (rounding: 1e-16).
FEASIBLE_RESIDUAL = 1e-12


class Screen(NamedTuple):
    """
    A screen's answer (``margin_reaches``).

    Attributes
    ----------
    reached : bool
        t* >= target, up to rounding.
    alpha : (N,) float
        target + beta: sum 1 and W alpha = 0 (to rounding) when reached; otherwise the
        least-squares weights, meaningless as a certificate.
    residual : float
        The NNLS residual |[W; 1^T] beta - rhs|: 0 when reached, else growing with the shortfall
        target - t* (for comparing two placements, not a margin).

    """

    reached: bool
    alpha: np.ndarray
    residual: float


def margin_reaches(W, target):
    """
    Return whether the LP margin of W is at least ``target``, and the weights that show it.

    Parameters
    ----------
    W : (6, N) float
        Wrench matrix (torque divided by L); finite.
    target : float
        The margin asked for, >= 0 (dimensionless, like t*; t* <= 1/N, so a larger target is
        never reached).

    Returns
    -------
    Screen
        ``reached`` when NNLS finds beta >= 0 with a residual within ``FEASIBLE_RESIDUAL``
        (False near the boundary errs towards "not reached").

    Examples
    --------
    >>> import numpy as np
    >>> W = np.hstack([np.eye(6), -np.ones((6, 1))])  # t* = 1/7: every alpha_i = 1/7
    >>> margin_reaches(W, 0.14).reached, margin_reaches(W, 0.15).reached
    (True, False)

    """
    W = np.asarray(W, dtype=float)
    rows, n = W.shape
    system = np.empty((rows + 1, n))
    system[:rows] = W
    system[rows] = 1.0
    rhs = np.empty(rows + 1)
    rhs[:rows] = -target * W.sum(axis=1)
    rhs[rows] = 1.0 - n * target
    beta, residual = nnls(system, rhs)
    reached = residual <= FEASIBLE_RESIDUAL * max(1.0, rhs.max(), -rhs.min())
    return Screen(bool(reached), beta + target, float(residual))
