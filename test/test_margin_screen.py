"""Specification of the margin screen: NNLS answers "does the LP margin reach a target?"."""

import doctest

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from formclosure_core.closure import screen as margin_screen
from formclosure_core.closure.lp import lp_margin
from formclosure_core.closure.screen import margin_reaches
from generated_cases import box_grasps

# Grasps whose LP margin lies this close to the target may go either way (rounding).
BOUNDARY = 1e-8


@pytest.fixture(scope='module')
def grasps():
    rng = np.random.default_rng(5)
    return [*box_grasps(rng, 200, 4, 8, (0.0, 1.0)), *box_grasps(rng, 100, 3, 6, (0.2, 1.0))]


@pytest.mark.parametrize('target', [0.0, 1e-5, 1e-3])
def test_screen_agrees_with_the_lp_margin_away_from_the_target(grasps, target):
    outcomes = {True: 0, False: 0}
    for W in grasps:
        margin, _ = lp_margin(W)
        if abs(margin - target) <= BOUNDARY:
            continue
        reached = margin_reaches(W, target).reached
        assert reached == (margin >= target)
        outcomes[reached] += 1
    assert min(outcomes.values()) >= 50


def test_weights_of_a_reached_target_are_a_margin_certificate(grasps):
    target = 1e-4
    for W in grasps:
        reached, alpha, residual = margin_reaches(W, target)
        if reached:
            assert np.max(np.abs(W @ alpha)) <= 1e-12 * max(1.0, np.max(np.abs(W)))
            assert alpha.sum() == pytest.approx(1.0, abs=1e-12)
            assert alpha.min() >= target - 1e-15
            assert residual <= 1e-12


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2 ** 32 - 1), low=st.floats(0.0, 2e-2), high=st.floats(0.0, 2e-2))
def test_a_reached_target_means_every_lower_one_is_reached(seed, low, high):
    low, high = sorted((low, high))
    W = box_grasps(np.random.default_rng(seed), 1, 4, 6, (0.0, 1.0))[0]
    if margin_reaches(W, high).reached:
        assert margin_reaches(W, low).reached


def test_input_not_modified(grasps):
    W = grasps[0].copy()
    margin_reaches(W, 1e-4)
    np.testing.assert_array_equal(W, grasps[0])


def test_margin_screen_docstring_examples_run():
    result = doctest.testmod(margin_screen)
    assert result.attempted > 0 and result.failed == 0


def test_residual_grows_with_the_shortfall_of_the_margin(grasps):
    """The residual ranks placements for the descent's stall rule: targets just above t*."""
    checked = 0
    for W in grasps:
        margin, _ = lp_margin(W)
        shortfalls = np.array([1e-5, 1e-4, 1e-3, 3e-3])
        if not (0.0 < margin and margin + shortfalls[-1] < 1.0 / W.shape[1]):
            continue  # only targets the margin could reach (below 1/N)
        residuals = [margin_reaches(W, margin + d).residual for d in shortfalls]
        assert residuals[0] > 0.0 and residuals == sorted(residuals)
        checked += 1
    assert checked >= 50
