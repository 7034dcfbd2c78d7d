"""
Inverse kinematics of a fingertip pad: damped least squares within the joint limits, many starts.

Position only (a pad sphere has no orientation that matters). Own code rather than Pinocchio's:
the fingers have 3 or 4 joints, so every step is a 3 x 3 solve, and batching all targets and all
starts into one numpy array is faster than a C++ solver called once per start from Python
(``benchmarks/hand_kinematics_bench.py`` measures both).

Each step is ``dq = J^T (J J^T + lambda^2 I)^-1 e`` with ``e = target - pad`` and the damping
``lambda = 0.5 |e|`` (large far away and near singularities, vanishing at the solution, where the
steps become Gauss-Newton's), the step's size capped at ``MAX_STEP`` rad, and q clipped to the
limits; a joint held at a limit that the step pushes outwards is frozen for that step (its column
zeroed), so the others keep moving.

Two options serve the reach's many targets (``reach``), off by default (the reference path):
``extra`` adds a start per target (the workspace sample nearest it, already close: a few steps),
and ``stall`` stops a start whose residual has not fallen by ``STALL_PROGRESS`` of the tolerance
in that many steps (an unreachable target's starts settle at a local minimum within tens of
steps; without it they run all ``ITERATIONS``). A stalled start counts as not reached.
"""

import numpy as np

from formclosure_core.tolerances import DEFAULT_TOLERANCES

STARTS = 8          # the current posture, the middle of the limits, and random ones
ITERATIONS = 150
MAX_STEP = 0.4      # rad (prismatic: this fraction of the finger's length)
# a target is reached when the residual is <= REACHED * finger.length: the planner's tolerance
REACHED = DEFAULT_TOLERANCES.ik_residual
STALL_PROGRESS = 0.1  # with ``stall``: the least fall of a start's residual (times the tolerance)


def starts(finger, q_current, count=STARTS, seed=0):
    """Return (count, j) start postures: q_current, the limits' middle, then seeded random ones."""
    rng = np.random.default_rng(seed)
    lower, upper = finger.lower, finger.upper
    random = lower + rng.random((max(count - 2, 0), len(lower))) * (upper - lower)
    fixed = np.stack([np.clip(q_current, lower, upper), 0.5 * (lower + upper)])
    return np.concatenate([fixed, random])[:count]


def solve_many(finger, targets, q_current, count=STARTS, iterations=ITERATIONS, extra=None,
               stall=0):
    """
    Solve many pad-position targets at once; return the best start of each.

    Parameters
    ----------
    finger : Finger
    targets : (T, 3) float
        Pad centres wanted, base frame, mesh units.
    q_current : (j,) float
        The finger's current joints (the first start).
    extra : (T, j) float, optional
        One more start per target (see the module docstring).
    stall : int
        With stall > 0, stop a start that has not progressed in that many steps.

    Returns
    -------
    q : (T, j) float
        The best posture found for each target (within the limits).
    residual : (T,) float
        Its distance from the target, mesh units.

    """
    q, residual = solve_starts(finger, targets, q_current, count, iterations, every=False,
                               extra=extra, stall=stall)
    best = np.argmin(residual, axis=1)
    rows = np.arange(len(residual))
    return q[rows, best], residual[rows, best]


def solve_starts(finger, targets, q_current, count=STARTS, iterations=ITERATIONS, every=True,
                 extra=None, stall=0):
    """
    Return every start's result, q (T, K, j) and residual (T, K) (see ``solve_many``; with
    ``extra`` its start is the last of the K).

    With ``every`` each start runs until it converges (to offer the caller several solutions, e.g.
    to pick one whose links miss the object); without it, a target's starts stop as soon as one
    of them is there.
    """
    targets = np.asarray(targets, float).reshape(-1, 3)
    first = starts(finger, np.asarray(q_current, float), count)
    t, k, j = len(targets), len(first), len(finger.joint_names)
    q = np.broadcast_to(first, (t, k, j))
    if extra is not None:
        extra = np.clip(np.asarray(extra, float).reshape(t, 1, j), finger.lower, finger.upper)
        q, k = np.concatenate([q, extra], axis=1), k + 1
    q = q.reshape(t * k, j).copy()
    goal = np.repeat(targets, k, axis=0)
    scale = finger.length
    step_cap = np.where([s.kind == 'prismatic' for s in finger.steps if s.kind != 'fixed'],
                        MAX_STEP * scale, MAX_STEP)
    tolerance = REACHED * scale
    best, since = np.full(t * k, np.inf), np.zeros(t * k, int)
    live, there = np.ones(t * k, bool), np.zeros(t * k, bool)
    for _ in range(iterations):
        rows = np.flatnonzero(live)  # stopped rows keep their q: only the live ones are stepped
        if not rows.size:
            break
        pad, jac = finger.pads_and_jacobians(q[rows])
        error = goal[rows] - pad
        norm = np.linalg.norm(error, axis=1)
        stop = norm <= 0.1 * tolerance
        there[rows] = stop
        if stall > 0:
            progressed = norm < best[rows] - STALL_PROGRESS * tolerance
            best[rows] = np.where(progressed, norm, best[rows])
            since[rows] = np.where(progressed, 0, since[rows] + 1)
            stop = stop | (since[rows] >= stall)
        if not every:  # a start of the target is there: its other starts stop too
            stop = stop | there.reshape(t, k).any(axis=1)[rows // k]
        live[rows[stop]] = False
        move = ~stop
        if not move.any():
            continue
        rows, jac, error, norm = rows[move], jac[move], error[move], norm[move]
        dq = _damped_step(jac, error, norm, scale)
        blocked = ((q[rows] <= finger.lower) & (dq < 0)) | ((q[rows] >= finger.upper) & (dq > 0))
        if blocked.any():
            dq = _damped_step(np.where(blocked[:, None, :], 0.0, jac), error, norm, scale)
        dq *= np.minimum(1.0, np.min(step_cap / np.maximum(np.abs(dq), 1e-300), axis=1))[:, None]
        q[rows] = np.clip(q[rows] + dq, finger.lower, finger.upper)
    residual = np.linalg.norm(goal - finger.pads(q), axis=1).reshape(t, k)
    return q.reshape(t, k, j), residual


def _damped_step(jac, error, norm, scale):
    damping = (0.5 * norm) ** 2 + (1e-6 * scale) ** 2  # the floor keeps a singular J solvable
    system = jac @ jac.transpose(0, 2, 1) + damping[:, None, None] * np.eye(3)
    return (jac.transpose(0, 2, 1) @ np.linalg.solve(system, error[:, :, None]))[:, :, 0]
