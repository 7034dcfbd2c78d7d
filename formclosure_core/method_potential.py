"""
The paper's Method 2 (its section 3.4.3): a potential field among the two fixed convex polytopes.

Lifted state. With the reduced points Q(lam) = M @ T(lam)^T (``reduction``, affine in lam), the
two inequality systems (14) and (15), ``A(lam) z < +-d(lam)`` with z in R^2, become linear in the
lifted state ``y = (lam, z1, z2, lam z1, lam z2)`` (6k + 2 coordinates for k free fingers):
``C y < k``, with C and k constant (``inequality_systems.lifted_systems``). Each system is a fixed
convex polytope, an obstacle: a grasp lam is not form-closure iff some z puts y(lam, z) inside
either one (the paper's Proposition 4).

Distance to an obstacle. For one lam, the signed depth of obstacle P = {C y <= k} is

    D(lam) = max over z (|z_i| <= Z_BOUND) of min_i (k_i - C_i y(lam, z)) / |C_i|,

one LP in (z1, z2, s) (HiGHS through ``scipy.optimize.linprog``): D > 0 when the system is
strictly consistent (the grasp is inside the obstacle), D < 0 when it is not, and -D is then the
smallest facet clearance in y-space, our ``rho(y)`` (the paper's Euclidean distance would need a
quadratic program per step; scipy has no QP solver and the facet distance has the same zero set).
Its gradient in lam comes from the LP's dual (envelope theorem), so each step costs two LPs.

Potential. ``U(lam) = u(lam) / L^2 + U_rep``, with the paper's repulsion
``U_rep = eta / 2 (1 / rho - 1 / rho0)^2`` where ``rho <= rho0`` and 0 beyond, rho the smaller
clearance of the two obstacles. Steps of fixed length ``step * L`` along -grad U, projected into
the faces (``FreeFingers.clip``), halving the step when U does not decrease.

Escape. When the start lies inside an obstacle (the paper's two-step measure), the point first
moves along -grad D of the deepest obstacle (the direction to its nearest boundary), with doubling
steps, until it is outside both; then the potential descent starts. A start that cannot escape
(the gradient vanishes, or the faces' edges stop it) is replaced by a seeded random point of the
faces (our addition: the paper does not say what to do then), until the time budget is spent.

Every visited point outside both obstacles is a candidate (both systems inconsistent: the
paper's Proposition 3); they are returned by increasing u for the reference-LP confirmation.
"""

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linprog

from formclosure_core.synthesis import infeasibility, MAX_CONFIRMATIONS, MethodOutcome
from formclosure_core.synthesis import reduction_of

DEFAULT_ETA = 1e-3
DEFAULT_RHO0 = 0.05
DEFAULT_STEP = 0.02
DEFAULT_MAX_ITERATIONS = 200
# |z1|, |z2| bound of the depth LP: z parameterizes the separating plane normal (-z1, -z2, 1) of
# system (14); a bound keeps the LP bounded when the system's region is unbounded. Planes steeper
# than this are missed, which can only make a grasp look closure; the reference LP then decides.
Z_BOUND = 1e3
# A step shorter than this fraction of the first one ends a descent.
MIN_STEP_FRACTION = 1e-3
# Doubling steps tried by the escape before giving up on a start.
ESCAPE_STEPS = 12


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
    norm : (R,) float
        |C_i| (rows with a zero norm are dropped).

    """

    lam: np.ndarray
    z: np.ndarray
    lam_z: np.ndarray
    k: np.ndarray
    norm: np.ndarray

    @classmethod
    def from_lifted(cls, C, k, dim):
        """Return the obstacle of ``C y < k`` with y = (lam, z1, z2, lam z1, lam z2), lam in R^dim."""
        C, k = np.asarray(C, dtype=float), np.asarray(k, dtype=float)
        norm = np.linalg.norm(C, axis=1)
        keep = norm > 0.0
        C, k, norm = C[keep], k[keep], norm[keep]
        lam_z = np.stack([C[:, dim + 2:2 * dim + 2], C[:, 2 * dim + 2:3 * dim + 2]])
        return cls(C[:, :dim], C[:, dim:dim + 2], lam_z, k, norm)

    def depth(self, lam):
        """
        Return the signed depth D(lam) and its gradient (see the module docstring).

        Returns
        -------
        depth : float
            > 0 inside the obstacle (the system is strictly consistent), < 0 outside.
        gradient : (2k,) float

        """
        A = self.z + np.einsum('crj,j->rc', self.lam_z, lam)
        b = self.k - self.lam @ lam
        a_ub = np.hstack([A, self.norm[:, None]])
        bounds = [(-Z_BOUND, Z_BOUND)] * 2 + [(None, None)]
        res = linprog([0.0, 0.0, -1.0], A_ub=a_ub, b_ub=b, bounds=bounds, method='highs')
        if res.status != 0:
            return -np.inf, np.zeros_like(lam)
        z, pi = res.x[:2], -res.ineqlin.marginals
        dconstraint = self.lam + np.einsum('crj,c->rj', self.lam_z, z)
        return float(res.x[2]), -(pi @ dconstraint)


def obstacles(ctx):
    """Return the two obstacles (systems (14) and (15) lifted), or None when infeasible."""
    from formclosure_core.inequality_systems import lifted_systems
    reduction = reduction_of(ctx)
    if not reduction.feasible:
        return None
    c_plus, k_plus, c_minus, k_minus = lifted_systems(reduction, ctx.wrenches.base,
                                                      ctx.wrenches.slopes)
    dim = 2 * ctx.k
    return Obstacle.from_lifted(c_plus, k_plus, dim), Obstacle.from_lifted(c_minus, k_minus, dim)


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

    def deepest(self, lam):
        """Return (D, grad D) of the deeper obstacle at lam; record lam when outside both."""
        self.evaluations += 1
        (d1, g1), (d2, g2) = (obstacle.depth(lam) for obstacle in self.pair)
        depth, gradient = (d1, g1) if d1 >= d2 else (d2, g2)
        if depth < -self.ctx.tol.zero:
            self.found.append(np.array(lam))
        return depth, gradient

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
        """Move lam out of both obstacles along -grad D; return the new lam or None."""
        depth, gradient = self.deepest(lam)
        step = self.step
        for _ in range(ESCAPE_STEPS):
            if depth < -self.ctx.tol.zero:
                return lam
            norm = float(np.linalg.norm(gradient))
            if norm == 0.0 or self.ctx.expired():
                return None
            moved = self.ctx.fingers.clip(lam - step * gradient / norm)
            if np.allclose(moved, lam):
                return None
            lam, step = moved, 2.0 * step
            depth, gradient = self.deepest(lam)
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
    from formclosure_core.method_default import face_samples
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
                f'{walker.evaluations} placements tested (two depth LPs each)')
    return MethodOutcome(tuple(found[i] for i in order[:MAX_CONFIRMATIONS]), walker.iterations,
                         walker.evaluations, searched)
