"""
The paper's two linear inequality systems (section 3.3, (14), (15), Propositions 3 and 4).

Data forms
----------
- ``Q`` (K, 3) float: reduced points (torque / L, object frame) from ``reduction``; row i is
  q_i = (a_i, d_i) with a_i = Q[i, :2] (the paper's (w_i1, w_i2), a row of A) and d_i = Q[i, 2]
  (the paper's w_i3, an entry of d). ``A`` (K, 2), ``d`` (K,).
- z (2,) float: the unknown of the systems (dimensionless).

Derivation (in the paper's notation, with the OCR's garbling resolved)
----------------------------------------------------------------------
The grasp is form-closure iff the origin is strictly inside conv{q_i} (after Algorithm 1), i.e.
iff the q_i positively span R^3, i.e. iff NO c in R^3, c != 0, has c . q_i <= 0 for every i (a
closed half-space through the origin holding every point). Split such a c by its third entry:

- c3 < 0, scaled to c = (z, -1): a_i . z - d_i <= 0 for all i, i.e. ``A z <= d``  (14, non-strict);
- c3 > 0, scaled to c = (z, +1): a_i . z + d_i <= 0 for all i, i.e. ``A z <= -d`` (15, non-strict);
- c3 = 0, c = (z, 0), z != 0: ``A z <= 0``: the projections a_i do not positively span R^2.

Hence: form-closure  <=>  {A z <= d} empty  and  {A z <= -d} empty  and  the a_i positively span
R^2. This is the paper's Proposition 4 (which states the non-strict systems: "non-form-closure iff
(14) or (15) with <= is consistent") completed by the c3 = 0 case, which neither proposition
mentions and which is needed: Q = {(0, 1, 1), (0, -1, 1), (0, 1, -1), (0, -1, -1)} makes both
non-strict systems inconsistent (z2 <= -1 and z2 >= 1) yet lies in the plane x1 = 0.

How the printed text was read: Theorem 2 is a Motzkin transposition theorem, {A z < d} is
inconsistent iff some alpha >= 0, alpha != 0 has alpha^T A = 0 and alpha^T d <= 0 (printed
"alpha > 0"; nonnegative and nonzero is what the theorem needs). With alpha = zeta this is (8)-(9):
a point sum zeta_i q_i of cone(Q) on the x3-axis at or below the origin. For (15) the d is negated,
so (11) must read sum gamma_i w_i3 >= 0 (the OCR prints "<= 0" twice): a point at or above the
origin. Proposition 3 with the STRICT systems therefore says only that the x3-axis meets conv(Q)
on both sides of the origin, i.e. that the origin is in conv(Q), possibly on its boundary; the
strict interior needs the non-strict systems to be inconsistent, as above. (The printed "Cy <= k"
is C y <= k; "q_ii" is the paper's primitive wrench w_ij.)

The conservative margin
-----------------------
On the boundary of closure (origin on a facet of conv(Q)) a system is consistent with equality,
and rounding can tip it either way. So the test is run with every inequality relaxed by
``delta = tol.paper_margin * s``, where s = max_i |q_i| is the point scale: {A z <= d + delta}
and {A z <= -d + delta} must be empty and, for every z with max(|z1|, |z2|) = 1, some a_i . z
must exceed delta. A c that almost separates (max_i c . q_i <= delta with c normalized so that
max(|c1|, |c2|, |c3|) >= 1) is thus enough to deny closure: the verdict is "closure" only when
the origin is inside conv(Q) with a depth of at least about ``tol.paper_margin`` times the
point scale. A grasp that is not form-closure is never called form-closure.

The lifted form for Method 2 (the paper's y and C y <= k)
---------------------------------------------------------
With lambda in R^P (P = 2n: (lambda_1^1, lambda_2^1, ..., lambda_2^n)), the torques are affine,
T(lambda) = T0 + sum_k lambda_k dT_k, and so are the reduced points,
Q(lambda) = Q0 + sum_k lambda_k Q_k with Q0 = M T0^T and Q_k = M dT_k^T (M from the reduction,
which does not depend on lambda). The inequality a_i(lambda) . z -+ d_i(lambda) <= 0 is linear in
y = (lambda (P), z1, z2, lambda z1 (P), lambda z2 (P)), of size 3P + 2 = 6n + 2 (the paper's):

- system "plus" (A z <= +d, the paper's (14)): row i of C is
  (-Q_k[i, 2] for k, Q0[i, 0], Q0[i, 1], Q_k[i, 0] for k, Q_k[i, 1] for k), and k_i = +Q0[i, 2];
- system "minus" (A z <= -d, the paper's (15)): row i of C is
  (+Q_k[i, 2] for k, Q0[i, 0], Q0[i, 1], Q_k[i, 0] for k, Q_k[i, 1] for k), and k_i = -Q0[i, 2].

``C @ lifted_state(lam, z) - k`` equals ``A(lam) z -+ d(lam)`` row by row.
"""

from dataclasses import dataclass

import numpy as np

from formclosure_core.closure.emptiness import is_empty
from formclosure_core.closure.reduction import FORCE_DIM
from formclosure_core.tolerances import DEFAULT_TOLERANCES

REASON_OK = 'ok'
REASON_DEGENERATE = 'degenerate_points'
REASON_PROJECTION = 'projection_not_spanning'
REASON_SYSTEM_14 = 'system_14_consistent'
REASON_SYSTEM_15 = 'system_15_consistent'


@dataclass(frozen=True)
class Proposition3:
    """
    Outcome of the Proposition 3 test on reduced points.

    Attributes
    ----------
    closure : bool
        True when the origin is inside conv(Q) with the documented margin.
    reason : str
        ``'ok'``, ``'degenerate_points'`` (no point farther than ``tol.zero`` from the origin),
        ``'projection_not_spanning'`` (c3 = 0 case), ``'system_14_consistent'``
        (A z <= d + delta has a solution) or ``'system_15_consistent'`` (A z <= -d + delta).

    """

    closure: bool
    reason: str


def systems(Q):
    """
    Return the matrix and right-hand side of the paper's systems from reduced points.

    Parameters
    ----------
    Q : (K, 3) float
        Reduced points.

    Returns
    -------
    A : (K, 2) float
        ``Q[:, :2]``; system (14) is A z < d (or <=), system (15) is A z < -d.
    d : (K,) float
        ``Q[:, 2]``.

    """
    Q = np.asarray(Q, dtype=float)
    if Q.ndim != 2 or Q.shape[1] != 3 or not np.all(np.isfinite(Q)):
        raise ValueError('Q must be a finite (K, 3) array')
    return Q[:, :2], Q[:, 2]


def _interval_nonempty(alpha, beta):
    """Return True when some t in [-1, 1] has alpha_i t <= beta_i for every i."""
    lo, hi = -1.0, 1.0
    pos, neg, flat = alpha > 0, alpha < 0, alpha == 0
    if np.any(beta[flat] < 0):
        return False
    if pos.any():
        hi = min(hi, float(np.min(beta[pos] / alpha[pos])))
    if neg.any():
        lo = max(lo, float(np.max(beta[neg] / alpha[neg])))
    return lo <= hi


def projection_spans(A, delta):
    """
    Return True when every z with max(|z1|, |z2|) = 1 has some a_i . z > delta.

    The c3 = 0 case: with ``delta = 0`` this says that the rows of A positively span R^2. The
    square's four sides are four 1-D systems in t in [-1, 1], e.g. a_i1 + a_i2 t <= delta.

    Parameters
    ----------
    A : (K, 2) float
    delta : float
        Margin, >= 0, in the units of A.

    """
    A = np.asarray(A, dtype=float)
    for axis in (0, 1):
        other = 1 - axis
        for side in (1.0, -1.0):
            if _interval_nonempty(A[:, other], delta - side * A[:, axis]):
                return False
    return True


def point_scale(Q):
    """Return s = max_i |q_i| (0 for no points)."""
    Q = np.asarray(Q, dtype=float)
    return float(np.sqrt(np.max(np.sum(Q * Q, axis=1)))) if Q.shape[0] else 0.0


def proposition3(Q, tol=DEFAULT_TOLERANCES):
    """
    Decide whether the origin is strictly inside conv(Q), by the paper's two systems.

    Parameters
    ----------
    Q : (K, 3) float
        Reduced points.
    tol : Tolerances
        ``paper_margin`` (relative margin, see the module docstring) and ``zero``.

    Returns
    -------
    Proposition3

    Examples
    --------
    >>> cube = np.array([[1.0, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]])
    >>> proposition3(cube).closure, proposition3(cube[:5]).reason
    (True, 'system_14_consistent')

    """
    A, d = systems(Q)
    scale = point_scale(Q)
    if scale <= tol.zero:
        return Proposition3(False, REASON_DEGENERATE)
    delta = tol.paper_margin * scale
    if not projection_spans(A, delta):
        return Proposition3(False, REASON_PROJECTION)
    if not is_empty(A, d + delta, strict=False, tol=tol):
        return Proposition3(False, REASON_SYSTEM_14)
    if not is_empty(A, -d + delta, strict=False, tol=tol):
        return Proposition3(False, REASON_SYSTEM_15)
    return Proposition3(True, REASON_OK)


def lifted_state(lam, z):
    """
    Return the paper's lifted state y = (lambda, z1, z2, lambda z1, lambda z2).

    Parameters
    ----------
    lam : (P,) float
        Face coordinates (lambda_1^1, lambda_2^1, ..., lambda_2^n), mesh units.
    z : (2,) float
        The systems' unknown.

    Returns
    -------
    (3 P + 2,) float

    """
    lam = np.asarray(lam, dtype=float).ravel()
    z = np.asarray(z, dtype=float).ravel()
    return np.concatenate([lam, z, lam * z[0], lam * z[1]])


def lifted_systems(reduction, W0, dW, tol=DEFAULT_TOLERANCES):
    """
    Return the constant matrices of the lifted systems C y <= k (the paper's Method 2 form).

    Parameters
    ----------
    reduction : Reduction
        From ``reduce_forces(W0[:3])`` (status ``'ok'``).
    W0 : (6, N) float
        The wrench matrix at lambda = 0 (torque / L).
    dW : (P, 6, N) float
        dW[k] = dW / dlambda_k (per mesh unit of lambda_k); only the torque rows may be nonzero
        (forces do not depend on lambda). With the paper's lambda, P = 2n.
    tol : Tolerances
        ``force_residual``: how far the reduced points' forces M F^T may be from zero.

    Returns
    -------
    C_plus : (K, 3 P + 2) float
        Rows of system (14), A(lambda) z <= d(lambda), in y = ``lifted_state(lam, z)``.
    k_plus : (K,) float
    C_minus : (K, 3 P + 2) float
        Rows of system (15), A(lambda) z <= -d(lambda).
    k_minus : (K,) float

    Raises
    ------
    ValueError
        When shapes do not match, dW has force rows, or the reduction is not for W0's forces.

    """
    W0 = np.asarray(W0, dtype=float)
    dW = np.asarray(dW, dtype=float)
    n = reduction.n_columns
    if W0.shape != (6, n) or dW.ndim != 3 or dW.shape[1:] != (6, n):
        raise ValueError(f'W0 must be (6, {n}) and dW (P, 6, {n})')
    if np.any(dW[:, :FORCE_DIM] != 0.0):
        raise ValueError('dW must have zero force rows: forces do not depend on lambda')
    M = reduction.combination
    if M.shape[0] and np.abs(M @ W0[:FORCE_DIM].T).max() > tol.force_residual:
        raise ValueError('the reduction does not belong to the forces of W0')
    q0 = M @ W0[FORCE_DIM:].T                                   # (K, 3)
    qk = np.einsum('kn,pcn->pkc', M, dW[:, FORCE_DIM:])         # (P, K, 3)
    shared = [q0[:, :2], qk[:, :, 0].T, qk[:, :, 1].T]    # z1, z2, lambda z1, lambda z2
    c_plus = np.concatenate([-qk[:, :, 2].T] + shared, axis=1)
    c_minus = np.concatenate([qk[:, :, 2].T] + shared, axis=1)
    return c_plus, q0[:, 2].copy(), c_minus, -q0[:, 2]
