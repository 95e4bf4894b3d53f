"""The reaction in proportion to the threat (reaction.py, T1-T3): a dead band for a still
obstacle beyond d_far, the whole reaction near or closing fast, continuous between."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dia10_avoidance.core.control.reaction import ThreatLaw

LAW = ThreatLaw(near=0.15, far=0.25, dead_speed=0.08, full_speed=0.3)


def test_the_dead_band_and_the_full_reaction():
    assert LAW.scale(0.25, 0.0) == 0.0
    assert LAW.scale(0.4, 0.05) == 0.0
    assert LAW.scale(math.inf, 0.0) == 0.0
    assert LAW.scale(0.15, 0.0) == 1.0
    assert LAW.scale(0.05, 0.0) == 1.0
    assert LAW.scale(0.5, 0.3) == 1.0
    assert LAW.scale(0.5, None) == 1.0  # a new obstacle whose speed is not known yet
    assert LAW.scale(0.2, 0.0) == pytest.approx(0.5)
    assert LAW.scale(0.5, 0.19) == pytest.approx(0.5)
    assert LAW.scale(0.2, 0.19) == pytest.approx(0.5)  # the larger of the two


def test_the_scale_is_continuous_and_monotone():
    gaps = np.linspace(0.0, 0.6, 241)
    speeds = np.linspace(0.0, 0.5, 201)
    by_gap = np.array([LAW.scale(g, 0.0) for g in gaps])
    by_speed = np.array([LAW.scale(0.5, v) for v in speeds])
    assert np.all(np.diff(by_gap) <= 0.0) and np.abs(np.diff(by_gap)).max() < 0.026
    assert np.all(np.diff(by_speed) >= 0.0) and np.abs(np.diff(by_speed)).max() < 0.012


def test_bad_parameters_are_refused():
    with pytest.raises(ValueError):
        ThreatLaw(0.3, 0.2, 0.0, 0.1)
    with pytest.raises(ValueError):
        ThreatLaw(0.1, 0.2, 0.2, 0.1)


def test_a_still_obstacle_beside_the_tool_moves_it_by_millimetres(robot, profile):
    """A still blob above the tool, 0.26 m from every link sphere's surface and from the
    tool point (d_far 0.25 m): with the yielding reference alone the tool gives way by
    centimetres; in proportion (a still obstacle, no tracker: tau_v = 0) by the 5 mm of eq.
    (22) at most."""
    from ctrl_sim import Sim, controller

    pts = np.random.default_rng(1).normal(scale=0.01, size=(60, 3))

    def run(proportional: bool) -> float:
        ctrl = controller(robot, profile, **{'ee_yield.enabled': True,
                                             'ee_yield.max_offset': 0.4,
                                             'ee_yield.proportional': proportional})
        sim = Sim(ctrl)
        tool0 = sim.tool()[0]
        frame = ctrl.laws.kinematics(ctrl.points, robot.with_controlled(ctrl.q_template,
                                                                        sim.theta))

        def gap(h):
            c = tool0 + np.array([0.0, 0.0, h])
            surface = np.linalg.norm(frame.centres - c, axis=1) - ctrl.points.radii
            return min(surface.min(), h) - 0.03  # the blob's own extent
        h = next(h for h in np.arange(0.2, 0.8, 0.005) if gap(h) >= 0.26)
        blob = tool0 + np.array([0.0, 0.0, h]) + pts
        sim.cloud = lambda t: blob
        sim.run(3.0)
        return float(np.linalg.norm(sim.tool()[0] - tool0))

    moved_plain = run(False)
    moved = run(True)
    assert moved_plain > 0.02
    assert moved < 0.006, (moved, moved_plain)
