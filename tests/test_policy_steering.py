"""Epsilon schedule and greedy policy (paper V-D); attention steering, eq. 7-8 (paper V-B)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mdarqn_cli.agent.policy import EpsilonSchedule, epsilon_greedy
from mdarqn_cli.agent.steering import attention_mark, cell_centre, indicators, next_position, omega


@pytest.mark.parametrize(("step", "eps"), [(0, 1.0), (7000, 0.775), (14000, 0.55), (28000, 0.1),
                                           (28001, 0.1), (10**6, 0.1)])
def test_epsilon_schedule(step: int, eps: float):
    assert EpsilonSchedule()(step) == pytest.approx(eps, abs=1e-12)


def test_epsilon_schedule_custom_and_negative():
    assert EpsilonSchedule(start=0.5, end=0.0, anneal_steps=10)(5) == pytest.approx(0.25)
    with pytest.raises(ValueError):
        EpsilonSchedule()(-1)


def test_greedy_at_epsilon_zero():
    rng = np.random.default_rng(0)
    assert epsilon_greedy(np.array([0.0, 1.0, 3.0, 2.0]), 0.0, rng) == (2, True)


def test_random_at_epsilon_one_is_uniform_and_not_greedy():
    rng = np.random.default_rng(1)
    draws = [epsilon_greedy(np.array([0.0, 0.0, 9.0, 0.0]), 1.0, rng) for _ in range(4000)]
    assert not any(g for _, g in draws)
    counts = np.bincount([a for a, _ in draws], minlength=4)
    assert np.all(np.abs(counts - 1000) < 120)  # binomial sd ~ 27: a 4.4 sd band


def test_ties_are_broken_at_random():
    rng = np.random.default_rng(2)
    actions = [epsilon_greedy(np.array([1.0, 5.0, 5.0, 0.0]), 0.0, rng)[0] for _ in range(1000)]
    counts = np.bincount(actions, minlength=4)
    assert counts[0] == counts[3] == 0
    assert 400 < counts[1] < 600 and counts[1] + counts[2] == 1000


def test_epsilon_half_explores_half_the_time():
    rng = np.random.default_rng(3)
    greedy = [epsilon_greedy(np.array([0.0, 1.0, 0.0, 0.0]), 0.5, rng)[1] for _ in range(2000)]
    assert 900 < sum(greedy) < 1100


def test_cell_centres_by_hand():
    # Tiling: (i + 0.5) * 198 / 7; receptive field: 12 i + (126 - 1) / 2.
    assert cell_centre(0) == pytest.approx(99 / 7) and cell_centre(3) == pytest.approx(99.0)
    assert cell_centre(6) == pytest.approx(6.5 * 198 / 7)
    assert cell_centre(0, "receptive") == 62.5 and cell_centre(6, "receptive") == 134.5


def test_attention_mark_is_the_argmax_cell_centre():
    beta = np.full((7, 7), 0.01)
    beta[2, 5] = 0.5  # row 2 (y), column 5 (x)
    x, y = attention_mark(beta)
    assert x == pytest.approx(5.5 * 198 / 7) and y == pytest.approx(2.5 * 198 / 7)
    with pytest.raises(ValueError):
        attention_mark(np.zeros((8, 7, 7)))


def test_indicators_default_fifths():
    # Cuts 39.6, 79.2, 118.8, 158.4.
    assert indicators((14.14, 183.86)) == (-2, 2)
    assert indicators((99.0, 70.7)) == (0, -1)
    assert indicators((155.6, 120.0)) == (1, 1)
    assert indicators((39.6, 158.4)) == (-1, 2)  # a value on a cut belongs to the upper region
    assert indicators((0.0, 198.0)) == (-2, 2)


def test_indicators_custom_thresholds():
    assert indicators((25.0, 25.0), (10, 20, 30, 40)) == (0, 0)
    assert indicators((25.0, 105.0), ((10, 20, 30, 40), (100, 120, 140, 160))) == (0, -1)
    assert indicators((25.0, 105.0), ((10, 20, 30, 40), None)) == (0, 0)  # y: default fifths
    with pytest.raises(ValueError):
        indicators((1.0, 1.0), (30, 20, 10, 0))


def test_eq7_inside_at_and_beyond_the_boundaries():
    assert next_position((1, -1), (0, 0)) == (1, -1)
    assert next_position((1, -1), (1, -1)) == (2, -2)  # exactly at both boundaries: kept
    assert next_position((1, -1), (2, -2)) == (0, 0)  # beyond: reset to 0
    assert next_position((-2, 2), (-1, 1)) == (0, 0)
    assert next_position((2, 0), (-2, 2)) == (0, 2)  # per axis
    assert next_position((-2, 1), (2, 2)) == (0, 0)


def test_eq8_values():
    assert omega((2, 0), (0, 0)) == pytest.approx((math.pi / 3, 0.0))
    assert omega((0, -1), (0, 2)) == pytest.approx((0.0, -math.pi / 3))
    assert omega((-2, 2), (2, -2)) == pytest.approx((-4 * math.pi / 6, 4 * math.pi / 9))
    assert omega((1, 1), (1, 1)) == (0.0, 0.0)
