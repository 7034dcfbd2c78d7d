"""
The paper's Method 2 (its section 3.4.3): a potential field among the two fixed convex polytopes.

Lifted state. With the reduced points Q(lam) = M @ T(lam)^T (``reduction``, affine in lam), the
two inequality systems (14) and (15), ``A(lam) z < +-d(lam)`` with z in R^2, become linear in the
lifted state ``y = (lam, z1, z2, lam z1, lam z2)`` (6k + 2 coordinates for k free fingers):
``C y < k``, with C and k constant (``inequality_systems.lifted_systems``). Each system is a fixed
convex polytope, an obstacle: a grasp lam is not form-closure iff some z puts y(lam, z) inside
either one (the paper's Proposition 4).

Distance to an obstacle. Row i of a lifted system reads ``a_i(lam) . z <= b_i(lam)`` with
``(a_i, b_i) = (Q_i[:2], +-Q_i[2])``, the reduced point q_i(lam) up to the sign of its third entry.
For one lam, the signed depth of the obstacle is

    D(lam) = max over z (|z_i| <= Z_BOUND) of min_i (b_i - a_i . z) / |q_i(lam)|,

one LP in (z1, z2, s) (HiGHS through ``scipy.optimize.linprog``): D > 0 when the system is
strictly consistent (the grasp is inside the obstacle), D < 0 when it is not, and -D is then our
``rho(y)``: the smallest clearance of the separating-plane constraints, each normalized by its
point's length so that far and near points count alike. (The paper's Euclidean distance to
{C y <= k} in y-space would need a quadratic program per step, which scipy lacks, and it grows
without bound with z; this clearance has the same zero set.) Its gradient in lam comes from the
LP's dual (envelope theorem), so each step costs two LPs.

Potential. ``U(lam) = u(lam) / L^2 + U_rep``, with the paper's repulsion
``U_rep = eta / 2 (1 / rho - 1 / rho0)^2`` where ``rho <= rho0`` and 0 beyond, rho the smaller
clearance of the two obstacles. Steps of fixed length ``step * L`` along -grad U, projected into
the faces (``FreeFingers.clip``), halving the step when U does not decrease.

Escape. When the start lies inside an obstacle (the paper's two-step measure), the point first
moves along -grad D (the sum of the unit depth gradients of the obstacles that hold it: the way
to their nearest boundaries), doubling the step after a success and halving it after a failure,
until it is outside both; then the potential descent starts. A start that cannot escape
(the gradient vanishes, or the faces' edges stop it) is replaced by a seeded random point of the
faces (our addition: the paper does not say what to do then), until the time budget is spent.

Every visited point outside both obstacles by more than ``tol.agreement_band`` (both systems
inconsistent with a clearance: the paper's Proposition 3; points closer to the boundary tend to
fail the reference test) is a candidate; they are returned by increasing u for the reference-LP
confirmation.
"""

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linprog

from formclosure_core.budget import spend
from formclosure_core.closure.inequality_systems import lifted_systems, projection_spans
from formclosure_core.geometry.face_sampling import face_samples
from formclosure_core.synthesis.context import infeasibility, MAX_CONFIRMATIONS, MethodOutcome
from formclosure_core.synthesis.context import reduction_of

DEFAULT_ETA = 1e-3
DEFAULT_RHO0 = 0.05
DEFAULT_STEP = 0.02
DEFAULT_MAX_ITERATIONS = 200
# |z1|, |z2| bound of the depth LP: z parameterizes the separating plane normal (-z1, -z2, 1) of
# system (14); a bound keeps the LP bounded when the system's region is unbounded. Planes steeper
# than this are missed, which can only make a grasp look closure; the reference LP then decides.
Z_BOUND = 1e2
# A step shorter than this fraction of the first one ends a descent.
MIN_STEP_FRACTION = 1e-3
# Constraint generation in the depth LP: rows per round, and a bound on the rounds.
WORKING_ROWS = 48
MAX_ROUNDS = 50
# Steps (doubling after a success, halving after a failure) the escape tries before giving up.
ESCAPE_STEPS = 20


@dataclass(frozen=True)
class Obstacle:
    """
    One lifted system ``C y < k`` split by the lam-dependence of its columns.

    Attributes
    ----------
    lam : (R, 2k) float
        Columns of lam in y.
    z : (R, 2) float
        Columns of z1, z2.
    lam_z : (2, R, 2k) float
        Columns of lam z1 and lam z2.
    k : (R,) float
    zero : float
        Rows whose point |q_i(lam)| is at most ``zero`` times the largest are dropped (a point at
        the origin separates nothing).

    """

    lam: np.ndarray
    z: np.ndarray
    lam_z: np.ndarray
    k: np.ndarray
    zero: float

    @classmethod
    def from_lifted(cls, C, k, dim, zero):
        """Return the obstacle of ``C y <= k``, y = (lam, z1, z2, lam z1, lam z2), lam in R^dim."""
        C, k = np.asarray(C, dtype=float), np.asarray(k, dtype=float)
        lam_z = np.stack([C[:, dim + 2:2 * dim + 2], C[:, 2 * dim + 2:3 * dim + 2]])
        return cls(C[:, :dim], C[:, dim:dim + 2], lam_z, k, zero)

    def rows(self, lam):
        """Return a_i(lam) (R, 2), b_i(lam) (R,) and |q_i(lam)| (R,) of every row."""
        A = self.z + np.einsum('crj,j->rc', self.lam_z, lam)
        b = self.k - self.lam @ lam
        return A, b, np.sqrt(np.sum(A * A, axis=1) + b * b)

    def depth(self, lam, z_hint=None):
        """
        Return the signed depth D(lam), its gradient and the maximizing z.

        The LP has thousands of rows (one per reduced point) but three variables, so it is
        solved by constraint generation: first on the ``WORKING_ROWS`` rows with the least slack
        at ``z_hint`` (the previous z), then adding the most violated rows until none is; the
        answer is the LP's over every row (HiGHS on each small LP).

        Returns
        -------
        depth : float
            > 0 inside the obstacle (the system is strictly consistent), < 0 outside.
        gradient : (2k,) float
        z : (2,) float

        """
        A, b, scale = self.rows(lam)
        keep = np.flatnonzero(scale > self.zero * max(1.0, float(scale.max(initial=0.0))))
        if not len(keep):
            return -np.inf, np.zeros_like(lam), np.zeros(2)
        A, b, scale = A[keep], b[keep], scale[keep]
        z = np.zeros(2) if z_hint is None else np.asarray(z_hint, dtype=float)
        work = np.argsort((b - A @ z) / scale, kind='stable')[:WORKING_ROWS]
        for _ in range(MAX_ROUNDS):
            res = _depth_lp(A[work], b[work], scale[work])
            if res is None:
                return -np.inf, np.zeros_like(lam), z
            z, s = res.x[:2], res.x[2]
            violation = A @ z + s * scale - b
            worst = np.argsort(-violation, kind='stable')[:WORKING_ROWS]
            worst = worst[violation[worst] > self.zero * max(1.0, abs(s))]
            if not len(worst):
                break
            work = np.union1d(work, worst)
        pi = np.zeros(len(b))
        pi[work] = -res.ineqlin.marginals
        return float(s), self._gradient(lam, keep, A, b, scale, z, s, pi), z

    def _gradient(self, lam, keep, A, b, scale, z, s, pi):
        """Return dD/dlam by the envelope theorem from the LP's duals pi (R',)."""
        lam_z = self.lam_z[:, keep]
        dA = np.einsum('crj,c->rj', lam_z, z)                      # d(a_i . z) / dlam
        db = -self.lam[keep]                                       # d b_i / dlam
        dscale = np.einsum('rc,crj->rj', A, lam_z) + b[:, None] * db
        dscale /= scale[:, None]
        return -(pi @ (dA + s * dscale - db))


def _depth_lp(A, b, scale):
    """Solve max s s.t. A z + s scale <= b, |z| <= Z_BOUND; return the scipy result or None."""
    a_ub = np.hstack([A, scale[:, None]])
    bounds = [(-Z_BOUND, Z_BOUND)] * 2 + [(None, None)]
    spend(1)  # one unit of search work (``budget``)
    res = linprog([0.0, 0.0, -1.0], A_ub=a_ub, b_ub=b, bounds=bounds, method='highs')
    return res if res.status == 0 else None


def obstacles(ctx):
    """Return the two obstacles (systems (14) and (15) lifted), or None when infeasible."""
    reduction = reduction_of(ctx)
    if not reduction.feasible:
        return None
    c_plus, k_plus, c_minus, k_minus = lifted_systems(reduction, ctx.wrenches.base,
                                                      ctx.wrenches.slopes)
    dim = 2 * ctx.k
    zero = ctx.tol.zero
    return (Obstacle.from_lifted(c_plus, k_plus, dim, zero),
            Obstacle.from_lifted(c_minus, k_minus, dim, zero))


class _Walker:
    """The potential descent with its bookkeeping (evaluations, candidates, iterations)."""

    def __init__(self, ctx, pair):
        self.ctx, self.pair = ctx, pair
        self.length = float(ctx.problem.obj.characteristic_length)
        self.eta = float(ctx.option('eta', DEFAULT_ETA))
        self.rho0 = float(ctx.option('rho0', DEFAULT_RHO0))
        self.step = float(ctx.option('step', DEFAULT_STEP)) * self.length
        self.max_iterations = int(ctx.option('max_iterations', DEFAULT_MAX_ITERATIONS))
        self.evaluations = self.iterations = 0
        self.found = []
        self.z_hint = [None, None]

    def deepest(self, lam):
        """
        Return (D, grad D) of the deeper obstacle at lam; record lam when outside both.

        Inside (D >= 0) the gradient is the sum of the unit gradients of every obstacle that
        holds lam, the direction that leaves both fastest.
        """
        self.evaluations += 1
        depths = []
        for i, obstacle in enumerate(self.pair):
            depth, gradient, self.z_hint[i] = obstacle.depth(lam, self.z_hint[i])
            depths.append((depth, gradient))
        depth = max(d for d, _ in depths)
        if depth < -self.ctx.tol.agreement_band and self.spans(lam):
            self.found.append(np.array(lam))
            return depth, max(depths, key=lambda pair: pair[0])[1]
        depth = max(depth, 0.0)  # outside both, but separated by a plane with c3 = 0
        units = [g / n for d, g in depths
                 if d >= -self.ctx.tol.zero and (n := np.linalg.norm(g)) > 0.0]
        return depth, np.sum(units, axis=0) if units else np.zeros_like(lam)

    def spans(self, lam):
        """
        Return whether the projections a_i(lam) positively span R^2 (the case c3 = 0).

        A plane through the x3-axis that holds every reduced point is no obstacle of either
        system (z would be infinite); ``inequality_systems.projection_spans`` rules it out, with
        the margin of ``inequality_systems.proposition3``.
        """
        A, b, scale = self.pair[0].rows(lam)
        delta = self.ctx.tol.paper_margin * float(scale.max(initial=0.0))
        return projection_spans(A, delta)

    def potential(self, lam, depth, gradient):
        """Return U(lam) and grad U given the deeper obstacle's (D, grad D)."""
        objective = self.ctx.objective
        value = float(objective.value(lam)) / self.length ** 2
        grad = objective.gradient(lam) / self.length ** 2
        rho = -depth
        if rho <= 0.0:
            return np.inf, grad
        if rho <= self.rho0:
            value += 0.5 * self.eta * (1.0 / rho - 1.0 / self.rho0) ** 2
            grad = grad + self.eta * (1.0 / rho - 1.0 / self.rho0) / rho ** 2 * gradient
        return value, grad

    def escape(self, lam):
        """Move lam out of both obstacles by steps along -grad D; return the new lam or None."""
        depth, gradient = self.deepest(lam)
        step = self.step
        for _ in range(ESCAPE_STEPS):
            if depth < -self.ctx.tol.zero:
                return lam
            norm = float(np.linalg.norm(gradient))
            if norm == 0.0 or self.ctx.expired():
                return None
            trial = self.ctx.fingers.clip(lam - step * gradient / norm)
            t_depth, t_gradient = self.deepest(trial)
            if t_depth < depth:
                lam, depth, gradient, step = trial, t_depth, t_gradient, 2.0 * step
            else:
                step *= 0.5
        return None

    def descend(self, lam):
        """Run the potential descent from an outside point lam."""
        depth, gradient = self.deepest(lam)
        value, grad = self.potential(lam, depth, gradient)
        step = self.step
        while step > MIN_STEP_FRACTION * self.step and not self.ctx.expired():
            if self.iterations >= self.max_iterations:
                return
            self.iterations += 1
            norm = float(np.linalg.norm(grad))
            if norm == 0.0:
                return
            trial = self.ctx.fingers.clip(lam - step * grad / norm)
            t_depth, t_gradient = self.deepest(trial)
            t_value, t_grad = self.potential(trial, t_depth, t_gradient)
            if t_value < value:
                lam, value, grad = trial, t_value, t_grad
            else:
                step *= 0.5


def _random_start(ctx):
    """Return a seeded random lam inside the faces (a restart)."""
    return np.concatenate([face_samples(face, 1, ctx.rng)[0] for face in ctx.fingers.faces])


def potential(ctx):
    """
    Run the paper's Method 2 on a prepared ``synthesis.SearchContext``.

    Options: ``eta`` (default 1e-3), ``rho0`` (default 0.05), ``step`` (fraction of L, default
    0.02), ``max_iterations`` (gradient steps in all, default 200), ``seed``.

    Returns
    -------
    synthesis.MethodOutcome

    """
    pair = obstacles(ctx)
    if pair is None:
        return MethodOutcome((), 0, 0, 'potential method: Algorithm 1 stopped early',
                             infeasibility(ctx))
    walker = _Walker(ctx, pair)
    if walker.deepest(ctx.start)[0] < -ctx.tol.agreement_band:
        return MethodOutcome((ctx.start,), 0, 1, 'potential method: the u-optimal start lies '
                             'outside both obstacles')
    lam, starts = ctx.start, 0
    while not ctx.expired() and walker.iterations < walker.max_iterations:
        starts += 1
        outside = walker.escape(lam)
        if outside is not None:
            walker.descend(outside)
            if walker.found:
                break
        walker.iterations += 1
        lam = _random_start(ctx)
    found = walker.found
    order = np.argsort([float(ctx.objective.value(f)) for f in found], kind='stable')
    searched = (f'potential method: {starts} start(s), {walker.iterations} gradient steps, '
                f'{walker.evaluations} placements tested (two depth LPs each)'
                + ctx.budget.ending(''))
    return MethodOutcome(tuple(found[i] for i in order[:MAX_CONFIRMATIONS]), walker.iterations,
                         walker.evaluations, searched)
