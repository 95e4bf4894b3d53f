"""An arm that goes on beyond where its body leaves the view (reach_over.py, R1-R2), and the
monitor that allows for it."""

from __future__ import annotations

from ctrl_sim import Sim, config
import numpy as np
import pytest

from dia10_avoidance.core.control.controller import ReactiveController
from dia10_avoidance.core.control.status import ControllerStatus
from dia10_avoidance.core.model.kinematics import rpy_to_matrix
from dia10_avoidance.core.perception.depth_projection import CameraModel, Extrinsics
from dia10_avoidance.core.perception.seen_volume import Frustum, SeenVolume
from dia10_avoidance.core.safety.reach_over import ReachOver

MODEL = CameraModel(320, 240, 262.5, 262.5, 159.5, 119.5)
KINECT_AT = np.array([2.25, 0.0, 0.96])
KINECT_RPY = (-np.pi / 2, 0.0, np.pi / 2)
# the paper's Kinect: 2.25 m in front of the robot, 0.96 m high, looking along -x
KINECT = SeenVolume.of([Frustum(MODEL, Extrinsics(rpy_to_matrix(*KINECT_RPY), KINECT_AT),
                                0.8, 4.0)])


def top_of_view(x: float, y: float = 0.0) -> float:
    """The height (m) of the Kinect's top face at (x, y) (depth along -x; the face is a plane
    through the camera tilted by the vertical half-angle)."""
    return KINECT_AT[2] + (KINECT_AT[0] - x) * 119.5 / 262.5


def test_cut_points_are_where_a_body_leaves_through_the_top_or_a_side():
    reach = ReachOver(KINECT, 0.85, 0.1)
    x = 1.2
    top = top_of_view(x)
    pts = np.array([[x, 0.0, top - 0.05],    # just under the top face: cut
                    [x, 0.0, top - 0.3],     # well inside
                    [x, 0.0, 2 * KINECT_AT[2] - top + 0.05],  # just over the bottom face
                    [x, 0.6, 0.96],          # just inside the +y side (|y| < 0.64 at 1.05 m)
                    [x, -0.6, 0.96],         # and the -y side
                    [-1.7, 0.0, 0.96]])      # 3.95 m deep, at the end of the depth range
    cut = reach.cut_points(pts)
    np.testing.assert_array_equal(cut, pts[[0, 3, 4]])
    assert len(ReachOver(SeenVolume.of([]), 0.85, 0.1).cut_points(pts)) == 0


def test_the_bound_is_max_of_reach_and_depth_and_never_above_an_unseen_hand():
    """(R2) against its definition, and against every hand it stands for: points within R of
    a cut point and outside the view are never nearer a robot point than d_R says."""
    reach = ReachOver(KINECT, 0.85, 0.1)
    rng = np.random.default_rng(4)
    x = 1.2
    body = np.column_stack([np.full(200, x) + rng.uniform(-0.1, 0.1, 200),
                            rng.uniform(-0.2, 0.2, 200),
                            rng.uniform(0.6, top_of_view(x + 0.1), 200)])
    tree = reach.tree(body)
    cut = reach.cut_points(body)
    assert tree is not None and 0 < len(cut) < len(body)
    query = np.column_stack([rng.uniform(0.3, 1.2, 40), rng.uniform(-0.5, 0.5, 40),
                             rng.uniform(0.8, 1.9, 40)])
    got, nearest = reach.bound(tree, query)
    h, _ = KINECT.boundary(query)
    brute = np.linalg.norm(query[:, None] - cut[None], axis=2)
    np.testing.assert_allclose(got, np.maximum(brute.min(axis=1) - 0.85, h), atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(query - nearest, axis=1), brute.min(axis=1),
                               atol=1e-12)
    # hands: up to R from a cut point, where no camera sees
    d = rng.normal(size=(60000, 3))
    d *= (0.85 * rng.random(60000) ** (1 / 3) / np.linalg.norm(d, axis=1))[:, None]
    hands = cut[rng.integers(0, len(cut), 60000)] + d
    hands = hands[~KINECT.contains(hands)]
    assert len(hands) > 1000
    closest = np.array([np.linalg.norm(hands - q, axis=1).min() for q in query])
    assert np.all(closest >= got - 1e-9)
    # ... and it is not loose where the reach decides: some hand lies within 5 cm of it
    assert np.any(np.abs(closest - got) < 0.05)


def test_nothing_cut_or_out_of_reach_bounds_nothing():
    reach = ReachOver(KINECT, 0.85, 0.1)
    inside = np.array([[1.2, 0.0, 0.9], [1.25, 0.05, 0.95]])
    assert reach.tree(inside) is None
    got, _ = reach.bound(None, np.zeros((3, 3)))
    assert np.isinf(got).all()
    far = reach.tree(np.array([[1.2, 0.0, top_of_view(1.2) - 0.02]]))
    got, _ = reach.bound(far, np.array([[-1.0, 0.0, 1.0]]), upper=1.0)
    assert np.isinf(got).all()  # 2.2 m away: beyond upper + R
    with pytest.raises(ValueError):
        ReachOver(KINECT, 0.85, 0.0)


def _cell(profile, robot, reach_over: bool, cloud) -> tuple[ReactiveController, Sim]:
    cam = {'unseen.camera_positions': tuple(KINECT_AT),
           'unseen.camera_rpys': KINECT_RPY,
           'unseen.camera_intrinsics': (320, 240, 262.5, 262.5, 159.5, 119.5)}
    cfg = config(profile, **{'ssm.enabled': True, 'ssm.reach_over': reach_over,
                             'obstacles.min_points': 5, **cam})
    q0 = np.array(profile.robot.start_configuration)
    ctrl = ReactiveController(robot, cfg, profile.robot.sphere_spacing, q0)
    return ctrl, Sim(ctrl, cloud=cloud)


def test_a_person_whose_head_is_above_the_view_stops_the_arm_only_with_reach_over(
        robot, profile):
    """A person standing still 0.8 m in front of the tool, cut by the view's top face: the
    seen body is beyond S_p + the slowing margin once the tracker knows it stands still, so
    the plain monitor lets the arm run; with reach_over an arm raised beyond the top of the
    view could come down on the tool, which is less than S_p below the face: it stays in
    its protective stop, with the separation d_R of (R2)."""
    tool = Sim(_cell(profile, robot, False, None)[0]).step().frame.tool_position
    x = tool[0] + 0.8
    top = top_of_view(x)
    rng = np.random.default_rng(5)
    body = np.column_stack([x + rng.uniform(-0.1, 0.1, 3000),
                            tool[1] + rng.uniform(-0.2, 0.2, 3000),
                            rng.uniform(0.3, top - 0.01, 3000)])
    noise = np.random.default_rng(6)

    def cloud(t):  # a still body, with 2 mm of depth noise per frame
        return body + noise.normal(0.0, 0.002, body.shape)

    h, _ = KINECT.boundary(tool[None])
    assert 0.0 < h[0] < 0.2  # the tool is less than S_p below the top of the view
    outs = {}
    for on in (False, True):
        ctrl, sim = _cell(profile, robot, on, cloud)
        outs[on] = sim.run(4.0)
    off, on = outs[False][-1], outs[True][-1]
    assert off.status is not ControllerStatus.PROTECTIVE_STOP, off.reason
    assert off.ssm.terms.person_speed_known and off.ssm.separation > 0.6
    assert on.status is ControllerStatus.PROTECTIVE_STOP
    assert all(o.status is ControllerStatus.PROTECTIVE_STOP for o in outs[True][-1000:])
    # (R2) over the control spheres' surfaces and the tool, here each point's depth under
    # the top of the view where that is more than its reach bound
    frame = on.frame
    rows = np.vstack([frame.centres, frame.tool_position[None]])
    d_r, _ = ReachOver(KINECT, 0.85, 0.1).bound(ReachOver(KINECT, 0.85, 0.1).tree(body), rows)
    radii = np.append(ctrl.points.radii, 0.0)
    assert on.ssm.separation == pytest.approx((d_r - radii).min(), abs=0.01)
    assert on.ssm.separation <= h[0]
