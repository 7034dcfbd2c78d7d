"""
Batched form-closure test: thousands of wrench matrices decided in one call.

Data form: ``W`` is (B, 6, N) float, the batch axis first; each ``W[b]`` is a wrench matrix as in
``wrench`` (columns w = (f, (p - c) x f / L), dimensionless). From the row space on, the working
arrays have the batch axis LAST ((k, N, B), (N, B)): reductions over a matrix's N columns then
run along a leading axis, several times faster in numpy. Every batch element gets the SAME
quantities as ``lp.reference_closure``: rank(W) and the LP margin

    t* = max t  s.t.  W alpha = 0,  sum(alpha) = 1,  alpha_i >= t,

and it is form-closure iff rank(W) = 6 and t* > ``tol.closure_margin``. Outside
``tol.agreement_band`` (|t*| > band) the verdicts are equal (tested on thousands of random
grasps); inside it they may differ by rounding, and this test is conservative there.

Why hand-written LP solvers: scipy's HiGHS solves one LP per call, and its per-call overhead
(milliseconds) dominates an LP with 7 equality rows. Two methods that take nearly the same short
sequence of steps for every element run here over the whole batch at once, in numpy (numba is
not a dependency): a dual simplex (a crash of 6 steps to a vertex, then about one pivot on
average, each step a few operations on (N, B) arrays) decides almost every element, and a
primal-dual interior-point method (Mehrotra predictor-corrector: per iteration one stacked 6 x 6
Cholesky factorization, two solves and a few (B, 6, N) products) takes the rest. On random
4 x 8 grasps the whole test takes about 10 us per grasp this way, against about 25 us with the
interior-point method alone (same machine, interleaved runs).

Steps (exact reformulations, no approximation). Steps 1 to 3 are taken in one for every element
where that is certain (``_centred_form``: one Cholesky QR of the wrenches about their mean gives
the standard form of step 3 directly, with the rank and feasibility tests of steps 1 and 2); the
others (rank deficient, infeasible or nearly so) take them one after another (``_plain_form``):

1. Row space (``_row_space``): Cholesky QR (twice) gives orthonormal rows R spanning W's row
   space wherever it proves rank 6 (a bound on the condition number); everywhere else a stacked
   SVD decides, with the rule of ``lp.wrench_rank``, and rows of negligible singular
   values are zeroed. W alpha = 0 iff R alpha = 0, and R is far better conditioned than W.
2. Feasibility (``_feasible``): the LP is feasible iff 1 is not in the row space of R (rank
   [W; 1^T] = rank W + 1). Otherwise all wrenches lie on an affine hyperplane off the origin (an
   open half-space) and t* = -inf, decided up front; such elements keep their places in the
   arrays with a stand-in copy of a feasible element's LP, whose result is discarded.
3. Standard form (``_standard_form``): with alpha = t 1 + s, s >= 0, the sum row gives
   t = (1 - 1^T s) / N, so the free variable t is eliminated (rather than kept in an augmented
   (8, 8) system): ``min 1^T s  s.t.  (R - r 1^T / N) s = -r / N,  s >= 0`` with r = R 1, and
   t* = (1 - 1^T s*) / N. The rows are then re-orthonormalized by a rank-one update, which keeps
   the normal equations well conditioned even when the LP is nearly infeasible. The LP is bounded
   (t* <= 1/N) and has an exactly feasible interior start (``_starting_point``).
4. Vertex path (``solve_vertex_lps``, elements of rank 6): the dual ``max b^T y, A^T y <= 1``
   is a polytope with y = 0 inside; a crash walks from there to a vertex and dual simplex pivots
   reach the optimal basis (x_B >= 0). Its vertex is accepted only when the interior-point
   method's own stopping measure (below) holds for it, computed afresh.
5. Interior point (``solve_standard_lps``) for every element the vertex path did not accept:
   per element stop when the relative residuals and duality gap are below ``IPM_STOP``;
   non-converged elements are reported.
6. Trust, then verify: s is projected onto {A s = b}, which gives alpha with R alpha = 0 and
   1^T alpha = 1 (``_certificate``), margin = min(alpha), and a closure claim is re-checked
   against the original W by the conditions of ``lp.verify_certificate`` (vectorized,
   ``verify_certificates``). An element whose LP was not solved (neither path accepted it), or
   whose certificate fails, is reported with ``converged`` False and is never called
   form-closure.

Page faults: every call maps its working set afresh (about 5 MB for 1,500 grasps of 4 x 8
edges), because glibc returns freed memory to the system between calls; on the machine measured
that cost about 3 ms per such call (about 1,300 faults). A process that calls this test often
can keep its heap (e.g. ``MALLOC_TRIM_THRESHOLD_`` and ``MALLOC_MMAP_THRESHOLD_`` set to a few
hundred MB in its environment; measured: 8 to 9 instead of 10 to 13 us per grasp, no faults);
the library sets nothing process-wide.

``reference_batched_closure`` is the plain path (a loop over the reference LP) beside it.
"""

from dataclasses import dataclass
import logging
from typing import Optional

import numpy as np

from formclosure_core.budget import batched_units, spend
from formclosure_core.closure.lp import reference_closure
from formclosure_core.tolerances import DEFAULT_TOLERANCES

LOGGER = logging.getLogger(__name__)

# The batch is decided in chunks of this many elements. Smaller chunks pay numpy's per-call
# overhead more often; larger ones need a working set of temporaries beyond the caches, which
# glibc's allocator also tends to return to the system after each call and page-fault back in
# on the next. Measured on 4 x 8 grasps, B = 8,192 (us per grasp, interleaved runs): chunks of
# 512: 10.1, 1024: 8.2, 2048: 7.5, 4096: 7.6, one chunk: 9.5.
BATCH_CHUNK = 2048
# ``batched_closure_stacks``: stacks are padded to widths that are multiples of this (columns);
# measured on the mixed stacks of real_objects_bench (3 to 6 contacts x 4 to 8 edges): 14 us a
# grasp with widths of 10s, against 15 us with 16, 24, 32, 48, 22 us with all at 48 and 22 us
# with one call per shape (CPU time, one maths thread).
PAD_STEP = 10

# The fast rank test accepts rank 6 only when its lower bound on s_min / s_max exceeds the rank
# cut-off (``tol.rank_relative``) by this factor, so rounding cannot put it on the wrong side of
# the cut-off; every other element is decided by the SVD, as in ``lp.wrench_rank``.
RANK_CERTAINTY = 1000.0

# One Cholesky QR pass leaves rows orthonormal to about eps kappa^2; below this bound on kappa
# (1e-10 then) the second pass is skipped. Typical grasps have kappa around 10 to 100.
CHOLESKY_QR_ONE_PASS = 1e3

# Fewer elements than this that the centred form is not sure of take the stacked SVD straight
# away (``_plain_form``): about 10 us an element, against a fixed cost of about 0.2 ms for the
# Cholesky QR route at any size (measured on 150 grasps of 4 x 8 edges).
PLAIN_SVD_BELOW = 16

# Interior-point settings. These are solver internals, not grasp tolerances: the stopping test
# makes the relative residuals and duality gap far smaller than ``agreement_band`` (1e-5), so the
# verdict is decided by the LP margin, not by when the iteration stopped.
IPM_MAX_ITERATIONS = 60
# Relative primal residual, dual residual and duality gap at which an element stops.
IPM_STOP = 1e-8
# An element whose stopping measure has not improved for this many iterations is stopped (near
# degenerate optima, rounding in the normal equations eventually makes the steps worse).
IPM_STALL = 4
# Fraction of the step to the boundary of the positive orthant (keeps iterates interior).
IPM_STEP_TO_BOUNDARY = 0.9995

# A Cholesky pivot that has cancelled to below this fraction of its diagonal entry is treated as
# zero (about the relative rounding of the entry) ...
CHOLESKY_PIVOT_FLOOR = 1e-14
# ... and replaced by this, so the corresponding solution component becomes negligible.
CHOLESKY_HUGE_PIVOT = 1e128
# Stacked 6 x 6 Cholesky factorizations of fewer matrices than this go to LAPACK (one call per
# matrix), and their triangular inverses too below the second bound; larger batches take the
# column loop. Measured (us, 6 x 6, B matrices): B = 4: loop 94, LAPACK 23; B = 64: loop 96,
# LAPACK and the row loop for the inverse 64 (LAPACK's inverse 91); B = 150: loop 117 against
# 96, not worth a failed attempt where some matrix is singular (LAPACK raises for the stack).
LAPACK_CHOLESKY_BELOW = 64
LAPACK_INVERSE_BELOW = 32


@dataclass(frozen=True)
class _IpmOutput:
    """Per-element results of ``solve_standard_lps``, filled as elements stop."""

    x: np.ndarray
    converged: np.ndarray
    iterations: np.ndarray


@dataclass(frozen=True)
class BatchVerdict:
    """
    Outcome of the batched test, one entry per batch element.

    Attributes
    ----------
    form_closure : (B,) bool
        True only when rank 6, converged, margin above ``tol.closure_margin`` and the certificate
        re-checks against W.
    margin : (B,) float
        The LP margin t* (dimensionless): ``-inf`` when the LP is infeasible (all wrenches in an
        open half-space), ``nan`` when the element did not converge.
    rank : (B,) int
        Numerical rank of each W (``lp.wrench_rank``'s rule).
    converged : (B,) bool
        False when the interior-point method hit its iteration limit, broke down, or produced a
        closure certificate that failed verification. Such elements are not form-closure.
    weights : (B, N) float or None
        The LP's optimal alpha (sum 1, each at least the margin), meaningful where
        ``form_closure`` (the verified certificate); nan where the LP was infeasible or not
        solved. None from the plain path.

    """

    form_closure: np.ndarray
    margin: np.ndarray
    rank: np.ndarray
    converged: np.ndarray
    weights: Optional[np.ndarray] = None

    def __len__(self):
        """Return the batch size B."""
        return int(self.form_closure.shape[0])

    @property
    def n_unconverged(self):
        """Return how many elements did not converge (and were therefore called not closure)."""
        return int(np.count_nonzero(~self.converged))


def _check_batch(W):
    """Return W as a float (B, 6, N) array, or raise ValueError."""
    W = np.asarray(W, dtype=float)
    if W.ndim != 3 or W.shape[1] != 6 or not np.isfinite(W).all():
        raise ValueError('W must be a finite (B, 6, N) array')
    return W


def _row_space_svd(W, tol):
    """
    Return rank(W) and orthonormal rows spanning each W's row space, by a stacked SVD.

    The plain path (LAPACK per matrix); ``_row_space`` uses it where the fast path is unsure.

    Returns
    -------
    rank : (B,) int
        ``lp.wrench_rank``'s rule: singular values above ``tol.rank_relative`` times
        the largest, and 0 when the largest is at most ``tol.zero``.
    rows : (B, k, N) float
        k = min(6, N); rows of singular values at or below the rank cut-off are zero.
    removed : (B, k) bool
        Which rows were zeroed.

    """
    _, sing, vh = np.linalg.svd(W, full_matrices=False)
    top = sing[:, :1]
    keep = (sing > tol.rank_relative * top) & (top > tol.zero)
    rank = np.count_nonzero(keep, axis=1)
    return rank, vh * keep[..., None], ~keep


def _frobenius(M):
    """
    Return the Frobenius norms of stacked matrices M (B, i, j), (B,).

    By einsum, without a temporary M * M: a (B, 6, N) temporary is page-faulted in afresh on
    every call (measured: about 1,200 faults, 3.5 ms, on 1,500 grasps of 4 x 8 edges).
    """
    return np.sqrt(np.einsum('bij,bij->b', M, M))


def _cholesky_qr_pass(W, out=None):
    """
    Return (L^-1 W, L^-1, replaced) for G = W W^T = L L^T; L^-1 is (B, 6, 6).

    L^-1 W (B, 6, N) is written to ``out`` when given (any strides: ``np.matmul`` writes a
    transposed view without a temporary).
    """
    inv, replaced = _inverse_cholesky(np.matmul(W, np.swapaxes(W, 1, 2)))
    inv = np.ascontiguousarray(np.moveaxis(inv, -1, 0))
    return np.matmul(inv, W, out=out), inv, replaced


def _cholesky_qr(W, out):
    """
    Write Q (B, 6, N) to ``out`` and return T^-1 (B, 6, 6): W = T Q, Q's rows orthonormal.

    Cholesky QR. A second output (B,) bool flags where a Gram matrix was numerically singular
    (a Cholesky pivot replaced): there Q and T^-1 mean nothing.

    A pass factors G = W W^T = L L^T and replaces W by L^-1 W; its rows are orthonormal up to
    about eps kappa(W)^2. Where the bound kappa <= ||W||_F ||L^-1||_F exceeds
    ``CHOLESKY_QR_ONE_PASS``, a second pass restores orthonormality to rounding (true whenever
    kappa is below about 1e8, Yamamoto et al., 2015; ``_surely_full_rank`` accepts at most
    1 / (``RANK_CERTAINTY`` ``rank_relative``)). Hand-written because each pass is a few passes
    over the batch, where a stacked SVD or QR calls LAPACK once per 6 x N matrix.
    """
    rows, inv_t, singular = _cholesky_qr_pass(W, out)
    bound = _frobenius(W) * _frobenius(inv_t)
    again = np.flatnonzero(~(bound <= CHOLESKY_QR_ONE_PASS))
    if again.size:
        rows_2, inv_2, replaced = _cholesky_qr_pass(rows[again])
        rows[again], inv_t[again] = rows_2, np.matmul(inv_2, inv_t[again])
        singular[again] |= replaced
    return inv_t, singular


def _surely_full_rank(W, inv_t, tol):
    """
    Return where rank 6 is certain, given T^-1 from ``_cholesky_qr`` (W = T Q).

    T has W's singular values, so s_max >= ||W||_F / sqrt(6) and
    s_min / s_max >= 1 / (||W||_F ||T^-1||_F). Rank 6 is certain when the first exceeds
    ``tol.zero`` and the second exceeds ``RANK_CERTAINTY`` times ``tol.rank_relative``.
    """
    k = W.shape[1]
    fro = _frobenius(W)
    bound = fro * _frobenius(inv_t) * RANK_CERTAINTY * tol.rank_relative
    return (fro / np.sqrt(k) > tol.zero) & (bound < 1.0)


def _row_space(W, tol):
    """
    Return rank(W) and orthonormal rows spanning each W's row space (see ``_row_space_svd``).

    Fast path: Cholesky QR wherever it proves rank 6; the SVD decides the rest (rank-deficient
    or nearly so, or N < 6). Both give the same rank and the same row space.

    Returns
    -------
    rank : (B,) int
    rows : (k, N, B) float
        BATCH AXIS LAST, the layout of the rest of the test (written so, without a batch-first
        copy: one array of this size fewer to page-fault in per call).
    removed : (B, k) bool

    """
    batch, k, n = W.shape
    if n < k:
        rank, rows, removed = _row_space_svd(W, tol)
        return rank, np.ascontiguousarray(np.moveaxis(rows, 0, -1)), removed
    rows = np.empty((k, n, batch))
    with np.errstate(divide='ignore', invalid='ignore', over='ignore'):
        inv_t, singular = _cholesky_qr(W, np.moveaxis(rows, -1, 0))
        sure = _surely_full_rank(W, inv_t, tol) & ~singular
    rank = np.full(batch, k)
    removed = np.zeros((batch, k), dtype=bool)
    if not sure.all():
        unsure = np.flatnonzero(~sure)
        rank[unsure], rows_svd, removed[unsure] = _row_space_svd(W[unsure], tol)
        rows[..., unsure] = np.moveaxis(rows_svd, 0, -1)
    return rank, rows, removed


def _ones_outside(rows):
    """
    Return r = R 1 (k, B) and q = 1 - R^T R 1 (N, B), the part of 1 outside the row space of R.

    ``rows`` is (k, N, B), batch axis last. The LP is feasible iff q != 0 (``_feasible``); q
    also enters ``_standard_form``.
    """
    r = rows.sum(axis=1)
    return r, 1.0 - np.einsum('knb,kb->nb', rows, r)


def _feasible(ones_out, tol):
    """
    Return whether sum(alpha) = 1, R alpha = 0 has a solution (1 not in the row space of R).

    |q| / sqrt(N), with q = ``ones_out`` (N, B) the component of 1 orthogonal to the row space,
    is compared with ``tol.rank_relative``: it is (up to a factor sqrt(2)) the smallest singular
    value of [R; 1^T / sqrt(N)], so this is the rank rule applied to rank([W; 1^T]).
    """
    n = ones_out.shape[0]
    return np.sqrt(np.einsum('nb,nb->b', ones_out, ones_out) / n) > tol.rank_relative


def _standard_form(rows, r, ones_out):
    """
    Turn ``rows`` into A, in place, and return (A, b) of ``min 1^T s, A s = b, s >= 0``.

    The LP is equivalent to the margin LP. The constraint (R - r 1^T / N) s = -r / N (r = R 1)
    has Gram matrix I - r r^T / N, whose smallest eigenvalue sigma^2 = 1 - |r|^2 / N = |q|^2 / N
    is tiny when the LP is nearly infeasible. Both sides are multiplied by its inverse square
    root, S = I + c r r^T / |r|^2 with c = 1 / sigma - 1 (the same feasible set), so that A has
    orthonormal rows and the normal equations of the interior-point method are conditioned by
    its iterates alone. Since r^T R = (1 - q)^T, this is A = R + u 1^T - v q^T with
    v = c r / |r|^2, u = v - r / (N sigma).

    Parameters
    ----------
    rows : (k, N, B) float
        Orthonormal (or zero) rows R with W alpha = 0 iff R alpha = 0, batch axis last;
        overwritten by A. Every element must be feasible (1 outside the span: ``_feasible``).
    r, ones_out : (k, B), (N, B) float
        From ``_ones_outside``.

    Returns
    -------
    A : (k, N, B) float
        S (R - r 1^T / N), the same array as ``rows``: orthonormal (or zero) rows.
    b : (k, B) float
        -S r / N = -r / (N sigma).

    """
    n = rows.shape[1]
    sigma = np.sqrt(np.einsum('nb,nb->b', ones_out, ones_out) / n)
    r2 = np.einsum('kb,kb->b', r, r)
    v = np.divide((1.0 / sigma - 1.0) * r, r2, out=np.zeros_like(r), where=r2 > 0.0)
    u = v - r / (n * sigma)
    # Row by row: a (k, N, B) temporary for v q^T costs more in page faults than its arithmetic.
    for i in range(rows.shape[0]):
        rows[i] += u[i]
        rows[i] -= v[i] * ones_out
    return rows, -r / (n * sigma)


def _centred_form(W, tol):
    """
    Return the standard form of ``_standard_form`` straight from W, and where it is certain.

    The fast path of steps 1 to 3. With alpha = t 1 + s and c = W 1 / N (the wrenches' mean),
    W alpha = 0 and 1^T alpha = 1 read (W - c 1^T) s = -c, t = (1 - 1^T s) / N. One Cholesky
    QR of the centred wrenches, W - c 1^T = T A, gives A with orthonormal rows and A 1 = 0 (its
    rows are orthogonal to 1), and b = -T^-1 c: the same constraint set as ``_standard_form``'s
    (A and b differ from its by a rotation of the k rows), without the row space of W, the
    rank-one update and their passes over (k, N, B) arrays. The Gram matrix of the centred
    wrenches is W W^T - N c c^T and A = T^-1 W + b 1^T, so the centred matrix is never formed.

    Certainty, checked per element (elsewhere ``_plain_form`` decides):

    - rank 6: W^T y = (W - c 1^T)^T y + (c . y) 1 with orthogonal parts, so s_min(W) is at
      least s_min(T) >= 1 / ||T^-1||_F, and ``_surely_full_rank``'s test applies with this T.
    - feasible: the part q of 1 outside W's row space has |q|^2 / N = 1 / (1 + N |b|^2) (the
      minimum over y of |1 - W^T y|^2, written in z = T^T y: |z|^2 + N (1 + b . z)^2), so
      ``_feasible``'s rule is sqrt of that > ``tol.rank_relative``.
    - the Gram matrix came out positive definite (no pivot replaced).

    One pass is taken where the orthonormality bound ||W||_F ||T^-1||_F is at most
    ``CHOLESKY_QR_ONE_PASS`` (the Gram matrix's rounding is relative to ||W||_F^2, not to the
    centred matrix's norm, which the bound therefore uses), two elsewhere, as ``_cholesky_qr``.

    Parameters
    ----------
    W : (B, 6, N) float
        N > 6.
    tol : Tolerances

    Returns
    -------
    A : (6, N, B) float
        Batch axis last; meaningful where ``sure``.
    b : (6, B) float
    sure : (B,) bool

    """
    batch, k, n = W.shape
    A = np.empty((k, n, batch))
    total = np.matmul(W, np.ones(n))                                  # N c
    gram = np.matmul(W, np.swapaxes(W, 1, 2))
    fro = np.sqrt(np.einsum('bii->b', gram))                          # ||W||_F
    gram -= total[:, :, None] * (total[:, None, :] / n)
    with np.errstate(divide='ignore', invalid='ignore', over='ignore'):
        inv, singular = _inverse_cholesky(gram)
        b = np.einsum('ijb,bj->ib', inv, total) / -n
        inv = np.ascontiguousarray(np.moveaxis(inv, -1, 0))
        np.matmul(inv, W, out=np.moveaxis(A, -1, 0))
        A += b[:, None, :]
        bound = fro * _frobenius(inv)
        # no second pass where the first already rules certainty out: ``bound`` is accurate to
        # about eps ||W||_F^2 / s_min^2 (1e-4 at the certainty limit); in practice these are
        # the elements with an infeasible LP (rank 5 once centred)
        again = np.flatnonzero(~(bound <= CHOLESKY_QR_ONE_PASS) & ~singular
                               & (bound * (RANK_CERTAINTY * tol.rank_relative) < 2.0))
        if again.size:
            rows_2, inv_2, replaced = _cholesky_qr_pass(np.moveaxis(A[..., again], -1, 0))
            A[..., again] = np.moveaxis(rows_2, 0, -1)
            b[:, again] = np.einsum('bij,jb->ib', inv_2, b[:, again])
            bound[again] = fro[again] * _frobenius(np.matmul(inv_2, inv[again]))
            singular[again] |= replaced
        feasible = 1.0 / np.sqrt(1.0 + n * np.einsum('kb,kb->b', b, b)) > tol.rank_relative
        sure = ((fro / np.sqrt(k) > tol.zero) & (bound * (RANK_CERTAINTY * tol.rank_relative) < 1.0)
                & feasible & ~singular)
    return A, b, sure


def _plain_form(W, tol):
    """
    Return (rank, feasible, removed, A, b) by steps 1 to 3 one after another (the plain path).

    For the elements ``_centred_form`` is not sure of: rank deficient or nearly so, nearly or
    wholly infeasible, or N <= 6. Below ``PLAIN_SVD_BELOW`` elements the stacked SVD takes the
    row space directly (the Cholesky QR's fixed cost exceeds it there; both give the same rank
    and row space). A and b (k, N, B), (k, B) are batch-last and meaningless where not feasible.
    """
    if W.shape[0] < PLAIN_SVD_BELOW:
        rank, rows, removed = _row_space_svd(W, tol)
        rows = np.ascontiguousarray(np.moveaxis(rows, 0, -1))
    else:
        rank, rows, removed = _row_space(W, tol)
    r, ones_out = _ones_outside(rows)
    feasible = _feasible(ones_out, tol)
    if not feasible.any():   # the usual case: all wrenches in an open half-space
        return rank, feasible, removed, rows, r
    with np.errstate(divide='ignore', invalid='ignore'):
        A, b = _standard_form(rows, r, ones_out)
    return rank, feasible, removed, A, b


def _inverse_cholesky(M):
    """
    Return the inverses of the lower Cholesky factors of stacked positive semi-definite matrices.

    A pivot that cancels to below ``CHOLESKY_PIVOT_FLOOR`` of its diagonal entry (a direction
    the iterate has made singular) is replaced by ``CHOLESKY_HUGE_PIVOT``, which zeroes that
    component of the solution instead of dividing by rounding noise (the safeguard of LIPSOL and
    PCx). Never raises. Two routes give the same factor (up to rounding), chosen by batch size:
    ``_inverse_cholesky_by_columns`` (numpy operations over the whole batch, a fixed cost of
    about 0.1 ms) and, below ``LAPACK_CHOLESKY_BELOW`` elements, LAPACK's per-matrix Cholesky
    (``_inverse_cholesky_lapack``), which hands the elements with a replaced pivot to the first.

    Parameters
    ----------
    M : (B, k, k) float

    Returns
    -------
    inv : (k, k, B) float
        The lower-triangular inverse of L, where L L^T = M (up to the replaced pivots).
    replaced : (B,) bool
        Where a pivot was replaced (M numerically singular).

    """
    if M.shape[0] >= LAPACK_CHOLESKY_BELOW:
        return _inverse_cholesky_by_columns(M)
    try:
        L = np.linalg.cholesky(M)
    except np.linalg.LinAlgError:   # some M not positive definite: pivots to replace
        return _inverse_cholesky_by_columns(M)
    return _inverse_cholesky_lapack(M, L)


def _inverse_cholesky_lapack(M, L):
    """
    Return ``_inverse_cholesky(M)`` given LAPACK's Cholesky factors L (B, k, k) of M.

    Elements whose pivot L_jj^2 is below ``CHOLESKY_PIVOT_FLOOR`` M_jj (or nan) are redone by
    ``_inverse_cholesky_by_columns``, which replaces it. Below ``LAPACK_INVERSE_BELOW``
    elements L is inverted by LAPACK too (per matrix), above by ``_lower_inverse``.
    """
    pivots = np.einsum('bii->bi', L)
    replaced = (~(pivots * pivots > CHOLESKY_PIVOT_FLOOR * np.einsum('bii->bi', M))).any(axis=1)
    if M.shape[0] < LAPACK_INVERSE_BELOW:
        inv = np.ascontiguousarray(np.moveaxis(np.tril(np.linalg.inv(L)), 0, -1))
    else:
        inv = _lower_inverse(np.ascontiguousarray(np.moveaxis(L, 0, -1)))
    if replaced.any():
        inv[..., replaced], replaced[replaced] = _inverse_cholesky_by_columns(M[replaced])
    return inv, replaced


def _inverse_cholesky_by_columns(M):
    """
    Return ``_inverse_cholesky(M)`` by a loop over the k columns.

    Hand-written because numpy's stacked ``linalg.cholesky``/``solve`` call LAPACK once per 6 x 6
    matrix, and that per-call overhead dominates on large batches; each step here is a numpy
    operation over the whole batch (batch axis last, contiguous).
    """
    k = M.shape[1]
    M = np.ascontiguousarray(np.moveaxis(M, 0, -1))
    L = np.zeros_like(M)
    replaced = np.zeros(M.shape[-1], dtype=bool)
    for j in range(k):
        col = M[j:, j] - np.einsum('ipb,pb->ib', L[j:, :j], L[j, :j])
        small = ~(col[0] > CHOLESKY_PIVOT_FLOOR * M[j, j])
        replaced |= small
        root = np.sqrt(np.where(small, CHOLESKY_HUGE_PIVOT, col[0]))
        L[j + 1:, j] = col[1:] / root
        L[j, j] = root
    return _lower_inverse(L), replaced


def _lower_inverse(L):
    """Return the inverses of stacked lower-triangular matrices L (k, k, B) (row by row)."""
    inv = np.zeros_like(L)
    for i in range(L.shape[0]):
        inv[i, i] = 1.0 / L[i, i]
        inv[i, :i] = -np.einsum('pb,pjb->jb', L[i, :i], inv[:i, :i]) * inv[i, i]
    return inv


def _inverse_cholesky_solve(inv, rhs):
    """Solve M v = rhs given ``inv`` (k, k, B) from ``_inverse_cholesky`` and rhs (B, k)."""
    half = np.einsum('ijb,bj->ib', inv, rhs)
    return np.einsum('jib,jb->bi', inv, half)


def _normal_matrix(A, d, removed):
    """Return A diag(d) A^T, with 1 on the diagonal of removed (all-zero) rows, (B, k, k)."""
    M = np.matmul(A * d[:, None, :], np.swapaxes(A, 1, 2))
    k = A.shape[1]
    M[:, np.arange(k), np.arange(k)] += removed
    return M


def _starting_point(A, b):
    """
    Return a feasible interior starting point (x, y, z, A^T y) for ``min 1^T x, A x = b, x >= 0``.

    A has orthonormal (or zero) rows and A 1 = 0 (``_standard_form``), so x = A^T b + c 1 solves
    A x = b for every c; c is chosen so that min(x) = 1/N (the scale of s at alpha = 1/N). The
    dual point y = 0, z = 1 is feasible because the cost is 1. On random 4 x 8 grasps this needs
    about 0.4 iterations fewer on average than Mehrotra's generic starting heuristic.
    """
    n = A.shape[-1]
    x = np.einsum('bkn,bk->bn', A, b)
    x = x + (1.0 / n - x.min(axis=1))[:, None]
    return x, np.zeros(b.shape), np.ones_like(x), np.zeros_like(x)


def _newton(A, inv, rhs_vector, rp, rd):
    """
    Return (dy, dz, A^T dy) of a Newton step given the inverse Cholesky factor of A D A^T.

    The step solves A dx = rp, A^T dy + dz = rd, Z dx + X dz = rc with d = x / z; the caller
    passes ``rhs_vector`` = d rd - rc / z (B, N) and forms dx = rc / z - d dz itself.
    """
    dy = _inverse_cholesky_solve(inv, rp + np.einsum('bkn,bn->bk', A, rhs_vector))
    atdy = np.einsum('bkn,bk->bn', A, dy)
    return dy, rd - atdy, atdy


def _row_dot(u, v):
    """Return the row-wise dot products of two (B, N) arrays, (B,)."""
    return np.einsum('bn,bn->b', u, v)


def _max_step(v, dv):
    """Return the largest step in [0, 1] keeping v + step dv >= 0, per row (v > 0)."""
    steepest = np.min(dv / v, axis=1)
    return np.where(steepest < -1.0, -1.0 / steepest, 1.0)


def _stopping_measure(primal_sq, b_sq, dual_sq, n, cx, by):
    """
    Return the stopping measure of both LP paths, (B,): the largest of three relative errors.

    From per-element |b - A x|^2, |b|^2, |1 - A^T y - z|^2, N, 1^T x and b^T y: the relative
    primal residual |rp| / sqrt(1 + |b|^2), the relative dual residual |rd| / sqrt(1 + N) and
    the relative duality gap |1^T x - b^T y| / (1 + |1^T x|).
    """
    gap = np.abs(cx - by) / (1.0 + np.abs(cx))
    primal = np.sqrt(primal_sq / (1.0 + b_sq))
    dual = np.sqrt(dual_sq / (1.0 + n))
    return np.maximum(np.maximum(primal, dual), gap)


def _measure(A, b, state):
    """
    Return the residuals and the stopping measure of an iterate (x, y, z, A^T y).

    Returns
    -------
    rp : (B, k) float
        b - A x.
    rd : (B, N) float
        1 - A^T y - z.
    measure : (B,) float
        ``_stopping_measure``.

    """
    x, y, z, aty = state
    rp, rd = b - np.einsum('bkn,bn->bk', A, x), 1.0 - aty - z
    return rp, rd, _stopping_measure(np.sum(rp * rp, axis=1), np.sum(b * b, axis=1),
                                     _row_dot(rd, rd), x.shape[1], np.einsum('bn->b', x),
                                     np.sum(b * y, axis=1))


def _mehrotra_step(A, removed, state, rp, rd):
    """
    Take one predictor-corrector step from ``state`` = (x, y, z, A^T y); return the next.

    A^T y is carried along (A^T dy is a by-product of the step) instead of recomputed, which
    saves a pass over A per step; ``solve_standard_lps`` recomputes it before accepting
    convergence. The affine step has rc = -x z, so rc / z = -x; the centring-corrector step has
    rc / z = g - x with g = (sigma mu - dx_aff dz_aff) / z.
    """
    x, y, z, aty = state
    xz = x * z
    d = x / z
    inv, _ = _inverse_cholesky(_normal_matrix(A, d, removed))
    affine = d * rd + x
    _, dza, _ = _newton(A, inv, affine, rp, rd)
    dxa = -x - d * dza
    ap, ad = _max_step(x, dxa), _max_step(z, dza)
    # mean((x + ap dxa)(z + ad dza)), using z dxa + x dza = -x z for the affine step.
    xdz, dxdz = _row_dot(x, dza), dxa * dza
    sum_xz = np.einsum('bn->b', xz)
    mu_aff = (sum_xz * (1.0 - ap) + (ad - ap) * xdz + ap * ad * np.einsum('bn->b', dxdz))
    mu = sum_xz / x.shape[1]
    sigma = (np.maximum(mu_aff, 0.0) / x.shape[1] / mu) ** 3
    g = ((sigma * mu)[:, None] - dxdz) / z
    dy, dz, atdy = _newton(A, inv, affine - g, rp, rd)
    dx = g - x - d * dz
    ap = (IPM_STEP_TO_BOUNDARY * _max_step(x, dx))[:, None]
    ad = (IPM_STEP_TO_BOUNDARY * _max_step(z, dz))[:, None]
    return x + ap * dx, y + ad * dy, z + ad * dz, aty + ad * atdy


def _recheck(A, b, state, rp, rd, measure):
    """
    Recompute A^T y exactly where ``measure`` claims convergence; return the update.

    Returns (state, rp, rd, measure) with the exact values substituted for those elements.
    """
    claim = np.flatnonzero(measure <= IPM_STOP)
    if claim.size == 0:
        return state, rp, rd, measure
    x, y, z, aty = state
    exact = (x[claim], y[claim], z[claim], np.einsum('bkn,bk->bn', A[claim], y[claim]))
    aty, rp, rd, measure = aty.copy(), rp.copy(), rd.copy(), measure.copy()
    rp[claim], rd[claim], measure[claim] = _measure(A[claim], b[claim], exact)
    aty[claim] = exact[3]
    return (x, y, z, aty), rp, rd, measure


def solve_standard_lps(A, b, removed):
    """
    Solve ``min 1^T x  s.t.  A x = b,  x >= 0`` for a stack of LPs by Mehrotra's method.

    Each element stops as converged when its stopping measure (largest of the relative primal
    residual, dual residual and duality gap, with exactly recomputed residuals) is at most
    ``IPM_STOP``; it stops as not converged when the measure has not improved for
    ``IPM_STALL`` iterations (rounding has taken over) or at ``IPM_MAX_ITERATIONS``.

    Parameters
    ----------
    A : (B, k, N) float
        Constraint rows; rows flagged in ``removed`` must be all zero (with b zero there).
    b : (B, k) float
    removed : (B, k) bool

    Returns
    -------
    x : (B, N) float
        Primal solutions (the last iterate).
    converged : (B,) bool
    iterations : (B,) int
        Iterations used per element.

    """
    batch = A.shape[0]
    removed = removed.astype(float)
    out = _IpmOutput(np.full((batch, A.shape[2]), np.nan), np.zeros(batch, dtype=bool),
                     np.zeros(batch, dtype=int))
    idx = np.arange(batch)
    state = _starting_point(A, b)
    best, stall = np.full(batch, np.inf), np.zeros(batch, dtype=int)
    for it in range(IPM_MAX_ITERATIONS + 1):
        state, rp, rd, measure = _recheck(A, b, state, *_measure(A, b, state))
        improved = measure < best
        best = np.where(improved, measure, best)
        stall = np.where(improved, 0, stall + 1)
        done = measure <= IPM_STOP
        stop = done | (stall >= IPM_STALL) | (it == IPM_MAX_ITERATIONS)
        if stop.any():
            where = idx[stop]
            out.x[where], out.converged[where] = state[0][stop], done[stop]
            out.iterations[where] = it
            if stop.all():
                break
            go = ~stop
            A, b, removed, rp, rd, idx, best, stall = (
                v[go] for v in (A, b, removed, rp, rd, idx, best, stall))
            state = tuple(v[go] for v in state)
        with np.errstate(divide='ignore', invalid='ignore', over='ignore'):
            state = _mehrotra_step(A, removed, state, rp, rd)
    return out.x, out.converged, out.iterations


# ----------------------------------------------------------------------------------------------
# Vertex path: a vectorized dual simplex on the same standard-form LPs.
#
# The dual of ``min 1^T x  s.t.  A x = b,  x >= 0`` is ``max b^T y  s.t.  A^T y <= 1``: a
# polytope in R^k (bounded, since A 1 = 0 and A has full row rank), with y = 0 strictly inside.
# A crash walks from y = 0 along the objective (projected onto the null space of the rows met so
# far) to a vertex in k steps; dual simplex pivots then move along edges to the optimal vertex,
# where x_B = A_B^-1 b >= 0. On random 4 x 8 grasps the crash's vertex needs about 1.2 pivots on
# average (at most about 10), and each step is a handful of operations on (N, B) arrays: no
# normal matrix, no factorization per step. Hand-written for the same reason as the IPM: the
# LPs are tiny, and one vectorized pivot serves the whole batch.

# A step is bounded only by rows whose rate a_j^T p exceeds this times |p| (rows of A have norm
# at most 1, so smaller rates are rounding of zero).
SIMPLEX_PIVOT = 1e-12
# At a degenerate vertex a basic x_j that is zero can come out as -1e-17: x_B counts as
# nonnegative down to -this times max(1, max|x_B|); the verification measures what that costs.
SIMPLEX_FEASIBLE = 1e-12
# Elements that need more pivots than this after the crash are left to the IPM.
SIMPLEX_MAX_PIVOTS = 30


@dataclass(frozen=True)
class _Vertex:
    """
    Working state of the dual simplex, batch axis last; the arrays are updated in place.

    The dual point y itself is not kept: its slacks carry the walk, and the final y is
    A_B^-T 1 from the final basis.

    Attributes
    ----------
    slack : (N, B) float
        1 - A^T y of the current dual point y, kept >= 0 (rounding clipped); inf on the basis
        (where it is zero), which keeps those rows out of the ratio tests.
    basis : (k, B) int
        The basis's columns, in the order of the rows of ``inverse``.
    inverse : (k, k, B) float
        A_B^-1 (row i belongs to basis[i]).

    """

    slack: np.ndarray
    basis: np.ndarray
    inverse: np.ndarray

    def take(self, keep):
        """Return the state of the columns where ``keep`` (B,) bool is True."""
        return _Vertex(*(v.compress(keep, axis=-1) for v in
                         (self.slack, self.basis, self.inverse)))


def _columns_at(A, q):
    """Return column q[b] of A[..., b] for each b: A (k, N, B), q (B,) int -> (k, B)."""
    return A[:, q, np.arange(q.size)]


def _first_minimum(v):
    """
    Return (index, value) of the first minimum of each column of v (n, B), ignoring nan.

    ``np.argmin`` along a leading axis is several times slower than a minimum, a comparison
    and ``np.argmax`` of the booleans (measured: 108 us against 35 us on (32, 1024)).
    """
    low = np.fmin.reduce(v, axis=0)
    return (v == low).argmax(axis=0), low


def _ratio_test(slack, rate, scale):
    """
    Return (q, theta): the first row met along a direction, and the step to it.

    ``rate`` (N, B) is a_j^T p and ``slack`` (N, B) >= 0 is 1 - a_j^T y. Only rows with rate >
    ``SIMPLEX_PIVOT`` ``scale`` (|p|) bound the step theta = min slack_j / rate_j, computed as
    1 / max rate_j / slack_j: the other rows' rates are zeroed, which gives them 0 (or nan for
    0 / 0, which ``np.fmax`` skips), and a row met at once (slack 0) gives inf, theta 0. theta
    is inf (or -inf, or nan) where no row bounds the step. Rows in the basis have slack inf
    (``_Vertex``), which gives them 0: they are left out. (This order of operations measured 5
    to 10% faster for the whole test than a ``np.where`` and a minimum; a masked
    ``np.divide(..., where=)`` is three times slower than the product and the division.)
    """
    inverse = rate * (rate > SIMPLEX_PIVOT * scale) / slack
    high = np.fmax.reduce(inverse, axis=0)
    return (inverse == high).argmax(axis=0), 1.0 / high


def _outside_span(Q, v):
    """Return v minus its projection on the orthonormal columns Q (k, j, B), twice (stable)."""
    for _ in range(2):
        v = v - np.einsum('kib,ib->kb', Q, np.einsum('kib,kb->ib', Q, v))
    return v


def _crash_direction(Q, p, floor):
    """
    Return (p, |p|): the direction p (k, B), b projected off the active rows' span Q (k, j, B).

    ``p`` comes from the previous step, already projected off all but Q's last column, so one
    projection on that column suffices. Rows in the basis are left out of the ratio tests
    (``_crash``), so p need not be orthogonal to them beyond rounding. Where
    p vanishes (|p| <= ``floor``: b in the span, the objective constant on the face), a fixed
    generic vector projected off Q is used instead, which keeps the objective.
    """
    if Q.shape[1]:
        last = Q[:, -1]
        p = p - last * np.einsum('kb,kb->b', last, p)
    norm = np.sqrt(np.einsum('kb,kb->b', p, p))
    flat = norm <= floor
    if flat.any():
        generic = np.broadcast_to(np.linspace(1.0, 2.0, p.shape[0])[:, None], p.shape)
        p = np.where(flat, _outside_span(Q, generic), p)
        norm = np.sqrt(np.einsum('kb,kb->b', p, p))
    return p, norm


def _upper_inverse(R):
    """Return the inverses of stacked upper-triangular matrices R (k, k, B) (back substitution)."""
    k = R.shape[0]
    inv = np.zeros_like(R)
    for i in range(k - 1, -1, -1):
        inv[i, i] = 1.0 / R[i, i]
        inv[i, i + 1:] = -np.einsum('pb,pjb->jb', R[i, i + 1:], inv[i + 1:, i + 1:]) * inv[i, i]
    return inv


def _crash(A, b):
    """
    Walk from y = 0 to a vertex of {A^T y <= 1} in k steps; return (_Vertex, failed (B,) bool).

    Step j moves along the objective projected off the j rows met so far (Gram-Schmidt basis
    Q, with A_B = Q R) to the first row met, which joins the basis: its slack is set to inf,
    which leaves it out of later ratio tests whatever rounding does to its rate. A_B^-1 =
    R^-1 Q^T at the end. ``failed`` marks elements where no row bounded a step (rounding only).
    """
    k, n, batch = A.shape
    slack, basis = np.ones((n, batch)), np.zeros((k, batch), dtype=int)
    Q, R = np.zeros((k, k, batch)), np.zeros((k, k, batch))
    failed = np.zeros(batch, dtype=bool)
    elements = np.arange(batch)
    p, floor = b, SIMPLEX_PIVOT * np.sqrt(np.einsum('kb,kb->b', b, b))
    for j in range(k):
        p, norm = _crash_direction(Q[:, :j], p, floor)
        rate = np.einsum('knb,kb->nb', A, p)
        q, theta = _ratio_test(slack, rate, norm)
        bounded = np.isfinite(theta)
        failed |= ~bounded
        slack -= np.where(bounded, theta, 0.0) * rate
        np.maximum(slack, 0.0, out=slack)
        slack[q, elements] = np.inf
        basis[j] = q
        _add_column(Q, R, j, _columns_at(A, q))
    inverse = np.einsum('ijb,kjb->ikb', _upper_inverse(R), Q)
    return _Vertex(slack, basis, inverse), failed


def _add_column(Q, R, j, column):
    """Append ``column`` (k, B) as column j of A_B = Q R (Gram-Schmidt twice), in place."""
    if j:
        v = _outside_span(Q[:, :j], column)
        R[:j, j] = np.einsum('kib,kb->ib', Q[:, :j], column - v)
    else:
        v = column
    R[j, j] = np.sqrt(np.einsum('kb,kb->b', v, v))
    Q[:, j] = v / R[j, j]


def _leaving(b, vertex):
    """Return (r, optimal): the basis row with the most negative x_B, and whether x_B >= 0."""
    x_basic = np.einsum('ijb,jb->ib', vertex.inverse, b)
    r, lowest = _first_minimum(x_basic)
    # max(1, max x_B) in place of max(1, max |x_B|): where they differ, lowest <= -1 fails both
    top = np.maximum(1.0, x_basic.max(axis=0))
    return r, lowest >= -SIMPLEX_FEASIBLE * top


def _pivot(A, vertex, r):
    """
    Take one dual simplex pivot in place: basis row r (B,) leaves, the first row met enters.

    The direction p = -(row r of A_B^-1) keeps the other basic rows active and frees row r,
    raising b^T y by -x_B[r] per unit step. Returns where no row bounded the step.
    """
    # plain fancy indexing by element: np.take_along_axis / np.put_along_axis build their index
    # arrays in Python on every call (about 10 us each, several per pivot)
    elements = np.arange(r.size)
    rho = vertex.inverse[r, :, elements].T
    rate = np.einsum('knb,kb->nb', A, -rho)     # negated on (k, B), not on (N, B)
    q, theta = _ratio_test(vertex.slack, rate, np.sqrt(np.einsum('kb,kb->b', rho, rho)))
    unbounded = ~np.isfinite(theta)
    theta = np.where(unbounded, 0.0, theta)
    slack = vertex.slack
    slack -= theta * rate
    np.maximum(slack, 0.0, out=slack)
    # the leaving row's rate is -1 (rho . a_r = 1): its slack is theta; the entering row's is
    # inf (out of the ratio tests, as in ``_crash``)
    vertex.slack[vertex.basis[r, elements], elements] = theta
    vertex.slack[q, elements] = np.inf
    vertex.basis[r, elements] = q
    w = np.einsum('ijb,jb->ib', vertex.inverse, _columns_at(A, q))
    row = rho / w[r, elements]
    vertex.inverse[...] -= w[:, None, :] * row[None]
    vertex.inverse[r, :, elements] = row.T
    return unbounded


def _dual_simplex(A, b, vertex):
    """
    Pivot every element to an optimal basis; return (basis (k, B), inverse (k, k, B), optimal).

    Elements stop when x_B >= 0 (optimal), when no row bounds a step, or after
    ``SIMPLEX_MAX_PIVOTS`` pivots (``optimal`` False for the last two).
    """
    batch = b.shape[1]
    basis, inverse = vertex.basis.copy(), vertex.inverse.copy()
    optimal = np.zeros(batch, dtype=bool)
    index = np.arange(batch)
    for pivots in range(SIMPLEX_MAX_PIVOTS + 1):
        r, done = _leaving(b, vertex)
        stop = done | (pivots == SIMPLEX_MAX_PIVOTS)
        if stop.any():
            where = index[stop]
            basis[:, where], inverse[..., where] = vertex.basis[:, stop], vertex.inverse[..., stop]
            optimal[where] = done[stop]
            if stop.all():
                break
            go = ~stop
            A, b, vertex, r, index = (A.compress(go, axis=-1), b[:, go], vertex.take(go),
                                      r[go], index[go])
        stuck = _pivot(A, vertex, r)
        if stuck.any():
            index, vertex, A, b = index[~stuck], vertex.take(~stuck), A[..., ~stuck], b[:, ~stuck]
    return basis, inverse, optimal


def _vertex_solution(A, b, basis, inverse):
    """
    Return (x (N, B), measure (B,)) of final bases, batch axis last.

    x_B = A_B^-1 b clipped at 0, y = A_B^-T 1 and z = max(1 - A^T y, 0), with A x and A^T y
    computed afresh: ``measure`` is the IPM's own ``_stopping_measure`` of that point.
    """
    x = np.zeros(A.shape[1:])
    x[basis, np.arange(x.shape[1])] = np.maximum(np.einsum('ijb,jb->ib', inverse, b), 0.0)
    y = np.einsum('ijb->jb', inverse)
    rp = b - np.einsum('knb,nb->kb', A, x)
    rd = np.minimum(1.0 - np.einsum('knb,kb->nb', A, y), 0.0)    # 1 - A^T y - z
    measure = _stopping_measure(np.einsum('kb,kb->b', rp, rp), np.einsum('kb,kb->b', b, b),
                                np.einsum('nb,nb->b', rd, rd), x.shape[0], x.sum(axis=0),
                                np.einsum('kb,kb->b', b, y))
    return x, measure


def _vertex_lps(A, b):
    """
    Return (x (N, B), accepted (B,)) by the vertex path; A (k, N, B) and b (k, B), batch last.

    An element is accepted only when the crash and pivots succeeded and the vertex meets the
    stopping measure at ``IPM_STOP``, as an IPM iterate would.
    """
    with np.errstate(divide='ignore', invalid='ignore', over='ignore'):
        vertex, failed = _crash(A, b)
        basis, inverse, optimal = _dual_simplex(A, b, vertex)
        x, measure = _vertex_solution(A, b, basis, inverse)
    return x, optimal & ~failed & (measure <= IPM_STOP)


def solve_vertex_lps(A, b):
    """
    Solve ``min 1^T x  s.t.  A x = b,  x >= 0`` for full-rank LPs by a vectorized dual simplex.

    The crash and pivots of the section above, then the IPM's stopping measure on the vertex
    found (exact products): an element is ``accepted`` only when that measure is at most
    ``IPM_STOP``, as an IPM iterate would be. The others are for ``solve_standard_lps``.

    Parameters
    ----------
    A : (B, k, N) float
        Orthonormal rows with A 1 = 0 (``_standard_form``, no removed rows); batch axis first.
    b : (B, k) float

    Returns
    -------
    x : (B, N) float
        Vertex solutions (meaningful where accepted).
    accepted : (B,) bool

    """
    x, accepted = _vertex_lps(np.ascontiguousarray(np.moveaxis(A, 0, -1)),
                              np.ascontiguousarray(b.T))
    return x.T, accepted


def _solve_lps(A, b, removed):
    """
    Return (x (N, F), converged (F,)) of the standard-form LPs: vertex path, then the IPM.

    A (k, N, F) and b (k, F) have the batch axis last (``_standard_form``). Elements with all
    k rows (rank 6) go to the vertex path (``solve_vertex_lps``); those it does not accept, and
    those with removed rows, are solved by ``solve_standard_lps``.
    """
    full = ~removed.any(axis=1)
    x = np.full(A.shape[1:], np.nan)
    converged = np.zeros(A.shape[-1], dtype=bool)
    if full.all():
        x, converged = _vertex_lps(A, b)
    elif full.any():
        x[:, full], converged[full] = _vertex_lps(A.compress(full, axis=-1), b[:, full])
    rest = ~converged
    if rest.any():
        x_rest, converged[rest], _ = solve_standard_lps(
            np.moveaxis(A.compress(rest, axis=-1), -1, 0), b[:, rest].T, removed[rest])
        x[:, rest] = x_rest.T
    return x, converged


def _certificate(A, b, s):
    """
    Return alpha (N, F) with R alpha = 0 and 1^T alpha = 1 from a solution s of the standard form.

    s is first projected onto {A s = b} (A has orthonormal rows; batch axis last), then
    alpha = s + (1 - 1^T s) / N 1. A s = b is (R - r 1^T / N) s = -r / N up to the invertible
    S of ``_standard_form``, i.e. R alpha = 0, and 1^T alpha = 1 holds by construction.
    """
    s = s + np.einsum('knb,kb->nb', A, b - np.einsum('knb,nb->kb', A, s))
    return s + (1.0 - s.sum(axis=0)) / s.shape[0]


def verify_certificates(W, alpha, margin, tol=DEFAULT_TOLERANCES):
    """
    Re-check closure certificates, vectorized ``lp.verify_certificate``.

    Parameters
    ----------
    W : (B, 6, N) float
    alpha : (B, N) float
        Weights claimed to satisfy W alpha = 0, sum(alpha) = 1, alpha >= margin.
    margin : (B,) float
    tol : Tolerances
        ``closure_margin``, ``certificate_alpha_slack``, ``certificate_sum`` and
        ``certificate_residual``: the fields ``lp.verify_certificate`` reads.

    Returns
    -------
    (B,) bool
        True where margin > ``closure_margin``, min(alpha) >= margin -
        ``certificate_alpha_slack``, |sum(alpha) - 1| <= ``certificate_sum`` and
        max|W alpha| / max(1, max|W|) <= ``certificate_residual`` * margin.

    """
    if W.shape[0] == 0:
        return np.zeros(0, dtype=bool)
    scale = np.maximum(1.0, np.max(np.abs(W), axis=(1, 2), initial=0.0))
    with np.errstate(invalid='ignore'):
        residual = np.max(np.abs(np.einsum('bdn,bn->bd', W, alpha)), axis=1) / scale
        return ((margin > tol.closure_margin)
                & (np.min(alpha, axis=1) >= margin - tol.certificate_alpha_slack)
                & (np.abs(np.sum(alpha, axis=1) - 1.0) <= tol.certificate_sum)
                & (residual <= tol.certificate_residual * margin))


def _solve_margins(W, A, b, removed, feasible, rank, tol):
    """
    Return margin, converged, form_closure and failed (certificate), all (B,), and alpha (N, B).

    A (k, N, B) and b (k, B) are the standard form (batch axis last; overwritten where not
    feasible). Infeasible elements get margin -inf (converged). A closure claim (rank 6,
    converged, margin > ``tol.closure_margin``) stands only if its certificate verifies against
    W; if it does not, the element is reported as not converged with margin nan.
    """
    batch = W.shape[0]
    if not feasible.any():
        return (np.full(batch, -np.inf), np.ones(batch, dtype=bool),
                np.zeros(batch, dtype=bool), np.zeros(batch, dtype=bool),
                np.full((W.shape[2], batch), np.nan))
    removed = _stand_in_for_infeasible(feasible, A, b, removed)
    s, ok = _solve_lps(A, b, removed)
    with np.errstate(invalid='ignore'):
        alpha = _certificate(A, b, s)
        t = np.where(ok, alpha.min(axis=0), np.nan)
    claim = feasible & (rank == 6) & ok & (t > tol.closure_margin)
    closure = np.zeros(batch, dtype=bool)
    closure[claim] = verify_certificates(W[claim], alpha[:, claim].T, t[claim], tol)
    failed = claim & ~closure
    margin = np.where(feasible, np.where(failed, np.nan, t), -np.inf)
    alpha[:, ~(feasible & ok)] = np.nan
    return margin, ~feasible | (ok & ~failed), closure, failed, alpha


def _stand_in_for_infeasible(feasible, A, b, removed):
    """
    Give every infeasible element a copy of a feasible element's standard form, in place.

    Their verdict is already known (margin -inf); a stand-in LP keeps them in the arrays at the
    cost of solving it, where dropping them would copy the largest array (and page-fault it
    in). Returns ``removed`` with the stand-ins' rows.
    """
    stand_in = np.flatnonzero(~feasible)
    if stand_in.size == 0:
        return removed
    donor = int(np.flatnonzero(feasible)[0])
    for v in (A, b):
        v[..., stand_in] = v[..., donor:donor + 1]
    removed = removed.copy()
    removed[stand_in] = removed[donor]
    return removed


def batched_closure(W, tol=DEFAULT_TOLERANCES):
    """
    Decide form-closure of a stack of wrench matrices at once.

    Parameters
    ----------
    W : (B, 6, N) float
        Wrench matrices (torque divided by L), batch axis first; not modified.
    tol : Tolerances
        ``rank_relative``, ``zero``, ``closure_margin``.

    Returns
    -------
    BatchVerdict
        Same verdict as ``lp.reference_closure`` on each element wherever
        |t*| > ``tol.agreement_band``; conservative (not closure) inside it and wherever the
        iteration did not converge.

    Raises
    ------
    ValueError
        When W is not a finite (B, 6, N) array.

    Examples
    --------
    >>> import numpy as np
    >>> W = np.stack([np.hstack([np.eye(6), -np.ones((6, 1))]),
    ...               np.hstack([np.eye(6), np.ones((6, 1))])])
    >>> batched_closure(W).form_closure.tolist()
    [True, False]

    """
    W = _check_batch(W)
    batch, n = W.shape[0], W.shape[2]
    spend(batched_units(batch))  # search work (``budget``)
    if batch == 0 or n == 0:
        rank = np.zeros(batch, dtype=int)
        return BatchVerdict(np.zeros(batch, dtype=bool), np.full(batch, -np.inf), rank,
                            np.ones(batch, dtype=bool), np.full((batch, n), np.nan))
    parts = [_decide_chunk(W[i:i + BATCH_CHUNK], tol) for i in range(0, batch, BATCH_CHUNK)]
    closure, margin, rank, converged, failed, alpha = (np.concatenate(f) for f in zip(*parts))
    if not converged.all():
        LOGGER.debug('batched_closure: %d of %d elements did not converge (%d failed the '
                     'certificate check)', np.count_nonzero(~converged), batch,
                     np.count_nonzero(failed))
    return BatchVerdict(closure, margin, rank, converged, alpha)


def batched_closure_stacks(stacks, tol=DEFAULT_TOLERANCES, step=PAD_STEP):
    """
    Decide form-closure of stacks of different shapes in few calls, by padding columns.

    Each call of ``batched_closure`` pays a fixed cost (about a dozen rounds of array steps)
    however many grasps it decides, so stacks of many shapes (3 to 6 contacts x 4 to 8 edges)
    are decided together: a stack of N wrenches is padded to the next multiple of ``step``
    columns with copies of its own columns (column j again at N + j, cyclically) and every
    stack of the same padded width goes into one call. Copies change no verdict outside the
    agreement band: the padded LP's margin t' lies in [t* / c, t*] (c, the most copies of one
    column: at most 2 for N >= 7 and ``step`` 10, against a band of 100 closure margins), with
    the same sign, and the rank is unchanged. ``batched_closure`` on each stack is the plain
    path (a test compares them). Today the benchmarks' mixed stacks use it (``closure_bench``,
    ``real_objects_bench``): the synthesis decides stacks of one shape.

    Parameters
    ----------
    stacks : sequence of (B_i, 6, N_i) float
    tol : Tolerances
    step : int
        Padded widths are multiples of ``step`` (stacks of at most 6 columns are not padded).

    Returns
    -------
    list of BatchVerdict
        One per stack, for its own columns: ``form_closure``, ``rank`` and ``converged`` as
        ``batched_closure``'s outside the band; ``weights`` the padded LP's alpha summed over
        each column's copies (a closure certificate of the stack's own W: sum 1, W alpha = 0)
        and ``margin`` the padded LP's t', a lower bound of t* with its sign.

    """
    stacks = [_check_batch(stack) for stack in stacks]
    # at most 6 columns take the plain form (``_lp_form``): left as they are
    widths = [n if n <= 6 else -(-n // step) * step for n in (s.shape[2] for s in stacks)]
    out = [None] * len(stacks)
    for width in sorted(set(widths)):
        members = [i for i, w in enumerate(widths) if w == width]
        padded = [stacks[i][:, :, np.arange(width) % stacks[i].shape[2]] for i in members]
        verdict = batched_closure(np.concatenate(padded), tol)
        bounds = np.cumsum([0] + [len(p) for p in padded])
        for i, start, end in zip(members, bounds[:-1], bounds[1:]):
            n = stacks[i].shape[2]
            merge = np.arange(width)[:, None] % n == np.arange(n)[None, :]  # copy -> column
            weights = None if verdict.weights is None else verdict.weights[start:end] @ merge
            out[i] = BatchVerdict(verdict.form_closure[start:end], verdict.margin[start:end],
                                  verdict.rank[start:end], verdict.converged[start:end],
                                  weights)
    return out


def _decide_chunk(W, tol):
    """Return (form_closure, margin, rank, converged, failed, alpha (B, N)) for one chunk of W."""
    rank, feasible, removed, A, b = _lp_form(W, tol)
    margin, converged, closure, failed, alpha = _solve_margins(W, A, b, removed, feasible, rank,
                                                               tol)
    return closure, margin, rank, converged, failed, alpha.T


def _lp_form(W, tol):
    """
    Return (rank, feasible, removed, A, b): steps 1 to 3, by the centred form where it is sure.

    The elements ``_centred_form`` is not sure of are decided by ``_plain_form``; A (k, N, B)
    and b (k, B) are batch-last.
    """
    batch, k, n = W.shape
    if n <= k:
        return _plain_form(W, tol)
    A, b, sure = _centred_form(W, tol)
    rank, feasible = np.full(batch, k), np.ones(batch, dtype=bool)
    removed = np.zeros((batch, k), dtype=bool)
    unsure = np.flatnonzero(~sure)
    if unsure.size:
        rank[unsure], feasible[unsure], removed[unsure], A[..., unsure], b[:, unsure] = (
            _plain_form(W[unsure], tol))
    return rank, feasible, removed, A, b


def reference_batched_closure(W, tol=DEFAULT_TOLERANCES):
    """
    Decide form-closure of a stack of wrench matrices by looping over the reference LP.

    The plain path beside ``batched_closure``: one ``lp.reference_closure`` per element.
    ``converged`` is False where HiGHS reported a numerical failure.

    Parameters
    ----------
    W : (B, 6, N) float
    tol : Tolerances

    Returns
    -------
    BatchVerdict

    """
    W = _check_batch(W)
    verdicts = [reference_closure(w, tol) for w in W]
    return BatchVerdict(
        np.array([v.form_closure for v in verdicts], dtype=bool),
        np.array([v.margin for v in verdicts], dtype=float),
        np.array([v.rank for v in verdicts], dtype=int),
        np.array([v.status != 'numerical_failure' for v in verdicts], dtype=bool))
