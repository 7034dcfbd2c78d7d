"""
The reference form-closure test: a linear program solved by HiGHS.

W is (6, N) (columns: primitive wrenches, torque divided by L, see ``wrench``). The grasp is
form-closure iff W positively spans R^6, i.e. iff rank(W) = 6 and W alpha = 0 for some alpha with
every entry strictly positive (the origin strictly inside the convex hull of the columns).

The LP margin is ``t* = max t  s.t.  W alpha = 0, sum(alpha) = 1, alpha_i >= t``. t* > 0 iff a
strictly positive alpha exists; t* <= 1/N. It is reported so callers see how far from the
boundary a grasp is. Closure is claimed only when rank(W) = 6 and t* > ``tol.closure_margin``, and
only after the LP's alpha is checked again (``verify_certificate``): trust, then verify.

Two front ends pose the same LP to HiGHS's dual simplex, presolve off: ``lp_margin_highspy``
(HiGHS's own Python binding, one solver object per thread; about 0.25 ms a call for 32 wrenches)
and ``lp_margin_linprog`` (``scipy.optimize.linprog``, about 1.1 ms: most of it is scipy's option
checks and sparse-matrix set-up). ``lp_margin`` uses the first when highspy is installed (it is
in ``install_requires``) and the second otherwise, e.g. on a ROS install without it; the tests
check that they agree.

Nearly equal columns (a soft contact's +-gamma pair at gamma ~ 1e-9 L, or pyramid edges at mu ~
1e-9) make the LP degenerate: bases pairing two nearly equal columns are nearly singular, and for
W of rank below 6 its rows are nearly dependent (singular values ~ 1e-9 of the largest). HiGHS's
dual simplex, presolve off, then stops after a few iterations with model status ``kUnknown``
(measured: 369 of 7200 random soft grasps on the cube, 4 edges, gamma 1e-9 to 1e-3 and mu 0 to
1e-6; 338 of them of rank below 6). Those LPs are solved again (``RETRIES``): by HiGHS's interior
point method with crossover, presolve still off (367 of the 369), else with its presolve (the other
2; not first: presolve drops matrix entries below ``small_matrix_value``, 1e-9, which changes an
LP whose columns differ by that much). Merging columns that differ by at most a tolerance before
the LP was measured and rejected: exact duplicates alone fix 27 of the 369, merging within 1e-8
fixes 305, and merging changes the LP (its margin scales with the number of columns, and the
merged cone is another), so no tolerance fixes every case without moving some verdict. Where the
weights run to 1e7 (columns 1e-9 apart balancing each other) the answers depend on the solvers'
feasibility tolerances (1e-7): the simplex may find a margin of -3e7 where the interior point
method calls the same kind of LP infeasible; both are far from closure. The retries change no LP
that the first solve answers, and their closure claims pass ``verify_certificate`` like any.
A closure claim whose certificate fails is solved once more at feasibility tolerances 1e-10
(``REFINED``): the simplex keeps alpha >= t only to 1e-7, the certificate allows 1e-9.

The LP's row duals on ``W alpha = 0`` form a twist d (6,) with ``d . w_i <= t*`` for every column,
with equality where alpha_i > t* (``lp_margin_dual``): for t* < 0 a certificate that W does not
positively span R^6 (every column lies in the open half-space d . w < 0), and, by the envelope
theorem, the sensitivity ``d t* / d W = outer(d, alpha)`` wherever the optimal basis is unique.
"""

from dataclasses import dataclass
import threading
from typing import Optional

import numpy as np
from scipy.optimize import linprog

from formclosure_core.budget import spend
from formclosure_core.closure.wrench import checked_wrench_matrix
from formclosure_core.tolerances import DEFAULT_TOLERANCES

try:
    # The binding's core class, not the ``highspy.Highs`` wrapper: the wrapper installs a log
    # callback in its constructor, which prints HiGHS's banner on stdout before ``output_flag``
    # can be turned off (HiGHS issue 2749); that would corrupt the CLI's JSON on stdout.
    from highspy import _core as _highs
except ImportError:  # pragma: no cover - exercised only where highspy is not installed
    _highs = None

LP_BACKEND = 'highspy' if _highs is not None else 'scipy.optimize.linprog'
if _highs is not None:  # the array ``passModel``'s integer codes (``_MarginModel.pass_to``)
    _COLWISE = int(_highs.MatrixFormat.kColwise)
    _MINIMIZE = int(_highs.ObjSense.kMinimize)
# HiGHS options of the solves tried again, in turn, when the first (dual simplex, presolve off)
# ends neither optimal nor infeasible (the module docstring): interior point, then presolve.
RETRIES = ({'solver': 'ipm'}, {'presolve': 'on'})
# Feasibility tolerances of a closure verdict solved again because its certificate failed
# (``reference_closure``): HiGHS's defaults are 1e-7, the certificate allows alpha 1e-9 below t.
REFINED = {'primal_feasibility_tolerance': 1e-10, 'dual_feasibility_tolerance': 1e-10}
# linprog's methods and options for the same retries.
LINPROG_RETRIES = (('highs-ipm', {'presolve': False}), ('highs-ds', {'presolve': True}))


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
    dual : (6,) float or None
        The LP's twist d (see the module docstring), when the LP was solved.

    """

    form_closure: bool
    margin: float
    rank: int
    alpha: Optional[np.ndarray]
    status: str
    dual: Optional[np.ndarray] = None


def wrench_rank(W, tol=DEFAULT_TOLERANCES):
    """Return the numerical rank of a (6, N) wrench matrix (relative singular value cut-off)."""
    s = np.linalg.svd(np.asarray(W, dtype=float), compute_uv=False)
    if s.size == 0 or s[0] <= tol.zero:
        return 0
    return int(np.sum(s > tol.rank_relative * s[0]))


def margin_lp(W):
    """
    Return the margin LP of W in the 7-row form both front ends solve.

    alpha = s + t 1 with s >= 0 shrinks the 6 + N rows to 7 equality rows:
    ``W s + t (W 1) = 0,  1's + N t = 1,  s >= 0,  t <= 1/N`` (t free below); maximize t, i.e.
    minimize ``cost . (s, t)``. HiGHS's presolve costs more than it saves on an LP this small
    (measured with linprog: 1.8 ms per call with the original form and presolve, 1.1 ms with this
    one and none; same margins to 1e-15).

    Returns
    -------
    a_eq : (7, N + 1) float
    b_eq : (7,) float
    cost : (N + 1,) float
    upper_t : float
        1 / N, the bound on t.

    """
    W = np.asarray(W, dtype=float)
    d, n = W.shape
    a_eq = np.empty((d + 1, n + 1))
    a_eq[:d, :n] = W
    a_eq[:d, n] = W.sum(axis=1)
    a_eq[d, :n] = 1.0
    a_eq[d, n] = n
    b_eq = np.zeros(d + 1)
    b_eq[d] = 1.0
    cost = np.zeros(n + 1)
    cost[n] = -1.0
    return a_eq, b_eq, cost, 1.0 / n


def lp_margin(W):
    """
    Solve the margin LP with HiGHS (``lp_margin_highspy`` when installed, else linprog).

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
    return lp_margin_dual(W)[:2]


def lp_margin_dual(W, options=None, scaled=True):
    """
    Solve the margin LP as ``lp_margin``; also return its twist.

    ``options``: HiGHS options of the first solve (e.g. ``REFINED``), the thread's own else.
    ``scaled=False`` solves without HiGHS's matrix scaling: for callers that re-check the twist
    themselves (the proofs' lifted LPs of 1,000-5,000 columns, where scaling took half the
    solve: 5.0 -> 2.3 ms, measured on 150 of them; the margins agree within HiGHS's feasibility
    tolerance, to 2e-9 on those, and the twist may be another optimal one of a degenerate LP).
    Ignored without highspy.

    Returns
    -------
    margin : float
    alpha : (N,) float or None
    dual : (6,) float or None
        The row duals of ``W alpha = 0``: ``d . w_i <= margin`` for every column, with equality
        where ``alpha_i > margin`` (the module docstring). None when alpha is.

    """
    spend(1)  # one unit of search work (``budget``)
    if _highs is not None:
        return _margin_highspy(W, options, scaled)
    return _margin_linprog(W, options)  # pragma: no cover - only where highspy is not installed


def lp_margin_linprog(W):
    """Solve the margin LP through ``scipy.optimize.linprog(method='highs')``; as ``lp_margin``."""
    return _margin_linprog(W)[:2]


def lp_margin_highspy(W):
    """Solve the margin LP through HiGHS's own binding; as ``lp_margin``."""
    return _margin_highspy(W)[:2]


def _margin_linprog(W, options=None):
    """Return (margin, alpha, dual) through linprog; see ``lp_margin_dual``."""
    a_eq, b_eq, cost, upper_t = margin_lp(W)
    n = a_eq.shape[1] - 1
    bounds = [(0.0, None)] * n + [(None, upper_t)]
    res = linprog(cost, A_eq=a_eq, b_eq=b_eq, bounds=bounds, method='highs',
                  options={'presolve': False, **(options or {})})
    for method, retry in LINPROG_RETRIES:  # the degenerate LPs of the module docstring
        if res.status in (0, 2):
            break
        res = linprog(cost, A_eq=a_eq, b_eq=b_eq, bounds=bounds, method=method, options=retry)
    if res.status == 2:
        return -np.inf, None, None
    if res.status != 0:
        return np.nan, None, None
    t = float(res.x[n])
    return t, res.x[:n] + t, np.array(res.eqlin.marginals[:-1])


_THREAD = threading.local()
# LP models kept per thread, one per wrench-matrix shape (``_thread_template``).
TEMPLATES_PER_THREAD = 64


def _thread_solver(scaled=True):
    """
    Return this thread's HiGHS object (created silent, presolve off; never shared).

    ``scaled=False``: a second one with HiGHS's matrix scaling off, for the proofs' lifted LPs
    (``lp_margin_dual``).
    """
    name = 'highs' if scaled else 'highs_unscaled'
    solver = getattr(_THREAD, name, None)
    if solver is None:
        solver = _highs._Highs()
        solver.setOptionValue('output_flag', False)  # before any other call: no banner
        solver.setOptionValue('presolve', 'off')
        if not scaled:
            solver.setOptionValue('simplex_scale_strategy', 0)
        setattr(_THREAD, name, solver)
    return solver


def _column_values(W):
    """
    Return ``margin_lp(W)``'s a_eq column by column, flat (the values of HiGHS's colwise matrix).

    Written straight into that order: building a_eq and copying its transpose cost 10 us more.
    """
    d, n = W.shape
    values = np.empty((n + 1, d + 1))
    values[:n, :d] = W.T
    values[:n, d] = 1.0
    values[n, :d] = W.sum(axis=1)
    values[n, d] = n
    return values.ravel()


class _MarginModel:
    """
    ``margin_lp``'s LP for one wrench-matrix shape, as the arrays of HiGHS's array ``passModel``.

    Everything but a_eq's ``values`` depends on the shape alone. The arrays go to HiGHS through
    the buffer protocol: a ``HighsLp``'s vector fields copy an assigned numpy array element by
    element (1.1 ms for the 16,000 values of a 2,256-column LP, against 0.4 ms from a list; the
    whole LP 4.0 -> 2.1 ms through this path, the same solution, measured).
    """

    def __init__(self, W, infinity):
        a_eq, b_eq, cost, upper_t = margin_lp(W)
        self.rows, self.cols = a_eq.shape
        self.cost = np.ascontiguousarray(cost, dtype=float)
        self.lower = np.concatenate([np.zeros(self.cols - 1), [-infinity]])
        self.upper = np.concatenate([np.full(self.cols - 1, infinity), [upper_t]])
        self.b_eq = np.ascontiguousarray(b_eq, dtype=float)
        self.start = np.arange(0, self.rows * (self.cols + 1), self.rows, dtype=np.int32)
        self.index = np.tile(np.arange(self.rows, dtype=np.int32), self.cols)
        # every column continuous (0): HiGHS reads ``cols`` entries of this array whatever its
        # length (an empty one gave it garbage, measured), so it is given in full
        self.integrality = np.zeros(self.cols, dtype=np.int32)
        self.values = None  # a_eq column by column (``_column_values``), set before each solve

    def pass_to(self, solver):
        """Give the LP with the current ``values`` to ``solver``; return whether HiGHS took it."""
        status = solver.passModel(self.cols, self.rows, len(self.values), _COLWISE, _MINIMIZE,
                                  0.0, self.cost, self.lower, self.upper, self.b_eq, self.b_eq,
                                  self.start, self.index, self.values, self.integrality)
        return status != _highs.HighsStatus.kError


def _thread_template(solver, W):
    """
    Return this thread's ``_MarginModel`` for W's shape, ``values`` unset.

    Everything but a_eq's values depends on the shape alone, so the arrays are built on first
    use for a shape, not at every call.
    """
    templates = _THREAD.__dict__.setdefault('templates', {})
    model = templates.get(W.shape)
    if model is None:
        if len(templates) >= TEMPLATES_PER_THREAD:
            templates.clear()  # a memory bound: shapes come from requests
        model = templates[W.shape] = _MarginModel(W, solver.getInfinity())
    return model


def _margin_highspy(W, options=None, scaled=True):
    """Return (margin, alpha, dual) through highspy; see ``lp_margin_dual``."""
    if _highs is None:  # pragma: no cover
        raise RuntimeError('highspy is not installed')
    W = np.asarray(W, dtype=float)
    solver = _thread_solver(scaled)
    model = _thread_template(solver, W)
    model.values = _column_values(W)
    status = _solve(solver, model, options)
    for retry in RETRIES:  # the degenerate LPs of the module docstring
        if status in (_highs.HighsModelStatus.kOptimal, _highs.HighsModelStatus.kInfeasible):
            break
        status = _solve(solver, model, retry)
    if status == _highs.HighsModelStatus.kInfeasible:
        return -np.inf, None, None
    if status != _highs.HighsModelStatus.kOptimal:
        return np.nan, None, None
    solution = solver.getSolution()
    x = np.array(solution.col_value)
    t = float(x[-1])
    return t, x[:-1] + t, np.array(solution.row_dual[:-1])


def _solve(solver, model, options=None):
    """
    Return HiGHS's model status of ``model`` (``_MarginModel``) solved from scratch, with
    ``options`` for this solve.

    No basis is carried over from the previous call (same answer every time); the options are
    set back to the thread solver's own (``_thread_solver``) afterwards.
    """
    options = options or {}
    for name, value in options.items():
        solver.setOptionValue(name, value)
    try:
        solver.clearSolver()
        if not model.pass_to(solver):  # e.g. an infinite entry: a solver failure (nan margin)
            return _highs.HighsModelStatus.kModelError
        solver.run()
        return solver.getModelStatus()
    finally:
        for name in options:
            solver.setOptionValue(name, _DEFAULT_OPTIONS[name])


# The thread solver's own values of the options ``RETRIES`` change.
_DEFAULT_OPTIONS = {'presolve': 'off', 'solver': 'choose', 'primal_feasibility_tolerance': 1e-7,
                    'dual_feasibility_tolerance': 1e-7}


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
        ``certificate_residual`` (the same fields as ``batched.verify_certificates``).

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
    W = checked_wrench_matrix(W)
    rank = wrench_rank(W, tol)
    if W.shape[1] == 0:
        return ClosureVerdict(False, -np.inf, rank, None, 'infeasible')
    margin, alpha, dual = lp_margin_dual(W)
    if alpha is None:
        status = 'infeasible' if margin == -np.inf else 'numerical_failure'
        return ClosureVerdict(False, margin, rank, None, status)
    closure = rank == 6 and margin > tol.closure_margin
    if closure and not verify_certificate(W, alpha, margin, tol):
        return _refined(W, rank, (margin, alpha, dual), tol)
    return ClosureVerdict(closure, margin, rank, alpha, 'ok', dual)


def _refined(W, rank, first, tol):
    """
    Return the verdict of a closure LP whose certificate failed, solved again (``REFINED``).

    HiGHS's simplex keeps the bounds alpha >= t to its feasibility tolerance, 1e-7, while the
    certificate allows 1e-9 (``certificate_alpha_slack``): measured on soft grasps in certified
    regions (margins 0.023, alpha 6e-8 below t), the same LP at tolerances 1e-10 gives margins
    1e-9 lower whose certificates hold. When that one fails too, the first answer stands as
    ``numerical_failure`` (not closure).
    """
    margin, alpha, dual = lp_margin_dual(W, REFINED)
    if alpha is not None and margin > tol.closure_margin and \
            verify_certificate(W, alpha, margin, tol):
        return ClosureVerdict(True, margin, rank, alpha, 'ok', dual)
    return ClosureVerdict(False, first[0], rank, first[1], 'numerical_failure', first[2])
