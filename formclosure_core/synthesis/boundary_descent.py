"""
Boundary descent: lower u by sequential linearization of the LP margin (an SQP-like local search).

The reference LP's margin t*(lam) (``closure.lp``) is piecewise smooth in the free fingers'
coordinates lam (2k,), and one LP gives both its value and its gradient: with alpha the optimal
weights and d the LP's twist (``lp.lp_margin_dual``), the envelope theorem gives
``d t* / d lam_j = d . (dW / d lam_j) alpha`` (``AffineWrenches.slopes``) wherever the optimal
basis is unique. Each step minimizes ``u(lam') + rho |lam' - lam|^2`` subject to the linearized
margin ``t* + grad . (lam' - lam) >= target`` (closed form: one constraint), then moves every
finger back into its face polygon. From outside the closure region the steps head for its
boundary; from inside they slide along it towards smaller u; a step from inside that lands
outside (the margin bends) is followed by a secant step back along that segment. Every iterate
costs one LP, but for a direction seed taken without its LP (below).

Once a closure iterate is known, a step's point is first screened (``closure.screen``, one NNLS
at a tenth of an LP's cost): where the margin there does not reach the screen's target, the
step is cut back by bisection towards the closure iterate, screens only, and the LP is paid for
the point found. An LP then rarely lands outside; on Example 2 the descent from the direction
seed went from 6 LPs to 3 (and 7 screens), and on the benchmark's 240 problems the sum of u went
from 15.44 to 14.88. Before any closure iterate, from the second step on, the screen's residual
(which grows with the margin's shortfall) stands in for the stall rule: a point that is not
nearer to closure than the current, best iterate ends the descent without its LP. On the
benchmark that changed no answer (the same u on all 240 problems) and spared the last LP of
every stalled descent (Example 2: 2 screens for 1 LP). A direction seed's own LP is spared too
when the whole grasp there passes the screen and has rank 6: its corner matrix's margin (on
other columns, so only a rough stand-in for the grasp's) places the secant step, which the
screen then cuts back (Example 2: 2 LPs from the seed instead of 3; on the benchmark the sum of
u went from 14.88 to 14.95, each problem's u a local optimum of a slightly different path).

The margins are decided on the affine wrench matrix, like the batched test, except at points
that passed the screen: those are expected to be closure, and their LP is the reference test
itself (``SearchContext.reference``: the rebuilt W, rank and certificate; cached), so the
closure iterate a descent ends with is usually confirmed already (on Example 1 Case II and
Example 2 that spares one LP, 0.3-0.4 ms). Every candidate is confirmed by the reference test
(``solve.confirm``) before anything is called ``ok``.
"""

from dataclasses import dataclass
from typing import Tuple

import numpy as np

from formclosure_core.closure.lp import lp_margin_dual, wrench_rank
from formclosure_core.closure.screen import margin_reaches

# The margin aimed at, in multiples of ``tol.agreement_band`` (a closure iterate must exceed one
# band, as in the default method's refinement).
TARGET_BANDS = 2.0
# rho as a fraction of the largest eigenvalue of J^T J (u = |J lam + r|^2): small enough not to
# bias the step, large enough to make it unique where J has a null space (centroid, k > 1).
PROXIMAL_FRACTION = 1e-3
# Steps end when a finger moves less than this fraction of sqrt(face area), or u improves by less
# than this fraction between two closure iterates.
STEP_FRACTION = 1e-6
U_FRACTION = 1e-2
# Before any closure iterate: the descent gives up after this many iterates in a row whose margin
# is no better than the best so far (it circles a region it cannot enter).
STALLED = 1
# The share of the segment from a closure iterate to an overshooting one that a secant step may
# move (a margin of nan or -inf interpolates to the middle).
SECANT_LIMITS = (0.05, 0.95)
# An LP margin within this of 0 is the exact 0 of a degenerate placement (rounding is about
# 1e-16), not a value to interpolate.
FLAT = 1e-12
# The margin a screened point must reach, in multiples of ``tol.agreement_band``: above the band
# a closure iterate needs, with room for the LP's rounding, and below the step's target.
SCREEN_BANDS = 1.5
# Bisections of a step that fails the screen (1/16 of the step; 6 gave a sum of u 0.3 % lower on
# the benchmark's problems for 40 % more screens, and no faster Example 2).
SCREEN_HALVINGS = 4


@dataclass(frozen=True)
class Iterate:
    """
    One LP of the descent (or a seed taken without one).

    Attributes
    ----------
    lam : (2k,) float
    margin : float
        t* on the affine wrench matrix, or on the rebuilt one where the reference test was the
        LP (``-inf``/``nan`` when the LP was not solved).
    u : float
        Mesh units squared.
    closure : bool
        Rank 6 and a margin above ``tol.agreement_band`` (the method's verdict; the reference
        test's only where it was the LP; for a seed taken without an LP, the screen's: margin
        at least ``SCREEN_BANDS`` bands, and rank 6).
    lp : bool
        False for a seed taken without an LP (``descend``'s ``seed_margin``).

    """

    lam: np.ndarray
    margin: float
    u: float
    closure: bool
    lp: bool = True


@dataclass(frozen=True)
class Descent:
    """
    What ``descend`` ran.

    Attributes
    ----------
    iterates : tuple of Iterate
        One per LP, in order (the first may be a seed taken without one: ``Iterate.lp``).
    screens : int
        Placements screened (``closure.screen``): the steps' (``screened_point``), the stall
        rule's and a seed's.

    """

    iterates: Tuple[Iterate, ...]
    screens: int

    @property
    def lps(self):
        """Return the LPs run (or given as ``first``)."""
        return sum(it.lp for it in self.iterates)

    @property
    def tests(self):
        """Return the closure tests run: LPs and screens."""
        return self.lps + self.screens


def margin_gradient(slopes, alpha, dual):
    """
    Return ``d t* / d lam`` (2k,) from the LP's weights and twist (the envelope theorem).

    Parameters
    ----------
    slopes : (2k, 6, N) float
        ``AffineWrenches.slopes``.
    alpha : (N,) float
    dual : (6,) float

    """
    return np.einsum('i,aij,j->a', dual, slopes, alpha)


def linearized_step(objective, lam, margin, gradient, target, rho, inverse=None):
    """
    Return argmin ``u(x) + rho |x - lam|^2`` s.t. ``margin + gradient . (x - lam) >= target``.

    Parameters
    ----------
    objective : synthesis.Objective
        ``u(x) = |J x + r|^2``.
    lam, gradient : (2k,) float
    margin, target, rho : float
        rho > 0.
    inverse : (2k, 2k) float, optional
        ``(J^T J + rho I)^-1`` when the caller has it (one per descent: ``step_inverse``).

    Returns
    -------
    (2k,) float
        Not yet moved into the faces.

    """
    J, r = objective.jacobian, objective.offset
    if inverse is None:
        inverse = step_inverse(objective, rho)
    free = inverse @ (rho * lam - J.T @ r)
    need = target - margin + gradient @ lam  # the constraint is gradient . x >= need
    slack = gradient @ free - need
    if slack >= 0.0:
        return free
    direction = inverse @ gradient
    curvature = gradient @ direction
    if not curvature > 0.0:
        return free  # a flat margin: nothing to aim at
    return free - slack / curvature * direction


def step_inverse(objective, rho):
    """Return ``(J^T J + rho I)^-1``, (2k, 2k) float: ``linearized_step``'s system (SPD)."""
    J = objective.jacobian
    return np.linalg.inv(J.T @ J + rho * np.eye(J.shape[1]))


def descend(ctx, lam, steps, first=None, outside=None, seed_margin=None):
    """
    Run at most ``steps`` linearized steps from ``lam``.

    Parameters
    ----------
    ctx : synthesis.SearchContext
    lam : (2k,) float
        Inside the faces.
    steps : int
        LPs allowed (the first may be given as ``first``).
    first : lp.ClosureVerdict, optional
        The LP already solved at ``lam`` (its alpha and twist are used; no LP is run for it).
    outside : Iterate, optional
        A placement known not to be closure, with a smaller u (e.g. the start). When ``lam`` is
        closure, the first step is the secant step towards it (the step a linearized step from
        ``lam`` would overshoot into costs an LP).
    seed_margin : float, optional
        With ``outside``: ``lam`` is a seed about this deep in a closure region (a direction
        seed's corner-matrix margin). If the whole grasp there passes the screen and has rank 6,
        no LP is run at ``lam``: its iterate carries this margin (``Iterate.lp`` False) for the
        secant step. Otherwise its LP is run as usual.

    Returns
    -------
    Descent

    """
    band = ctx.tol.agreement_band
    rho = PROXIMAL_FRACTION * max(ctx.objective.curvature, np.finfo(float).tiny)
    inverse = step_inverse(ctx.objective, rho)
    size = np.repeat([np.sqrt(face.area) for face in ctx.fingers.faces], 2)
    iterates, best, best_margin, stalled, secant, screens = [], None, -np.inf, 0, False, 0
    here = None  # the screen at lam before any closure iterate (its residual ranks points)
    lam = np.asarray(lam, dtype=float)
    screened = False  # lam passed the screen: its LP is the reference test (cached for confirm)
    if seed_margin is not None and outside is not None:
        seed, new, screens = _seed_secant(ctx, lam, outside, seed_margin)
        if seed is not None:
            iterates.append(seed)
            if new is None:
                return Descent(tuple(iterates), screens)
            best, lam, outside, secant, screened = seed, new, None, True, True
    for step in range(steps):
        verdict = first if step == 0 and first is not None else (
            ctx.reference(lam) if screened else None)
        iterate, alpha, dual = _evaluate(ctx, lam, verdict)
        iterates.append(iterate)
        if alpha is None or ctx.expired():
            break
        if iterate.closure:
            if best is not None and iterate.u > best.u * (1.0 - U_FRACTION):
                break  # no real progress along the boundary
            best = iterate
        elif best is None:
            stalled = 0 if iterate.margin > best_margin else stalled + 1
            best_margin = max(best_margin, iterate.margin)
            if stalled >= STALLED:
                break
        if step == steps - 1:
            break  # no LP left for a next point
        if best is not None and not iterate.closure:  # overshot: back off
            new = secant_point(best, iterate, TARGET_BANDS * band, bisect=secant)
            secant = True
        elif step == 0 and iterate.closure and outside is not None and outside.u < iterate.u:
            new, secant = secant_point(iterate, outside, TARGET_BANDS * band), True
        else:
            secant = False
            gradient = margin_gradient(ctx.wrenches.slopes, alpha, dual)
            new = ctx.fingers.clip(linearized_step(ctx.objective, lam, iterate.margin, gradient,
                                                   TARGET_BANDS * band, rho, inverse))
        screened = False
        if best is not None:
            new, used = screened_point(ctx, best.lam, new, SCREEN_BANDS * band)
            screens += used
            if new is None:
                break  # the screen passes nowhere on the step: the boundary is at best
            screened = True
        elif step >= 1:  # the stall rule's verdict on the next point, from screens
            if here is None:
                here = margin_reaches(ctx.wrenches.at(lam), SCREEN_BANDS * band)
                screens += 1
            there = margin_reaches(ctx.wrenches.at(new), SCREEN_BANDS * band)
            screens += 1
            if not there.reached and there.residual >= here.residual:
                break  # no nearer to closure than the best iterate: stalled, LP spared
            here, screened = there, there.reached
        if np.all(np.abs(new - lam) <= STEP_FRACTION * size):
            break
        if best is not None and ctx.objective.value(new) > best.u * (1.0 - U_FRACTION):
            break  # no real progress promised: spare the LP
        lam = new
    return Descent(tuple(iterates), screens)


def _seed_secant(ctx, lam, outside, seed_margin):
    """
    Return (seed, next point, screens) of ``descend``'s seed taken without its LP.

    The seed's Iterate carries ``seed_margin`` and ``lp`` False, and the next point is the
    secant point towards ``outside`` cut back by the screen (None when it passes nowhere).
    seed is None, with no point, when ``outside`` does not have the smaller u (no screen run)
    or the whole grasp at ``lam`` fails the screen or has rank below 6 (one screen run).
    """
    band = ctx.tol.agreement_band
    u = float(ctx.objective.value(lam))
    if not outside.u < u:
        return None, None, 0
    W = ctx.wrenches.at(lam)
    if not (margin_reaches(W, SCREEN_BANDS * band).reached and wrench_rank(W, ctx.tol) == 6):
        return None, None, 1
    seed = Iterate(lam, float(seed_margin), u, True, lp=False)
    new, used = screened_point(ctx, lam, secant_point(seed, outside, TARGET_BANDS * band),
                               SCREEN_BANDS * band)
    return seed, new, 1 + used


def screened_point(ctx, inside, candidate, target):
    """
    Return the point of the segment ``inside`` -> ``candidate`` where an LP is worth running.

    ``candidate`` itself when its margin reaches ``target`` (``closure.screen``); otherwise the
    farthest point from ``inside`` that bisection (``SCREEN_HALVINGS`` screens) finds reaching
    it, or None when none does.

    Parameters
    ----------
    ctx : synthesis.SearchContext
    inside, candidate : (2k,) float
        A closure iterate and the step's point. A point off the faces (a non-convex face may
        leave the segment) fails the screen.
    target : float
        Margin the point must reach.

    Returns
    -------
    point : (2k,) float or None
    screens : int
        Placements screened (a point off the faces counts, though no NNLS is solved for it).

    """
    def passes(point):  # on the faces (as ``solve.confirm`` has it) and reaching target
        return (bool(ctx.fingers.contains(point, ctx.face_slack))
                and margin_reaches(ctx.wrenches.at(point), target).reached)

    if passes(candidate):
        return candidate, 1
    low, high = 0.0, 1.0
    for _ in range(SCREEN_HALVINGS):
        middle = 0.5 * (low + high)
        if passes(inside + middle * (candidate - inside)):
            low = middle
        else:
            high = middle
    point = inside + low * (candidate - inside) if low > 0.0 else None
    return point, 1 + SCREEN_HALVINGS


def secant_point(inside, outside, target, bisect=False):
    """
    Return the point between a closure iterate and a later non-closure one where the margin,
    interpolated linearly between them, is ``target`` (at most ``SECANT_LIMITS`` of the way).

    A step from a closure iterate overshoots where the margin bends; this backs off along the
    segment (regula falsi) instead of stepping from the far side again. A far margin of 0 (within
    ``FLAT``) carries no slope: it is often exactly 0 on a whole region of degenerate placements,
    where the interpolation goes ``SECANT_LIMITS[1]`` of the way (right where the boundary is
    near the far end) and would creep a few percent a step where it is not; so with ``bisect``
    (the caller's previous secant point was not closure either) the middle is taken there.
    """
    drop = inside.margin - outside.margin
    if outside.margin >= -FLAT and bisect:
        share = 0.5
    else:
        share = (inside.margin - target) / drop if drop > 0.0 else 0.5
    share = float(np.clip(share, *SECANT_LIMITS))
    return inside.lam + share * (outside.lam - inside.lam)


def _evaluate(ctx, lam, verdict=None):
    """
    Return (Iterate, alpha, dual) at ``lam``: the given verdict's LP, else one on the affine W.

    The rank (an SVD) is computed only where the margin would make the iterate closure.
    """
    band = ctx.tol.agreement_band
    if verdict is not None:  # the reference test's own verdict (rank and certificate) decides
        margin, alpha, dual = verdict.margin, verdict.alpha, verdict.dual
        closure = bool(verdict.form_closure and margin > band)
    else:
        W = ctx.wrenches.at(lam)
        margin, alpha, dual = lp_margin_dual(W)
        closure = bool(margin > band and wrench_rank(W, ctx.tol) == 6)
    return Iterate(lam, float(margin), float(ctx.objective.value(lam)), closure), alpha, dual


def closure_iterates(iterates):
    """Return the lam of the closure iterates, by increasing u."""
    return [it.lam for it in sorted((it for it in iterates if it.closure), key=lambda it: it.u)]
