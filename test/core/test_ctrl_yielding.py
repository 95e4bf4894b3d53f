"""The yielding offset (Y1): steady state f_r / k_y, bound, exponential return."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dia10_avoidance.core.yielding import YieldingOffset


def test_a_constant_push_settles_at_f_r_over_k():
    y = YieldingOffset(return_rate=1.5, max_offset=1.0)
    f_r = np.array([0.0, 0.2, 0.1])
    for _ in range(5000):
        o, rate = y.step(f_r, 0.002)
    np.testing.assert_allclose(o, f_r / 1.5, rtol=1e-6)
    assert np.linalg.norm(rate) < 1e-6


def test_the_offset_never_exceeds_its_bound():
    y = YieldingOffset(return_rate=0.1, max_offset=0.05)
    for _ in range(2000):
        o, _ = y.step(np.array([0.35, 0.0, 0.0]), 0.002)
        assert np.linalg.norm(o) <= 0.05 + 1e-12


def test_without_push_the_offset_decays_at_the_return_rate():
    y = YieldingOffset(return_rate=2.0, max_offset=1.0)
    y.offset = np.array([0.2, 0.0, 0.0])
    steps = 500  # 1 s
    for _ in range(steps):
        o, rate = y.step(None, 0.002)
    assert o[0] == pytest.approx(0.2 * math.exp(-2.0), rel=0.01)
    assert rate[0] < 0


def test_rate_is_the_finite_difference_and_bad_input_does_not_move_it():
    y = YieldingOffset(return_rate=1.0, max_offset=1.0)
    o1, _ = y.step(np.array([0.1, 0, 0]), 0.01)
    o2, rate = y.step(np.array([0.1, 0, 0]), 0.01)
    np.testing.assert_allclose(rate, (o2 - o1) / 0.01)
    o3, _ = y.step(np.array([np.nan, 0, 0]), 0.01)
    assert np.all(np.isfinite(o3)) and o3[0] < o2[0]
    with pytest.raises(ValueError):
        YieldingOffset(0.0, 1.0)
