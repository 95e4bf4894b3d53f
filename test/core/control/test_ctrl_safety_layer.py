"""The safety layer inside the controller (issue 7): obstacle tracking in observe(), the
escape law acting on eq. (22), and speed and separation monitoring with each state."""

from __future__ import annotations

import itertools

from ctrl_sim import DT, Sim, config, controller
import numpy as np
import pytest

from dia10_avoidance.core.control.controller import ReactiveController
from dia10_avoidance.core.control.status import ControllerStatus, StatusFlags
from dia10_avoidance.core.safety.ssm import SsmState, protective_separation


def blob(centre, n=400, radius=0.06, seed=0):
    """A dense ball of points (a hand), m."""
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    d *= (radius * rng.random(n) ** (1 / 3) / np.linalg.norm(d, axis=1))[:, None]
    return np.asarray(centre, dtype=float) + d


def tool_of(sim):
    return sim.tool()[0]


def test_off_by_default_no_tracker_and_no_motion(robot, profile):
    ctrl = controller(robot, profile)
    assert ctrl.tracker is None and ctrl.ssm is None
    obs = ctrl.observe(blob([1.5, 0.0, 1.0]), 0.0)
    assert obs.motion is None
    out = Sim(ctrl).step()
    assert out.ssm is None and out.escape is None


def test_observe_tracks_a_moving_obstacle(robot, profile):
    ctrl = controller(robot, profile, **{'escape.enabled': True})
    v = np.array([0.0, -0.6, 0.0])
    for k in range(15):
        t = k / 30.0
        obs = ctrl.observe(blob(np.array([1.6, 0.5, 1.0]) + v * t, seed=k), t)
    near = obs.motion.velocity_near(np.array([1.6, 0.0, 1.0]))
    np.testing.assert_allclose(near.velocity[0], v, atol=0.1)
    assert obs.motion.max_confirmed_speed == pytest.approx(0.6, abs=0.1)
    # a stamp that goes back restarts the tracker instead of failing
    obs = ctrl.observe(blob([1.6, 0.5, 1.0]), 0.0)
    assert not obs.motion.confirmed.any()


def _monitored(robot, profile, cloud, **changes):
    ctrl = controller(robot, profile, **{'ssm.enabled': True, **changes})
    return ctrl, Sim(ctrl, cloud=cloud)


def test_separation_is_the_smallest_surface_distance(robot, profile):
    ctrl, sim = _monitored(robot, profile, None)
    sim.step()  # the first cycle: where the tool and spheres are
    frame = sim.outputs[-1].frame
    point = frame.tool_position + np.array([0.5, 0.0, 0.0])
    # six points within 1 mm: an obstacle for the monitor (ssm.min_points = 5), noise for
    # the tracker (min_cluster_points = 10)
    cloud = point + 1e-3 * np.random.default_rng(0).uniform(-1, 1, size=(6, 3))
    obs = ctrl.observe(cloud, sim.t)
    out = sim.step(obstacles=obs)
    gaps = np.linalg.norm(frame.centres - point, axis=1) - ctrl.points.radii
    expected = min(gaps.min(), float(np.linalg.norm(frame.tool_position - point)))
    assert out.ssm.separation == pytest.approx(expected, abs=4e-3)  # the arm moved 1 cycle
    # points the tracker treats as noise have an unknown speed: 1.6 m/s is assumed
    assert not out.ssm.terms.person_speed_known
    assert out.ssm.terms.person_speed == pytest.approx(1.6)


def test_a_few_flying_pixels_do_not_stop_the_arm(robot, profile):
    """Fewer than ssm.min_points points near the tool are sensor noise for the monitor;
    as many as min_points are an obstacle of unknown speed: a protective stop."""
    ctrl0 = controller(robot, profile)
    tool0 = Sim(ctrl0).step().frame.tool_position
    rng = np.random.default_rng(1)
    for count, stops in ((4, False), (5, True)):
        pts = tool0 + np.array([0.3, 0.0, 0.0]) + 0.005 * rng.normal(size=(count, 3))
        _ctrl, sim = _monitored(robot, profile, lambda t, pts=pts: pts)
        outs = sim.run(0.1)
        stopped = any(o.status is ControllerStatus.PROTECTIVE_STOP for o in outs)
        assert stopped is stops, count


def test_nobody_in_range_is_clear_at_full_speed(robot, profile):
    _ctrl, sim = _monitored(robot, profile, lambda t: blob([4.5, 0.0, 1.0]))
    out = sim.run(0.5)[-1]
    assert out.ssm.state is SsmState.CLEAR and out.ssm.scale == 1.0
    assert out.speed_scale == 1.0 and not out.flags & StatusFlags.SPEED_REDUCED


def test_a_person_close_to_the_tool_makes_a_protective_stop_then_resume(robot, profile):
    """The standard's stop (evade_in_stop false, the default). A hand 0.15 m from the tool
    (below S_p): every joint comes to rest within ssm.stop_time and holds; the hand leaves:
    after the hold time the arm resumes and finishes its task."""
    here = {'near': True}
    ctrl0 = controller(robot, profile)
    tool0 = Sim(ctrl0).step().frame.tool_position
    person = tool0 + np.array([0.0, -0.21, 0.0])

    def cloud(t):
        return blob(person, seed=int(t * 30)) if here['near'] else np.zeros((0, 3))

    ctrl, sim = _monitored(robot, profile, cloud)
    assert not ctrl.cfg.ssm.evade_in_stop
    # move first, so there is something to stop: a goal 0.1 m away
    ctrl.set_goal(tool0 + np.array([0.0, 0.0, 0.1]), np.eye(3))
    here['near'] = False
    sim.run(0.4)
    moving = np.abs(sim.outputs[-1].u).max()
    assert moving > 0.05
    here['near'] = True
    outs = sim.run(1.0)
    stop = [o for o in outs if o.status is ControllerStatus.PROTECTIVE_STOP]
    assert stop, [o.status.name for o in outs[::50]]
    every = sim.outputs
    first = every.index(stop[0])
    assert first > 0
    u0 = every[first - 1].u
    rate = np.maximum(ctrl.limits.max_acceleration, np.abs(u0) / ctrl.cfg.ssm.stop_time)
    for before, after in zip(every[first - 1:], every[first:], strict=False):
        assert np.all(np.abs(after.u) <= np.abs(before.u) + 1e-12)  # never speeds up
        assert np.all(np.abs(after.u - before.u) <= rate * DT + 1e-12)
    at_rest = ctrl.cfg.ssm.stop_time / DT + 1
    assert all(not o.u.any() for o in every[first + int(at_rest):])
    assert all(o.status is ControllerStatus.PROTECTIVE_STOP for o in stop)
    assert np.abs(outs[-1].u).max() == 0.0
    assert outs[-1].ssm.separation <= outs[-1].ssm.protective_distance
    held = tool_of(sim)
    sim.run(0.5)
    np.testing.assert_allclose(tool_of(sim), held, atol=1e-9)  # stopped means stopped
    # the person leaves: resume after resume_hold_time, ramp up over resume_time
    here['near'] = False
    outs = sim.run(0.3)
    assert outs[-1].status is ControllerStatus.PROTECTIVE_STOP  # still holding (0.5 s)
    outs = sim.run(3.0)
    states = [o.ssm.state for o in outs]
    assert SsmState.RESUMING in states
    assert states[-1] is SsmState.CLEAR
    assert outs[-1].status in (ControllerStatus.NORMAL, ControllerStatus.AVOIDING)
    sim.run(2.0)
    np.testing.assert_allclose(tool_of(sim), tool0 + np.array([0.0, 0.0, 0.1]), atol=2e-3)


def test_in_an_evasive_stop_the_arm_gives_way_and_never_moves_toward_the_hand(robot, profile):
    """evade_in_stop (opt-in, EVADING): the task stops, every point near the hand backs away.
    A hand that comes to 0.1 m from the tool: the arm gives way, the separation grows, no
    monitored point moves toward the hand faster than evade_toward_speed (plus what the
    acceleration limit needs to brake the task motion), and the command stays within the
    acceleration limit. When the hand leaves the arm resumes and goes back to its goal."""
    ctrl0 = controller(robot, profile)
    tool0 = Sim(ctrl0).step().frame.tool_position
    state = {'hand': None}

    def cloud(t):
        return np.zeros((0, 3)) if state['hand'] is None else blob(state['hand'], seed=int(t * 30))

    ctrl, sim = _monitored(robot, profile, cloud, **{'ssm.evade_in_stop': True})
    sim.run(0.2)
    state['hand'] = tool0 + np.array([0.0, -0.16, 0.0])
    outs = sim.run(1.5)
    assert not any(o.status is ControllerStatus.PROTECTIVE_STOP for o in outs)
    stops = [o for o in outs if o.status is ControllerStatus.EVADING]
    assert len(stops) >= 0.5 * len(outs)  # until the arm has backed off beyond S_p
    assert all('evading' in o.reason for o in stops)
    seps = [o.ssm.separation for o in stops]
    assert seps[-1] > seps[0] + 0.05  # the tool gave way
    tool_now = tool_of(sim)
    assert tool_now[1] > tool0[1] + 0.02  # away from the hand (which is at -y)
    accel = ctrl.limits.max_acceleration * DT
    every = sim.outputs
    for before, after in itertools.pairwise(every):
        assert np.all(np.abs(after.u - before.u) <= accel + 1e-12)
    # Once the task motion has braked. The cap acts on the wanted command; the acceleration
    # limit and the null-space blend change it a little, and this check uses the newest
    # cycle's nearest points: a 50 % allowance.
    for o in stops[100:]:
        assert ctrl.separation.toward_speed(o.frame, o.u) <= 1.5 * ctrl.cfg.ssm.evade_toward_speed
    # the whole arm backed off (ssm.evade_range 1 m): the way back takes a few seconds
    assert np.linalg.norm(tool_now - tool0) > 0.1
    state['hand'] = None
    outs = sim.run(9.0)
    assert outs[-1].ssm.state is SsmState.CLEAR
    np.testing.assert_allclose(tool_of(sim), tool0, atol=2e-3)


def _surface_gap(ctrl, frame, point):
    gaps = np.linalg.norm(frame.centres - point, axis=1) - ctrl.points.radii
    return min(gaps.min(), float(np.linalg.norm(frame.tool_position - point)))


def test_slowing_between_s_p_and_s_p_plus_margin(robot, profile):
    """A still person at a separation inside (S_p, S_p + margin). Their speed is unknown at
    first (a new track: 1.6 m/s, S_p ~ 1 m): a protective stop. Once the track is confirmed
    (speed ~0, S_p = 0.22 m) the arm resumes, and the reference and the tool speed limits
    are scaled by the monitor's s < 1."""
    ctrl0 = controller(robot, profile)
    frame0 = Sim(ctrl0).step().frame
    cfg = ctrl0.cfg.ssm
    s_p = protective_separation(0.0, 0.0, cfg).total
    want = s_p + 0.5 * cfg.slow_margin
    ahead = np.array([1.0, 0.0, 0.0])  # in front of the tool, toward the camera
    lo, hi = 0.0, 2.0
    for _ in range(60):  # the distance along +x at which the hand's surface gap is `want`
        mid = 0.5 * (lo + hi)
        gap = _surface_gap(ctrl0, frame0, frame0.tool_position + mid * ahead) - 0.06
        lo, hi = (mid, hi) if gap < want else (lo, mid)
    person = frame0.tool_position + hi * ahead

    _ctrl, sim = _monitored(robot, profile, lambda t: blob(person, seed=int(t * 30)),
                           **{'ssm.use_closing_rate': False})
    first = sim.run(0.1)
    assert first[-1].status is ControllerStatus.PROTECTIVE_STOP
    assert not first[0].ssm.terms.person_speed_known
    outs = sim.run(3.0)
    out = outs[-1]
    assert out.ssm.terms.person_speed_known
    assert out.ssm.terms.person_speed < 0.1
    assert out.ssm.state is SsmState.SLOWING, out.ssm
    assert 0.0 < out.ssm.scale < 1.0
    assert out.speed_scale == pytest.approx(out.ssm.scale)
    assert out.status is ControllerStatus.SPEED_REDUCED


def test_escape_turns_the_reaction_away_from_a_fast_head_on_obstacle(robot, profile):
    """A hand coming at the tool along -y at 1.2 m/s: with the escape the reaction gets a
    component normal to the hand's velocity (the paper's f_r is straight back along +y...
    i.e. along the hand's motion); the magnitude is kept."""
    ctrl0 = controller(robot, profile)
    tool0 = Sim(ctrl0).step().frame.tool_position
    v = np.array([0.0, 1.2, 0.0])
    start = tool0 - np.array([0.0, 1.0, 0.0])

    def cloud(t):
        return blob(start + v * min(t, 0.65), seed=int(t * 30))

    results = {}
    for enabled in (False, True):
        ctrl = controller(robot, profile, **{'escape.enabled': enabled, 'ee_yield.enabled': True})
        sim = Sim(ctrl, cloud=cloud)
        results[enabled] = sim.run(0.6)
    plain = [o for o in results[False] if o.ee is not None and o.ee.active]
    assert plain and all(o.escape is None for o in results[False])
    turned = [o for o in results[True] if o.escape is not None and o.escape.rotation > 0.0]
    assert turned, 'the escape never engaged'
    assert any(o.flags & StatusFlags.ESCAPING for o in turned)
    o = turned[-1]
    f_r, esc = o.ee.f_r, o.escape.velocity
    assert np.linalg.norm(esc) == pytest.approx(np.linalg.norm(f_r), rel=1e-9)
    unit_v = v / np.linalg.norm(v)
    normal = esc - (esc @ unit_v) * unit_v
    assert np.linalg.norm(normal) > 0.3 * np.linalg.norm(esc)
    assert esc @ f_r > 0.0  # never toward the obstacle


def test_evading_counts_where_a_tracked_person_goes(robot, profile):
    """The evasion's cap looks at where each tracked obstacle point goes over the stopping
    time, not only where it is: a tool moving along a person's path (perpendicular to the
    person now) approaches the person's predicted position."""
    ctrl, sim = _monitored(robot, profile, None, **{'ssm.evade_in_stop': True})
    frame = sim.step().frame
    tool = frame.tool_position
    obs = None
    for k in range(10):  # a person's hand passing at 1.2 m/s along +x, 0.3 m beside the tool
        t = k / 30.0
        obs = ctrl.observe(blob(tool + np.array([-0.4 + 1.2 * t, -0.3, 0.0]), seed=k), t)
    assert obs.motion.velocity_near(tool + np.array([-0.04, -0.3, 0.0])).track_id[0] >= 0
    ctrl.separation.monitor(frame, np.vstack([frame.centres, tool[None]]), obs, 0.3,
                            np.zeros(ctrl.n))
    u = np.linalg.pinv(frame.jacobian[:3]) @ np.array([0.1, 0.0, 0.0])  # the tool along +x
    now = ctrl.separation.toward_speed(frame, u)
    ahead = ctrl.separation.toward_speed(frame, u, obs, ctrl.cfg.ssm.stop_time)
    assert ahead > now + 0.03, (now, ahead)
    assert ctrl.separation.toward_speed(frame, u, obs, 0.0) == now


def test_evading_on_stale_obstacle_data_keeps_the_reduced_speed(robot, profile):
    """Obstacle data older than safety.obstacle_timeout ('slow') scales every motion by
    reduced_tool_speed / max_tool_speed: the evasion too."""
    ctrl, sim = _monitored(robot, profile, None, **{'ssm.evade_in_stop': True})
    tool = sim.step().frame.tool_position
    obs = ctrl.observe(blob(tool + np.array([0.0, -0.16, 0.0])), 0.0)
    cfg = ctrl.cfg
    factor = cfg.safety.reduced_tool_speed / cfg.limits.max_tool_speed
    sim.t = cfg.safety.obstacle_timeout + 0.05
    outs = [sim.step(obstacles=obs) for _ in range(300)]
    assert all(o.flags & StatusFlags.OBSTACLE_STALE for o in outs)
    assert all(o.status is ControllerStatus.EVADING for o in outs), outs[-1].status
    top = max(float(np.max(np.abs(o.u) / ctrl.limits.max_velocity)) for o in outs)
    assert 0.0 < top <= factor + 1e-9, (top, factor)


def test_what_the_fields_react_to_is_monitored_too(robot, profile):
    """With the monitor's own input, a hand that has just come into view can be a group the
    fields count (obstacles.min_points points of the fine cloud) but fill fewer than
    ssm.min_points cells of the monitor's coarse cloud. The monitor must see it at once
    (here 0.15 m from the tool, below S_p: a protective stop in the same cycle), not leave
    the fields to push the arm at it until the monitor's cloud fills in."""
    q0 = np.array(profile.robot.start_configuration)
    cfg = config(profile, **{'ssm.enabled': True, 'obstacles.min_points': 5})
    ctrl = ReactiveController(robot, cfg, profile.robot.sphere_spacing, q0,
                              monitor_input=True)
    sim = Sim(ctrl)
    tool = sim.step().frame.tool_position
    hand = tool + np.array([0.0, -0.15, 0.0])
    fine = hand + 0.01 * np.random.default_rng(3).uniform(-1, 1, size=(12, 3))
    t = sim.t
    obs = ctrl.observe(fine, t)
    assert len(obs) == 1
    coarse = ctrl.observe_monitor(hand[None], t)  # one 5 cm cell: noise for the monitor
    assert coarse.separation_tree is None
    out = ctrl.step(sim.theta, obs, t, t, coarse)
    assert out.status is ControllerStatus.PROTECTIVE_STOP, out.status
    assert 0.0 < out.ssm.separation <= 0.16  # a sphere surface or the tool
    assert not out.ssm.terms.person_speed_known
