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
"""

import numpy as np

STARTS = 8          # the current posture, the middle of the limits, and random ones
ITERATIONS = 150
MAX_STEP = 0.4      # rad (prismatic: this fraction of the finger's length)
REACHED = 1e-4      # a target is reached when the residual is <= REACHED * finger.length


def starts(finger, q_current, count=STARTS, seed=0):
    """Return (count, j) start postures: q_current, the limits' middle, then seeded random ones."""
    rng = np.random.default_rng(seed)
    lower, upper = finger.lower, finger.upper
    random = lower + rng.random((max(count - 2, 0), len(lower))) * (upper - lower)
    fixed = np.stack([np.clip(q_current, lower, upper), 0.5 * (lower + upper)])
    return np.concatenate([fixed, random])[:count]


def solve_many(finger, targets, q_current, count=STARTS, iterations=ITERATIONS):
    """
    Solve many pad-position targets at once.

    Parameters
    ----------
    finger : Finger
    targets : (T, 3) float
        Pad centres wanted, base frame, mesh units.
    q_current : (j,) float
        The finger's current joints (the first start).

    Returns
    -------
    q : (T, j) float
        The best posture found for each target (within the limits).
    residual : (T,) float
        Its distance from the target, mesh units.

    """
    targets = np.asarray(targets, float).reshape(-1, 3)
    first = starts(finger, np.asarray(q_current, float), count)
    t, k, j = len(targets), len(first), len(finger.joint_names)
    q = np.broadcast_to(first, (t, k, j)).reshape(t * k, j).copy()
    goal = np.repeat(targets, k, axis=0)
    scale = finger.length
    step_cap = np.where([s.kind == 'prismatic' for s in finger.steps if s.kind != 'fixed'],
                        MAX_STEP * scale, MAX_STEP)
    tolerance = REACHED * scale
    for _ in range(iterations):
        pad, jac = finger.pads_and_jacobians(q)
        error = goal - pad
        norm = np.linalg.norm(error, axis=1)
        done = (norm <= 0.1 * tolerance).reshape(t, k).any(axis=1)  # a start of the target is there
        active = (norm > 0.1 * tolerance) & ~np.repeat(done, k)
        if not active.any():
            break
        dq = _damped_step(jac, error, norm, scale)
        blocked = ((q <= finger.lower) & (dq < 0)) | ((q >= finger.upper) & (dq > 0))
        if blocked.any():
            dq = _damped_step(np.where(blocked[:, None, :], 0.0, jac), error, norm, scale)
        dq *= np.minimum(1.0, np.min(step_cap / np.maximum(np.abs(dq), 1e-300), axis=1))[:, None]
        q = np.where(active[:, None], np.clip(q + dq, finger.lower, finger.upper), q)
    residual = np.linalg.norm(goal - finger.pads(q), axis=1).reshape(t, k)
    best = np.argmin(residual, axis=1)
    return q.reshape(t, k, j)[np.arange(t), best], residual[np.arange(t), best]


def _damped_step(jac, error, norm, scale):
    damping = (0.5 * norm) ** 2
    system = jac @ jac.transpose(0, 2, 1) + damping[:, None, None] * np.eye(3)
    return (jac.transpose(0, 2, 1) @ np.linalg.solve(system, error[:, :, None]))[:, :, 0]
