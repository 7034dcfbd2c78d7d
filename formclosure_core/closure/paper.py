"""
The paper's form-closure test: Algorithm 1, then the two inequality systems (Proposition 3).

Data forms: ``W`` (6, N) float wrench matrix (columns w = (f, (p - c) x f / L), see ``wrench``);
``Q`` (K, 3) float reduced points (see ``reduction``). Steps of ``paper_closure``:

1. rank(W) = 6 (``lp.wrench_rank``); otherwise not form-closure.
2. Algorithm 1 on the force rows (``reduction.reduce_forces``, bit-identical columns merged); a
   group E+ or E- that is empty means the forces do not positively span R^3.
3. Q = M @ W[3:6].T and the test of ``inequality_systems.proposition3``: (14) and (15) in their
   non-strict form must both be inconsistent and the 2-D projection must positively span R^2,
   with the documented margin ``tol.paper_margin`` relative to the point scale max|q_i|, so that
   a grasp on the boundary of closure is never called form-closure.

``PaperVerdict.reason`` starts with a stable code word (``'ok'``, ``'rank_deficient'``,
``'forces_not_spanning'``, ``'degenerate_points'``, ``'projection_not_spanning'``,
``'system_14_consistent'``, ``'system_15_consistent'``), then details after ': ' where there are
any. ``'forces_not_spanning'`` does not depend on where the contacts sit on their faces: the
synthesis can report ``infeasible`` for it.

Outside ``tol.agreement_band`` around LP margin zero the verdict equals that of
``lp.reference_closure`` (tested on thousands of random grasps).
"""

from dataclasses import dataclass

import numpy as np

from formclosure_core.budget import spend
from formclosure_core.closure.inequality_systems import proposition3
from formclosure_core.closure.lp import wrench_rank
from formclosure_core.closure.reduction import groups_from_wrenches, reduce_forces, reduced_points
from formclosure_core.closure.wrench import checked_wrench_matrix
from formclosure_core.tolerances import DEFAULT_TOLERANCES

REASON_RANK = 'rank_deficient'
REASON_FORCES = 'forces_not_spanning'


@dataclass(frozen=True)
class PaperVerdict:
    """
    Outcome of the paper's test.

    Attributes
    ----------
    form_closure : bool
        True when the origin is inside the hull of the wrenches with the documented margin.
    reduced_points : int
        K, the number of 3-D points the reduction produced (0 when it stopped early).
    reason : str
        A code word (see the module docstring), then ': ' and details where there are any.

    """

    form_closure: bool
    reduced_points: int
    reason: str

    @property
    def code(self):
        """Return the code word of ``reason``."""
        return self.reason.split(':', 1)[0]


def paper_closure_reduced(Q, tol=DEFAULT_TOLERANCES):
    """
    Decide closure from reduced points Q, e.g. ``reduced_points(reduction, W(lambda))``.

    Parameters
    ----------
    Q : (K, 3) float
        Reduced points of a reduction with status ``'ok'``.
    tol : Tolerances
        ``paper_margin`` and ``zero``.

    Returns
    -------
    PaperVerdict

    """
    Q = np.asarray(Q, dtype=float)
    spend(1)  # one unit of search work (``budget``)
    result = proposition3(Q, tol)
    return PaperVerdict(result.closure, int(Q.shape[0]), result.reason)


def paper_closure(W, tol=DEFAULT_TOLERANCES, edges_per_contact=None):
    """
    Decide form-closure of a wrench matrix by the paper's method.

    Parameters
    ----------
    W : (6, N) float
        Wrench matrix, torque divided by L.
    tol : Tolerances
        ``rank_relative``, ``zero``, ``paper_margin``.
    edges_per_contact : int, optional
        m, when W comes from ``wrench.wrench_matrix`` (column i*m + j is edge j of contact i):
        enables the exact contact-face pruning of ``reduction.reduce_forces`` (fewer points for
        the inequality systems). Without it, bit-identical columns are merged and nothing else
        about the layout is assumed.

    Returns
    -------
    PaperVerdict

    Raises
    ------
    ValueError
        When W is not a finite (6, N) array.

    Examples
    --------
    >>> import numpy as np
    >>> paper_closure(np.hstack([np.eye(6), -np.ones((6, 1))])).form_closure
    True
    >>> paper_closure(np.eye(6)).code
    'forces_not_spanning'

    """
    W = checked_wrench_matrix(W)
    rank = wrench_rank(W, tol)
    if rank < 6:
        return PaperVerdict(False, 0, f'{REASON_RANK}: rank(W) = {rank} < 6')
    if edges_per_contact is None:
        reduction = reduce_forces(W[:3], tol, groups=groups_from_wrenches(W))
    else:
        reduction = reduce_forces(W[:3], tol, edges_per_contact=edges_per_contact)
    if not reduction.feasible:
        return PaperVerdict(False, 0, f'{REASON_FORCES}: {reduction.reason}')
    return paper_closure_reduced(reduced_points(reduction, W), tol)
