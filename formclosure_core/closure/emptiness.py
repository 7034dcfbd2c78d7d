"""
Emptiness of a system of linear inequalities in the plane (the paper's section 3.4.2).

Data forms
----------
A system is ``A`` (n, 2) float and ``b`` (n,) float: {z in R^2 : A z < b} (``strict=True``, the
form of the paper's (14) and (15)) or {z : A z <= b} (``strict=False``, the form of its
Proposition 4). Rows are half-planes ``a_i . z < b_i``; z has the units of b / A.

Method
------
Pick a direction v (default (0, 1)) and its normal u = (v2, -v1); write z = x u + y v. The paper
splits the constraints by the sign of v . a_i into P+, P0, P- and states:

(i) if P+ or P- is empty and P0 is empty, the set M is not empty (go far along -v or +v);
(ii) if exactly one of P+, P- is empty and P0 is not, M is empty iff the P0 subsystem is (the P0
     rows do not involve y, so they are a 1-D system in x: an interval);
(iii) if M is not empty and P- (resp. P+) is not empty, some constraint of P+ (resp. P-) is not
     redundant, so constraints can be discarded only in pairs that one of them dominates.

In the remaining case every P+ row is an upper bound y <= m_i x + c_i, every P- row a lower bound
y >= m_j x + c_j, and the P0 rows give lo <= x <= hi. M is not empty iff the vertical gap
f(x) = min_i (m_i x + c_i) - max_j (m_j x + c_j), a concave piecewise-linear function, reaches
0 on [lo, hi] (> 0 on the open interval for a strict system). It is maximized by prune and search
(after Megiddo's linear-time 2-D method; (iii) is what makes discarding lines safe): pair the
upper lines and the lower lines; a pair whose crossing lies outside [lo, hi] loses its dominated
line at once; f and its one-sided slopes are evaluated at ``PROBES`` crossings of evenly spaced
ranks at once, which brackets the maximum between two neighbouring probes (or finds it, or finds
f >= 0: not empty), and every pair crossing outside the bracket loses a line. On the (finite)
bracket, every line that lies beyond the two-line envelope of the bracket's end lines is dropped
too (``_bulk_drops``, exact). On the reduced points of a grasp one or two rounds leave a handful
of lines, and the plain method (``max_gap_plain``: f at every kink and finite end, slopes at
infinite ends) finishes exactly. ``check_emptiness_reference`` applies the plain method to the
whole system, as the reference that the fast path is tested against.

Certificates (the paper's Theorem 2)
------------------------------------
Theorem 2 is a Motzkin transposition theorem: {A z < b} is empty iff some y >= 0, y != 0 has
y^T A = 0 and y^T b <= 0; {A z <= b} is empty iff some y >= 0 has y^T A = 0 and y^T b < 0. (The
paper writes "alpha > 0"; the theorem needs only alpha >= 0, alpha != 0.) At the maximizer x* of
f an empty system has such a y supported on at most three rows: active upper and lower lines
whose slopes average to the same value (0 is a subgradient of f), or, at an end of [lo, hi], an
upper and a lower line and the P0 row that makes that end. ``EmptinessResult.certificate``
returns it (sum 1); a nonempty result returns a witness z.

Tolerances
----------
Nonzero rows are scaled to unit norm first; rows with norm <= ``tol.zero`` times the largest are
zero rows (0 < b_i or 0 <= b_i, checked by sign). ``|v . a_i| <= tol.zero`` puts a row in P0.
A gap within ``eps = tol.zero * max|b_i|`` (unit rows) of zero counts as touching: a touching
system is empty when strict and not empty when non-strict. Callers that need a margin (the closure
test does) shift b themselves. ``certificate_holds`` accepts a certificate within
``tol.emptiness_certificate`` times the size of the rows it uses.
"""

from dataclasses import dataclass
from typing import Optional

import numpy as np

from formclosure_core.tolerances import DEFAULT_TOLERANCES

# Prune and search hands over to the plain method when both line sets are this small.
SMALL_SET = 4
# Crossings probed per prune-and-search round (see ``_search_step``).
PROBES = 16


@dataclass(frozen=True)
class EmptinessResult:
    """
    Outcome of an emptiness check.

    Attributes
    ----------
    empty : bool
        True when the system has no solution (up to the touching tolerance).
    witness : (2,) float or None
        A solution z when not empty (within the touching tolerance for a non-strict system).
    certificate : (n,) float or None
        When empty and requested: y >= 0, sum 1, with y^T A = 0 and y^T b <= 0 (strict) or < 0
        (non-strict), up to rounding; supported on at most three rows.
    reason : str
        Which rule decided: ``'zero_row'``, ``'rule_i'``, ``'rule_ii'``, ``'interval'``,
        ``'gap'`` or ``'no_constraints'``.

    """

    empty: bool
    witness: Optional[np.ndarray]
    certificate: Optional[np.ndarray]
    reason: str


@dataclass(frozen=True)
class _Split:
    """A system in the rotated frame z = x u + y v, rows scaled to unit norm."""

    up_m: np.ndarray
    up_c: np.ndarray
    low_m: np.ndarray
    low_c: np.ndarray
    lo: float
    hi: float
    eps: float
    zero: float
    u: np.ndarray
    v: np.ndarray
    rows: dict
    zero_bad: np.ndarray


def _direction(direction):
    """Return the unit v (default (0, 1)) and u = (v2, -v1)."""
    v = np.array([0.0, 1.0]) if direction is None else np.asarray(direction, dtype=float)
    v = v / np.linalg.norm(v)
    return v, np.array([v[1], -v[0]])


def _validate(A, b):
    """Return A (n, 2) and b (n,) as float arrays; raise ValueError on bad shapes or values."""
    A = np.asarray(A, dtype=float).reshape(-1, 2)
    b = np.asarray(b, dtype=float).ravel()
    if A.shape[0] != b.shape[0] or not (np.all(np.isfinite(A)) and np.all(np.isfinite(b))):
        raise ValueError('A must be a finite (n, 2) array and b a finite (n,) array')
    return A, b


def _split(A, b, strict, tol, direction):
    """Scale rows, classify them into P+, P-, P0 and zero rows; return a ``_Split``."""
    v, u = _direction(direction)
    norm = np.linalg.norm(A, axis=1)
    nonzero = norm > tol.zero * (norm.max() if norm.size else 0.0)
    scale = np.where(nonzero, norm, 1.0)
    a, bb = A / scale[:, None], b / scale
    eps = tol.zero * (np.abs(bb[nonzero]).max() if nonzero.any() else 0.0)
    zero_bad = ~nonzero & ((b <= 0.0) if strict else (b < 0.0))
    p, q = a @ v, a @ u
    plus = nonzero & (p > tol.zero)
    minus = nonzero & (p < -tol.zero)
    flat = nonzero & ~plus & ~minus
    lo_rows = np.nonzero(flat & (q < 0))[0]
    hi_rows = np.nonzero(flat & (q > 0))[0]
    lows, highs = bb[lo_rows] / q[lo_rows], bb[hi_rows] / q[hi_rows]
    lo = lows.max() if lows.size else -np.inf
    hi = highs.min() if highs.size else np.inf
    rows = {'plus': np.nonzero(plus)[0], 'minus': np.nonzero(minus)[0],
            'lo': lo_rows[np.argmax(lows)] if lows.size else -1,
            'hi': hi_rows[np.argmin(highs)] if highs.size else -1,
            'p': p, 'q': q, 'scale': scale}
    return _Split(-q[plus] / p[plus], bb[plus] / p[plus], -q[minus] / p[minus],
                  bb[minus] / p[minus], lo, hi, eps, tol.zero, u, v, rows, zero_bad)


def _tol_at(s, x, m_up, c_up, m_low, c_low):
    """
    Return the touching tolerance at x: ``eps`` plus ``tol.zero`` times the size of the terms.

    Line values m x + c carry rounding relative to |m x| + |c|, which can exceed max|b| when
    rows are nearly parallel to u (large slopes); the tolerance follows them.
    """
    size = max(np.abs(m_up).max(initial=0.0), np.abs(m_low).max(initial=0.0)) * np.abs(x)
    size += max(np.abs(c_up).max(initial=0.0), np.abs(c_low).max(initial=0.0))
    return s.eps + s.zero * size


def _parallel(m1, m2, zero):
    """
    Return True where two slopes differ by at most ``zero`` radians of direction.

    tan(theta1 - theta2) = (m1 - m2) / (1 + m1 m2); lines closer than ``tol.zero`` radians are
    treated as parallel, as rows within ``tol.zero`` of u are put in P0.
    """
    return np.abs(m1 - m2) <= zero * np.abs(1.0 + m1 * m2)


def _steeper(m1, m2, zero):
    """Return True where slope m1 exceeds m2 by more than the parallel tolerance."""
    return (m1 > m2) & ~_parallel(m1, m2, zero)


def _gap_at(x, up_m, up_c, low_m, low_c):
    """Return (g, h) = (min upper, max lower) at x; g = +inf / h = -inf for empty sets."""
    g = np.min(up_m * x + up_c) if up_m.size else np.inf
    h = np.max(low_m * x + low_c) if low_m.size else -np.inf
    return g, h


def _kinks(m, c, lo, hi, zero):
    """Return the crossings of all pairs of lines (plain O(n^2)) that lie in [lo, hi]."""
    i, j = np.triu_indices(m.size, 1)
    ok = ~_parallel(m[i], m[j], zero)
    x = (c[j][ok] - c[i][ok]) / (m[i][ok] - m[j][ok])
    return x[(x >= lo) & (x <= hi)]


def max_gap_plain(up_m, up_c, low_m, low_c, lo, hi, zero=DEFAULT_TOLERANCES.zero):
    """
    Maximize f(x) = min(up_m x + up_c) - max(low_m x + low_c) over [lo, hi], plainly.

    f is concave and piecewise linear, so its supremum over [lo, hi] is at a kink (a crossing of
    two upper or two lower lines) or a finite end, unless it grows without bound towards an
    infinite end (slope min(up_m) - max(low_m) > 0 towards +inf, max(up_m) - min(low_m) < 0
    towards -inf). O(n^3); for small sets and as the reference.

    Parameters
    ----------
    up_m, up_c : (nu,) float
        Upper lines y <= m x + c (nu >= 1).
    low_m, low_c : (nl,) float
        Lower lines y >= m x + c (nl >= 1).
    lo, hi : float
        The interval, possibly infinite, lo <= hi.
    zero : float
        Slopes within this many radians of direction count as equal (``tol.zero``).

    Returns
    -------
    x, value : float
        A maximizer and the maximum; ``value`` is +inf when unbounded, and then x is a point
        where f > 0 and f grows beyond it.

    """
    xs = np.concatenate([_kinks(up_m, up_c, lo, hi, zero), _kinks(low_m, low_c, lo, hi, zero),
                         [e for e in (lo, hi) if np.isfinite(e)]])
    if xs.size == 0:
        xs = np.zeros(1)
    values = np.array([np.subtract(*_gap_at(x, up_m, up_c, low_m, low_c)) for x in xs])
    grows_right = _steeper(up_m.min(), low_m.max(), zero)
    grows_left = _steeper(low_m.min(), up_m.max(), zero)
    for end, grows, pick in ((hi, grows_right, np.argmax), (lo, grows_left, np.argmin)):
        if np.isinf(end) and grows:
            slope = abs(up_m.min() - low_m.max()) if end > 0 else abs(up_m.max() - low_m.min())
            x0 = xs[pick(xs)]
            f0 = np.subtract(*_gap_at(x0, up_m, up_c, low_m, low_c))
            step = (abs(f0) + abs(x0) + 1.0) / slope  # any step that makes f > 0 will do
            return float(x0 + np.sign(end) * step), np.inf
    best = int(np.argmax(values))
    return float(xs[best]), float(values[best])


def _pair_drops(m, c, lo, hi, keep_min, zero):
    """
    Pair line k with line k + n//2; return (drop mask, candidate crossings, their pair ids).

    ``keep_min`` True for upper lines (the envelope is the minimum), False for lower lines.
    """
    n = m.size
    half = n // 2
    a, b = np.arange(half), np.arange(half) + half
    drop = np.zeros(n, dtype=bool)
    sign = 1.0 if keep_min else -1.0
    parallel = _parallel(m[a], m[b], zero)
    worse_b = sign * c[a] <= sign * c[b]
    drop[np.where(worse_b, b, a)[parallel]] = True
    x = np.full(half, np.nan)
    np.divide(c[b] - c[a], m[a] - m[b], out=x, where=~parallel)
    # Right of the crossing the smaller slope gives the minimum, the larger the maximum.
    right_keep = np.where((m[a] < m[b]) == keep_min, a, b)
    left_keep = np.where(right_keep == a, b, a)
    left_of = ~parallel & (x <= lo)
    right_of = ~parallel & (x >= hi)
    drop[left_keep[left_of]] = True
    drop[right_keep[right_of]] = True
    cand = ~parallel & ~left_of & ~right_of
    return drop, x[cand], right_keep[cand], left_keep[cand]


def _slopes(m, values, value, keep_min, act):
    """Return (right slope, left slope) of an envelope from the lines within act of it."""
    ms = m[np.abs(values - value) <= act]
    return (ms.min(), ms.max()) if keep_min else (ms.max(), ms.min())


def _probes(xs):
    """Return up to ``PROBES`` of the crossings xs at evenly spaced ranks, ascending."""
    if xs.size <= PROBES:
        return np.unique(xs)
    ranks = (np.arange(1, PROBES + 1) * xs.size) // (PROBES + 1)
    return np.unique(np.partition(xs, ranks)[ranks])


def _bulk_drops(m, c, lo, hi, keep_min):
    """
    Return a mask of lines that cannot touch the envelope on the finite bracket [lo, hi].

    Let a and b be the envelope's lines at lo and at hi; E = min(l_a, l_b) (max for lower
    lines) bounds the envelope from the far side, and E has one kink x_c in [lo, hi]. A line
    that is on the far side of E at lo, x_c and hi is so on the whole bracket (E is piecewise
    linear with those breakpoints), so dropping it leaves the envelope unchanged: exact, no
    tolerance. Lines a and b are kept.
    """
    sign = 1.0 if keep_min else -1.0
    v_lo, v_hi = sign * (m * lo + c), sign * (m * hi + c)
    a, b = int(np.argmin(v_lo)), int(np.argmin(v_hi))
    drop = (v_lo >= v_lo[a]) & (v_hi >= v_hi[b])
    if a != b and m[a] != m[b]:
        xc = (c[b] - c[a]) / (m[a] - m[b])
        v_c = sign * (m * xc + c)
        drop &= v_c >= min(v_c[a], v_c[b])
    drop[[a, b]] = False
    return drop


def _search_step(s, um, uc, lm, lc, lo, hi, decided):
    """
    One prune-and-search round; return (state tuple, result or None).

    Megiddo's round evaluates f at the median crossing; this one evaluates it at ``PROBES``
    crossings of evenly spaced ranks at once (one (PROBES, n) product), brackets the maximum
    between two neighbouring probes with the slopes at the best probe, and prunes every pair
    crossing outside the bracket: fewer, equally vectorized rounds.
    """
    du, xu, ru, lu = _pair_drops(um, uc, lo, hi, True, s.zero)
    dl, xl, rl, ll = _pair_drops(lm, lc, lo, hi, False, s.zero)
    xs = np.concatenate([xu, xl])
    if xs.size:
        xq = _probes(xs)
        vu, vl = xq[:, None] * um + uc, xq[:, None] * lm + lc
        f = vu.min(axis=1) - vl.max(axis=1)
        act = _tol_at(s, xq, um, uc, lm, lc)
        ok = decided(f, act)
        if ok.any():
            first = int(np.argmax(ok))
            return None, (float(xq[first]), float(f[first]))
        a = int(np.argmax(f))
        gr, gl = _slopes(um, vu[a], vu[a].min(), True, act[a])
        hr, hl = _slopes(lm, vl[a], vl[a].max(), False, act[a])
        if _steeper(gr, hr, s.zero):
            lo, hi = xq[a], (xq[a + 1] if a + 1 < xq.size else hi)
        elif _steeper(hl, gl, s.zero):
            lo, hi = (xq[a - 1] if a > 0 else lo), xq[a]
        else:
            return None, (float(xq[a]), float(f[a]))
        du[lu[xu <= lo]] = True
        dl[ll[xl <= lo]] = True
        du[ru[xu >= hi]] = True
        dl[rl[xl >= hi]] = True
    um, uc, lm, lc = um[~du], uc[~du], lm[~dl], lc[~dl]
    if np.isfinite(lo) and np.isfinite(hi) and lo < hi:
        keep_u = ~_bulk_drops(um, uc, lo, hi, True)
        keep_l = ~_bulk_drops(lm, lc, lo, hi, False)
        um, uc, lm, lc = um[keep_u], uc[keep_u], lm[keep_l], lc[keep_l]
    return (um, uc, lm, lc, float(lo), float(hi)), None


def max_gap(s, decided):
    """
    Maximize the gap f of a split system over [lo, hi] by prune and search.

    Parameters
    ----------
    s : _Split
        Both line sets nonempty.
    decided : callable (value, tolerance) -> bool
        Early exit: True once a value already proves the system not empty.

    Returns
    -------
    x, value : float
        A maximizer and the maximum, or the first point found with ``decided`` True.

    """
    state = (s.up_m, s.up_c, s.low_m, s.low_c, s.lo, s.hi)
    while state[0].size > SMALL_SET or state[2].size > SMALL_SET:
        state, result = _search_step(s, *state, decided)
        if result is not None:
            return result
    return max_gap_plain(*state, s.zero)


def _witness(s, x, strict):
    """Return z = x u + y v with y inside [max lower, min upper] at x (or beyond one)."""
    g, h = _gap_at(x, s.up_m, s.up_c, s.low_m, s.low_c)
    if np.isfinite(g) and np.isfinite(h):
        y = 0.5 * (g + h)
    elif np.isfinite(g):
        y = g - (abs(g) + 1.0)
    elif np.isfinite(h):
        y = h + (abs(h) + 1.0)
    else:
        y = 0.0
    return x * s.u + y * s.v


def _interval_point(lo, hi):
    """Return a point of the interval [lo, hi] (inside it when it is open)."""
    if np.isfinite(lo) and np.isfinite(hi):
        return 0.5 * (lo + hi)
    if np.isfinite(lo):
        return lo + abs(lo) + 1.0
    if np.isfinite(hi):
        return hi - abs(hi) - 1.0
    return 0.0


def _interval_open(s, strict):
    """Return True when the P0 interval is not empty (has interior when strict)."""
    width = s.hi - s.lo
    return width > s.eps if strict else width >= -s.eps


def _gap_ok(value, tolerance, strict):
    """Return True where a gap value proves the system not empty."""
    return np.asarray(value > tolerance if strict else value >= -tolerance)


def _decide(A, b, strict, tol, direction, plain):
    """Return (empty, reason, split, x) after rules (i), (ii) and the gap search."""
    s = _split(A, b, strict, tol, direction)
    if s.zero_bad.any():
        return True, 'zero_row', s, None
    if not _interval_open(s, strict):
        return True, 'interval', s, None
    if s.up_m.size == 0 or s.low_m.size == 0:
        x = _interval_point(s.lo, s.hi)
        if np.isinf(s.lo) and np.isinf(s.hi):
            return False, 'rule_i' if (s.up_m.size or s.low_m.size) else 'no_constraints', s, x
        return False, 'rule_ii', s, x
    if plain:
        x, value = max_gap_plain(s.up_m, s.up_c, s.low_m, s.low_c, s.lo, s.hi, s.zero)
    else:
        x, value = max_gap(s, lambda val, tolerance: _gap_ok(val, tolerance, strict))
    tolerance = _tol_at(s, x, s.up_m, s.up_c, s.low_m, s.low_c)
    return not _gap_ok(value, tolerance, strict), 'gap', s, x


def is_empty(A, b, strict=True, tol=DEFAULT_TOLERANCES, direction=None):
    """
    Return True when {A z < b} (strict) or {A z <= b} is empty; the fast path, no certificate.

    Parameters
    ----------
    A : (n, 2) float
    b : (n,) float
    strict : bool
    tol : Tolerances
        ``tol.zero`` (see the module docstring).
    direction : (2,) float, optional
        The paper's v; default (0, 1).

    Examples
    --------
    >>> is_empty([[1.0, 0.0], [-1.0, 0.0]], [0.0, 0.0], strict=True)
    True
    >>> is_empty([[1.0, 0.0], [-1.0, 0.0]], [0.0, 0.0], strict=False)
    False

    """
    A, b = _validate(A, b)
    return _decide(A, b, strict, tol, direction, plain=False)[0]


def check_emptiness(A, b, strict=True, tol=DEFAULT_TOLERANCES, direction=None,
                    certificate=True, plain=False):
    """
    Decide emptiness of {A z < b} (strict) or {A z <= b}, with a witness or a certificate.

    Parameters
    ----------
    A : (n, 2) float
    b : (n,) float
    strict : bool
        True for {A z < b} (the paper's (14), (15)), False for {A z <= b}.
    tol : Tolerances
        ``tol.zero`` (see the module docstring).
    direction : (2,) float, optional
        The paper's v; default (0, 1).
    certificate : bool
        Build the Theorem 2 certificate when empty.
    plain : bool
        Use the plain O(n^3) maximization instead of prune and search (the reference path).

    Returns
    -------
    EmptinessResult

    Raises
    ------
    ValueError
        On shapes that do not match or values that are not finite.

    """
    A, b = _validate(A, b)
    empty, reason, s, x = _decide(A, b, strict, tol, direction, plain)
    if not empty:
        return EmptinessResult(False, _witness(s, x, strict), None, reason)
    y = _certificate(A, b, s, x, reason) if certificate else None
    return EmptinessResult(True, None, y, reason)


def check_emptiness_reference(A, b, strict=True, tol=DEFAULT_TOLERANCES, direction=None):
    """Run ``check_emptiness`` with the plain maximization (the reference path)."""
    return check_emptiness(A, b, strict, tol, direction, certificate=True, plain=True)


def _certificate(A, b, s, x, reason):
    """Return the Theorem 2 certificate y (n,) of an empty system, or None if not found."""
    y = np.zeros(A.shape[0])
    rows = s.rows
    if reason == 'zero_row':
        y[np.nonzero(s.zero_bad)[0][0]] = 1.0
    elif reason == 'interval':
        for k in (rows['lo'], rows['hi']):
            y[k] = 1.0 / abs(rows['q'][k])
    else:
        weights = _gap_certificate(s, x)
        if weights is None:
            return None
        for k, w in weights.items():
            y[k] += w
    y = y / rows['scale']
    return y / y.sum()


def _gap_certificate(s, x):
    """
    Return the certificate's nonzero weights {row: weight} at the maximizer x of the gap.

    Either active upper and lower lines whose slopes average to the same value (0 is in the
    subdifferential of f at x), or an upper and a lower line plus the P0 row of the end of
    [lo, hi] that x sits on. None when neither is found (rounding).
    """
    rows = s.rows
    up, low = rows['plus'], rows['minus']
    g, h = _gap_at(x, s.up_m, s.up_c, s.low_m, s.low_c)
    act = _tol_at(s, x, s.up_m, s.up_c, s.low_m, s.low_c)
    au = np.nonzero(s.up_m * x + s.up_c <= g + act)[0]
    al = np.nonzero(s.low_m * x + s.low_c >= h - act)[0]
    iu_min, iu_max = au[np.argmin(s.up_m[au])], au[np.argmax(s.up_m[au])]
    il_min, il_max = al[np.argmin(s.low_m[al])], al[np.argmax(s.low_m[al])]
    mu_min, mu_max = s.up_m[iu_min], s.up_m[iu_max]
    ml_min, ml_max = s.low_m[il_min], s.low_m[il_max]
    p = np.abs(rows['p'])
    out = {}
    if not (_steeper(ml_min, mu_max, s.zero) or _steeper(mu_min, ml_max, s.zero)):
        target = max(mu_min, ml_min)
        single, pair, ms = ((up[iu_min], (low[il_min], low[il_max]), (ml_min, ml_max))
                            if mu_min >= ml_min else
                            (low[il_min], (up[iu_min], up[iu_max]), (mu_min, mu_max)))
        theta = 1.0 if ms[1] == ms[0] else np.clip((ms[1] - target) / (ms[1] - ms[0]), 0, 1)
        out[single] = 1.0 / p[single]
        out[pair[0]] = out.get(pair[0], 0.0) + theta / p[pair[0]]
        out[pair[1]] = out.get(pair[1], 0.0) + (1.0 - theta) / p[pair[1]]
        return out
    end = 'lo' if mu_max < ml_min else 'hi'
    if rows[end] < 0 or x != (s.lo if end == 'lo' else s.hi):
        return None
    i, j = (iu_max, il_min) if end == 'lo' else (iu_min, il_max)
    rho = abs(s.low_m[j] - s.up_m[i])
    out[up[i]] = 1.0 / p[up[i]]
    out[low[j]] = 1.0 / p[low[j]]
    out[rows[end]] = rho / abs(rows['q'][rows[end]])
    return out


def certificate_holds(A, b, y, strict, tol=DEFAULT_TOLERANCES):
    """
    Check a Theorem 2 certificate: y >= 0, y != 0, y^T A = 0 and y^T b <= 0 (< 0 non-strict).

    Parameters
    ----------
    A : (n, 2) float
    b : (n,) float
    y : (n,) float
        The claimed certificate.
    strict : bool
        True for {A z < b}, False for {A z <= b}.
    tol : Tolerances
        ``emptiness_certificate``: residuals are judged relative to the size of the rows used,
        sum_i y_i (|a_i| + |b_i|), within this factor (rounding in the construction).

    Returns
    -------
    bool

    """
    A, b = _validate(A, b)
    y = np.asarray(y, dtype=float)
    if y.shape != b.shape or np.any(y < 0) or y.sum() <= 0:
        return False
    size = float(np.abs(y) @ (np.linalg.norm(A, axis=1) + np.abs(b)))
    slack = tol.emptiness_certificate * max(size, np.finfo(float).tiny)
    if np.abs(y @ A).max() > slack:
        return False
    return bool(y @ b <= slack) if strict else bool(y @ b < 0.0)

