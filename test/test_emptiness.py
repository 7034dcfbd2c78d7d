"""Tests of the 2-D emptiness check (paper section 3.4.2) and its Theorem 2 certificates."""

import dataclasses

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest
from scipy.optimize import linprog

from formclosure_core.closure.emptiness import (certificate_holds, check_emptiness,
                                                check_emptiness_reference, is_empty, max_gap_plain)
from formclosure_core.tolerances import DEFAULT_TOLERANCES

TOL = DEFAULT_TOLERANCES
# A witness of a non-strict system may miss a row by rounding: this many TOL.zero per unit of
# the system's scale (the touching tolerance of ``emptiness`` with room for the arithmetic).
WITNESS_SLACK = 1e3
# HiGHS decides feasibility to about 1e-7; systems whose best slack is closer to zero than this
# are left to the exact (integer) tests below.
LP_CLEAR = 1e-6


def lp_slack(A, b):
    """Return s* = max s s.t. A z + s <= b, s <= 1 (HiGHS), or -inf when infeasible."""
    n = A.shape[0]
    res = linprog([0.0, 0.0, -1.0], A_ub=np.hstack([A, np.ones((n, 1))]), b_ub=b,
                  bounds=[(None, None), (None, None), (None, 1.0)], method='highs')
    assert res.status in (0, 2), res.message
    return -res.fun if res.status == 0 else -np.inf


def assert_consistent(A, b, strict, result):
    """Check the witness or the certificate of a result."""
    if result.empty:
        assert result.certificate is not None, result.reason
        assert certificate_holds(A, b, result.certificate, strict)
        assert np.count_nonzero(result.certificate) <= 3
    else:
        z = result.witness
        scale = 1.0 + np.abs(b).max(initial=0.0) + np.abs(z).max() * np.abs(A).max(initial=0.0)
        residual = (A @ z - b).max(initial=-1.0)
        assert residual <= (0.0 if strict else WITNESS_SLACK * TOL.zero * scale), residual


def random_system(rng, kind, n):
    """Return (A, b) of one of several families of random systems."""
    A = rng.normal(size=(n, 2))
    shift = rng.uniform(0.0, 3.0)  # larger shifts make nonempty systems more likely
    if kind == 'generic':
        b = rng.normal(size=n) + shift
    elif kind == 'mostly_empty':
        b = rng.normal(size=n) - 1.0
    elif kind == 'parallel':
        A = np.outer(rng.choice([-1.0, 1.0], n) * rng.uniform(0.1, 2.0, n), rng.normal(size=2))
        b = rng.normal(size=n) + shift
    elif kind == 'parallel_to_axis':
        A = np.outer(rng.choice([-1.0, 1.0], n) * rng.uniform(0.1, 2.0, n), [1.0, 0.0])
        b = rng.normal(size=n) + shift
    elif kind == 'unbounded':
        A[:, 1] = np.abs(A[:, 1])
        b = rng.normal(size=n)
    else:  # 'thin': nearly touching at a random point
        b = A @ rng.normal(size=2) + 0.05 * rng.uniform(-1.0, 1.0, n) * shift
    return A, b


KINDS = ['generic', 'mostly_empty', 'parallel', 'parallel_to_axis', 'unbounded', 'thin']


@pytest.mark.parametrize('kind', KINDS)
def test_check_emptiness_random_systems_agree_with_highs(kind):
    rng = np.random.default_rng(sum(map(ord, kind)))
    counts = {True: 0, False: 0}
    for _ in range(400):
        n = int(rng.integers(1, 40))
        A, b = random_system(rng, kind, n)
        slack = lp_slack(A, b)
        for strict in (True, False):
            result = check_emptiness(A, b, strict)
            assert result.empty == is_empty(A, b, strict)
            assert_consistent(A, b, strict, result)
            if abs(slack) > LP_CLEAR:
                assert result.empty == (slack < 0), (kind, strict, slack, result.reason)
                counts[result.empty] += 1
    if kind == 'unbounded':  # every row has v . a >= 0 for v = (0, 1): rule (i) or (ii)
        assert counts[False] > 300, counts
    elif kind == 'mostly_empty':
        assert counts[True] > 300 and counts[False] > 5, counts
    else:
        assert min(counts.values()) > 40, counts


@pytest.mark.parametrize('kind', KINDS)
def test_check_emptiness_fast_path_matches_plain_reference(kind):
    rng = np.random.default_rng(7 + sum(map(ord, kind)))
    for _ in range(200):
        A, b = random_system(rng, kind, int(rng.integers(1, 25)))
        for strict in (True, False):
            fast, plain = check_emptiness(A, b, strict), check_emptiness_reference(A, b, strict)
            assert fast.empty == plain.empty
            assert_consistent(A, b, strict, plain)


def test_check_emptiness_large_systems_agree_with_highs():
    rng = np.random.default_rng(11)
    for _ in range(60):
        n = int(rng.integers(200, 3000))
        A, b = random_system(rng, 'thin' if rng.uniform() < 0.5 else 'generic', n)
        slack = lp_slack(A, b)
        result = check_emptiness(A, b, strict=False)
        assert_consistent(A, b, False, result)
        if abs(slack) > LP_CLEAR:
            assert result.empty == (slack < 0)


def exact_touching_system(rng):
    """Integer rows through an integer point z0 plus rows with integer slack >= 1 at z0."""
    z0 = rng.integers(-3, 4, size=2).astype(float)
    tight = rng.integers(-3, 4, size=(int(rng.integers(1, 6)), 2)).astype(float)
    tight = tight[np.any(tight != 0, axis=1)]
    loose = rng.integers(-3, 4, size=(int(rng.integers(0, 6)), 2)).astype(float)
    A = np.vstack([tight, loose])
    b = A @ z0 + np.concatenate([np.zeros(len(tight)), rng.integers(1, 4, size=len(loose))])
    return A, b, tight


def test_check_emptiness_exact_touching_systems_strict_vs_non_strict():
    # The non-strict system always holds z0. The strict one is nonempty iff some direction
    # leaves z0 into the open side of every tight row: max s s.t. T d + s <= 0, |d| <= 1 is
    # positive (integer data: the LP value is 0 or clearly positive).
    rng = np.random.default_rng(3)
    seen = {True: 0, False: 0}
    for _ in range(400):
        A, b, tight = exact_touching_system(rng)
        if tight.shape[0] == 0:
            continue
        assert not check_emptiness(A, b, strict=False).empty
        res = linprog([0.0, 0.0, -1.0], A_ub=np.hstack([tight, np.ones((len(tight), 1))]),
                      b_ub=np.zeros(len(tight)), bounds=[(-1, 1), (-1, 1), (None, 1)],
                      method='highs')
        strict_empty = -res.fun < 1e-9
        result = check_emptiness(A, b, strict=True)
        assert result.empty == strict_empty
        assert_consistent(A, b, True, result)
        seen[strict_empty] += 1
    assert min(seen.values()) > 50, seen


@pytest.mark.parametrize('A, b, strict_empty, plain_empty', [
    ([[1, 0], [-1, 0]], [0, 0], True, False),                # a line
    ([[1, 0], [-1, 0]], [1, -1], True, False),               # x <= 1 and x >= 1: a line
    ([[1, 0], [-1, 0]], [1, -2], True, True),                # x <= 1 and x >= 2
    ([[1, 0], [-1, 0]], [1, 1], False, False),               # a strip
    ([[0, 1], [0, -1]], [-1, 0], True, True),                # y <= -1 and y >= 0
    ([[1, 1], [-1, 0], [0, -1]], [0, 0, 0], True, False),    # a triangle shrunk to the origin
    ([[1, 1], [-1, 0], [0, -1]], [1, 0, 0], False, False),   # a triangle
    ([[1, 0]], [-5], False, False),                          # a half-plane
    ([[0, 0]], [0], True, False),                            # 0 < 0 / 0 <= 0
    ([[0, 0], [1, 0]], [1, 0], False, False),
    ([[0, 0]], [-1], True, True),
])
def test_check_emptiness_analytic_cases_expected(A, b, strict_empty, plain_empty):
    A, b = np.asarray(A, dtype=float), np.asarray(b, dtype=float)
    for strict, expected in ((True, strict_empty), (False, plain_empty)):
        result = check_emptiness(A, b, strict)
        assert result.empty == expected, (strict, result)
        assert_consistent(A, b, strict, result)


def test_check_emptiness_no_constraints_nonempty():
    result = check_emptiness(np.zeros((0, 2)), np.zeros(0))
    assert not result.empty and result.reason == 'no_constraints'


def test_check_emptiness_rules_i_and_ii_named():
    # All rows have v . a > 0 (v = (0, 1)) and no P0 row: rule (i).
    assert check_emptiness([[0.3, 1.0], [-0.2, 2.0]], [0.0, -3.0]).reason == 'rule_i'
    # P- empty, P0 = {x <= 1, x >= 2}: rule (ii) reduces to the P0 interval, empty.
    result = check_emptiness([[0.0, 1.0], [1.0, 0.0], [-1.0, 0.0]], [0.0, 1.0, -2.0])
    assert result.empty and result.reason == 'interval'
    result = check_emptiness([[0.0, 1.0], [1.0, 0.0], [-1.0, 0.0]], [0.0, 2.0, -1.0])
    assert not result.empty and result.reason == 'rule_ii'


@settings(max_examples=40, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2 ** 32 - 1), angle=st.floats(0.0, 2.0 * np.pi))
def test_check_emptiness_direction_does_not_change_verdict(seed, angle):
    rng = np.random.default_rng(seed)
    A, b = random_system(rng, KINDS[seed % len(KINDS)], int(rng.integers(1, 40)))
    if abs(lp_slack(A, b)) <= LP_CLEAR:
        return
    for strict in (True, False):
        base = check_emptiness(A, b, strict)
        turned = check_emptiness(A, b, strict, direction=[np.cos(angle), np.sin(angle)])
        assert base.empty == turned.empty
        assert_consistent(A, b, strict, turned)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2 ** 32 - 1), factor=st.floats(1e-3, 1e3))
def test_check_emptiness_row_scaling_and_rotation_invariant(seed, factor):
    rng = np.random.default_rng(seed)
    A, b = random_system(rng, KINDS[seed % len(KINDS)], int(rng.integers(1, 40)))
    if abs(lp_slack(A, b)) <= LP_CLEAR:
        return
    theta = rng.uniform(0.0, 2.0 * np.pi)
    rot = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
    scales = factor * rng.uniform(0.5, 2.0, len(b))
    for strict in (True, False):
        base = is_empty(A, b, strict)
        assert is_empty(scales[:, None] * A @ rot, scales * b, strict) == base


def test_certificate_holds_rejects_bad_certificates():
    A = np.array([[1.0, 0.0], [-1.0, 0.0]])
    b = np.array([1.0, -2.0])          # x <= 1 and x >= 2: empty
    good = check_emptiness(A, b).certificate
    assert certificate_holds(A, b, good, strict=True)
    assert certificate_holds(A, b, good, strict=False)
    assert not certificate_holds(A, b, np.array([1.0, -0.5]), strict=True)   # negative entry
    assert not certificate_holds(A, b, np.zeros(2), strict=True)             # zero
    assert not certificate_holds(A, b, np.array([1.0, 0.5]), strict=True)    # y^T A != 0
    touching = np.array([0.0, 0.0])     # x <= 0 and x >= 0: strict empty, non-strict not
    y = check_emptiness(A, touching, strict=True).certificate
    assert certificate_holds(A, touching, y, strict=True)
    assert not certificate_holds(A, touching, y, strict=False)


def test_certificate_holds_residual_judged_by_emptiness_certificate():
    A = np.array([[1.0, 0.0], [-1.0, 0.0]])
    b = np.array([1.0, -2.0])                 # x <= 1 and x >= 2: empty, y = (1, 1) / 2
    y = np.array([0.5 + 1e-11, 0.5])          # y^T A = (1e-11, 0); rows' size 2.5
    assert certificate_holds(A, b, y, strict=True, tol=DEFAULT_TOLERANCES)
    tight = dataclasses.replace(DEFAULT_TOLERANCES, emptiness_certificate=1e-12)
    assert not certificate_holds(A, b, y, strict=True, tol=tight)


def test_max_gap_plain_tent_and_unbounded():
    # f(x) = min(x, -x) - max(-1) on R: maximum 1 at x = 0.
    x, value = max_gap_plain(np.array([1.0, -1.0]), np.zeros(2), np.array([0.0]),
                             np.array([-1.0]), -np.inf, np.inf)
    assert x == 0.0 and value == 1.0
    # f(x) = x - 0 on [0, inf): unbounded; the returned x has f > 0.
    x, value = max_gap_plain(np.array([1.0]), np.zeros(1), np.array([0.0]), np.zeros(1),
                             0.0, np.inf)
    assert value == np.inf and x > 0.0


@pytest.mark.parametrize('A, b', [(np.zeros((3, 2)), np.zeros(2)),
                                  (np.zeros((2, 2)), np.array([0.0, np.nan]))])
def test_check_emptiness_bad_input_raises(A, b):
    with pytest.raises(ValueError, match='finite'):
        check_emptiness(A, b)
