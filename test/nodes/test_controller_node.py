"""The controller node as a real process over Fast DDS, closed around mock_robot."""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
import numpy as np
import pytest
from ros_harness import wait_until
from sensor_msgs.msg import JointState, PointCloud2, PointField
from std_msgs.msg import Float64MultiArray, Int8
from std_srvs.srv import SetBool, Trigger
from visualization_msgs.msg import MarkerArray

from dia10_avoidance.core.config.profile import load_profile
from dia10_avoidance.core.config.robot import DIA10_JOINTS, DIA10_START
from dia10_avoidance.core.control.status import ControllerStatus as S
from dia10_avoidance.core.model.control_points import ControlPoints
from dia10_avoidance.io.messages import joint_state, ns_to_stamp, xyz_to_cloud

pytestmark = pytest.mark.ros
CMD = 'forward_velocity_controller/commands'
P0 = np.array([0.816, 0.656, 1.337])
# Start away from p0: the controller must bring the tool there.
_OFFSET = np.r_[0.1, -0.1, 0.08, 0.05, 0.1, 0.0, -0.1, 0.0, np.zeros(7)]
OFFSET_START = [float(v) for v in np.array(DIA10_START) + _OFFSET]


def tool_position(robot, msg: JointState) -> np.ndarray:
    q = robot.neutral()
    q[robot.joint_index(list(msg.name))] = msg.position
    return robot.tool_pose(q)[0]


def code_is(*codes):
    return lambda m: m.data in [int(c) for c in codes]


class CloudFeed:
    """Publishes a cloud at 30 Hz from the test node (the camera), until stopped: on
    obstacles/points and, as cloud_filter's monitor output, on obstacles/monitor."""

    def __init__(self, ros, points=None):
        self.pub = ros.publisher(PointCloud2, 'obstacles/points')
        self.monitor_pub = ros.publisher(PointCloud2, 'obstacles/monitor')
        self.points = np.zeros((0, 3)) if points is None else points
        self.node = ros.node
        self.offset_ns = 0  # added to the stamp: a capture earlier (< 0) or later
        self.timer = ros.node.create_timer(1 / 30, self._tick)

    def _tick(self):
        stamp = self.node.get_clock().now().nanoseconds + self.offset_ns
        msg = xyz_to_cloud(self.points, 'base_link', ns_to_stamp(stamp))
        self.pub.publish(msg)
        self.monitor_pub.publish(msg)

    def stop(self):
        self.timer.cancel()


KINECT_SEEN = {'unseen.enabled': True, 'unseen.camera_positions': [2.25, 0.0, 0.96],
               'unseen.camera_rpys': [-np.pi / 2, 0.0, np.pi / 2],
               'unseen.camera_intrinsics': [640.0, 480.0, 525.0, 525.0, 319.5, 239.5]}


def test_controller_and_mock_robot_reach_p0_hold_it_and_follow_a_new_goal(ros, robot):
    profile = ros.profile({'mock_robot': {'initial_positions': OFFSET_START},
                           'controller': KINECT_SEEN})
    states = ros.subscribe(JointState, 'joint_states')
    status = ros.subscribe(Int8, 'controller/status')
    markers = ros.subscribe(MarkerArray, 'controller/markers')
    diags = ros.subscribe(DiagnosticArray, '/diagnostics')
    feed = CloudFeed(ros)
    robot_proc = ros.start('mock_robot', params_file=profile)
    # The arm's start, before the controller moves it (the subscription can match late).
    start = states.wait(timeout=30.0, what='joint_states')
    assert np.linalg.norm(tool_position(robot, start) - P0) > 0.05
    ctrl_proc = ros.start('controller', params_file=profile)
    status.wait(code_is(S.NORMAL), timeout=30.0, what='status NORMAL')
    near = states.wait(lambda m: np.linalg.norm(tool_position(robot, m) - P0) < 1e-3,
                       timeout=30.0, what='the tool at p0')
    # Hold it: 250 more states (0.5 s), every one within 1 mm.
    states.clear()
    held = states.wait_count(250, timeout=20.0)
    errors = [np.linalg.norm(tool_position(robot, m) - P0) for m in held]
    assert max(errors) < 1e-3, max(errors)
    assert near is not None
    # A new goal pose at run time.
    goal = PoseStamped()
    goal.header.frame_id = 'base_link'
    target = P0 + np.array([0.0, -0.08, 0.05])
    goal.pose.position.x, goal.pose.position.y, goal.pose.position.z = target
    goal.pose.orientation.w = 1.0
    pub = ros.publisher(PoseStamped, 'goal_pose')
    ros.wait_for_subscribers(pub)
    pub.publish(goal)
    states.wait(lambda m: np.linalg.norm(tool_position(robot, m) - target) < 1e-3,
                timeout=30.0, what='the tool at the new goal')
    # Markers and diagnostics beside the data.
    m = markers.wait(lambda m: any(k.ns == 'control_spheres' for k in m.markers),
                     timeout=10.0, what='markers')
    spheres = len(ControlPoints(robot, load_profile(ros.profile({})).robot.sphere_spacing))
    assert sum(len(k.points) for k in m.markers if k.ns == 'control_spheres') == spheres
    # the seen volume the yield keeps the arm in: the Kinect's 12 frustum edges
    seen = [k for k in m.markers if k.ns == 'seen_volume']
    assert len(seen) == 1 and len(seen[0].points) == 24
    ends = np.array([[p.x, p.y, p.z] for p in seen[0].points])
    assert np.min(np.linalg.norm(ends - [2.25, 0.0, 0.96], axis=1)) > 0.79  # from 0.8 m
    d = diags.wait(lambda a: any(s.name == 'controller: control loop' for s in a.status)
                   and any(v.key == 'loop.period_p99_ms' for s in a.status for v in s.values),
                   timeout=10.0, what='controller diagnostics')
    values = {v.key: v.value for s in d.status if s.name == 'controller: control loop'
              for v in s.values}
    for key in ('loop.period_p50_ms', 'loop.period_max_ms', 'loop.overruns',
                'loop.compute_p99_ms', 'loop.period_error_ms_p99', 'loop.late_cycles'):
        assert key in values
    assert float(values['loop.cycles']) > 100  # timings themselves: dia10-bench controller
    feed.stop()
    assert ctrl_proc.alive() and robot_proc.alive()


def test_status_reports_each_stale_data_case_and_pause_and_stop(ros):
    status = ros.subscribe(Int8, 'controller/status')
    commands = ros.subscribe(Float64MultiArray, CMD)
    ctrl_proc = ros.start('controller')
    # No joint state yet: stale, zero command.
    status.wait(code_is(S.JOINT_STATE_STALE), timeout=30.0, what='JOINT_STATE_STALE')
    cmd = commands.wait(timeout=10.0, what='a command')
    assert len(cmd.data) == 8 and not any(cmd.data)
    robot_proc = ros.start('mock_robot')
    # Joint states but no obstacle data yet: counts as stale.
    status.wait(code_is(S.OBSTACLE_STALE), timeout=30.0, what='OBSTACLE_STALE at start-up')
    feed = CloudFeed(ros)
    status.wait(code_is(S.NORMAL), timeout=15.0, what='NORMAL with fresh clouds')
    feed.stop()  # the camera goes quiet: stale after 150 ms
    status.wait(code_is(S.OBSTACLE_STALE), timeout=10.0, what='OBSTACLE_STALE')
    feed = CloudFeed(ros)
    status.wait(code_is(S.NORMAL), timeout=15.0, what='NORMAL again')
    # Pause and resume, stop (latched) and resume.
    assert ros.call(SetBool, 'controller/pause', SetBool.Request(data=True)).success
    status.wait(code_is(S.PAUSED), timeout=10.0, what='PAUSED')
    assert ros.call(SetBool, 'controller/pause', SetBool.Request(data=False)).success
    status.wait(code_is(S.NORMAL), timeout=10.0, what='NORMAL after resume')
    assert ros.call(Trigger, 'controller/stop', Trigger.Request()).success
    status.wait(code_is(S.HALTED), timeout=10.0, what='HALTED')
    commands.clear()
    commands.wait(lambda m: not any(m.data), timeout=10.0, what='zero command when halted')
    ros.call(SetBool, 'controller/pause', SetBool.Request(data=False))
    status.wait(code_is(S.NORMAL), timeout=10.0, what='NORMAL after halt')
    # The arm's joint states stop: zero command within a few cycles.
    robot_proc.kill()
    status.wait(code_is(S.JOINT_STATE_STALE), timeout=10.0, what='JOINT_STATE_STALE')
    commands.clear()
    commands.wait(lambda m: not any(m.data), timeout=10.0, what='zero command')
    feed.stop()
    assert ctrl_proc.alive()


def test_bad_input_is_dropped_non_finite_state_stops_at_once_node_runs_on(ros):
    status = ros.subscribe(Int8, 'controller/status')
    commands = ros.subscribe(Float64MultiArray, CMD)
    diags = ros.subscribe(DiagnosticArray, '/diagnostics')
    profile = ros.profile({'controller': {'realtime_priority': 10, 'diagnostics_rate_hz': 5.0}})
    proc = ros.start('controller', params_file=profile)
    status.wait(timeout=30.0, what='status')
    joints = ros.publisher(JointState, 'joint_states')
    clouds = ros.publisher(PointCloud2, 'obstacles/points')
    goals = ros.publisher(PoseStamped, 'goal_pose')
    for pub in (joints, clouds, goals):
        ros.wait_for_subscribers(pub)
    stamp = ros.node.get_clock().now().to_msg()
    # Joints in another order, with one the controller does not know: picked by name.
    names = [*reversed(DIA10_JOINTS), 'gripper_joint']
    positions = np.r_[np.array(DIA10_START)[::-1], 0.5]
    state = {'msg': joint_state(names, positions, stamp)}
    feed = CloudFeed(ros)
    timer = ros.node.create_timer(0.002, lambda: joints.publish(state['msg']))
    status.wait(code_is(S.NORMAL, S.AVOIDING), timeout=30.0, what='NORMAL')
    commands.clear()
    # Picked right, the tool is at p0 and held there: no motion at all (a wrong pick would
    # put the measured tool elsewhere and the controller would drive toward p0).
    assert all(max(abs(v) for v in m.data) < 1e-3 for m in commands.wait_count(100))
    # Camera time: clouds arriving on time (30 Hz) but captured 0.5 s ago (more than
    # safety.obstacle_timeout) are stale; stamped from the future: dropped and counted.
    feed.offset_ns = -500_000_000
    status.wait(code_is(S.OBSTACLE_STALE), timeout=10.0, what='stale by the stamp')
    feed.offset_ns = 1_000_000_000
    diags.wait(lambda a: int((_controller_values(a) or {}).get('dropped.obstacle_stamp', 0))
               > 0, timeout=10.0, what='future stamps counted')
    assert 'in the future' in proc.output()
    feed.offset_ns = 0
    status.wait(code_is(S.NORMAL, S.AVOIDING), timeout=10.0, what='fresh again')
    d = diags.wait(lambda a: 'obstacles.capture_to_command_p50_ms' in
                   (_controller_values(a) or {}), timeout=10.0, what='capture-to-command')
    assert 0.0 < float(_controller_values(d)['obstacles.capture_to_command_p50_ms']) < 1e3
    # Non-finite joint states (still arriving at 500 Hz): zero command and JOINT_STATE_STALE
    # at once, for that reason.
    state['msg'] = joint_state(names, positions * np.nan, stamp)
    status.wait(code_is(S.JOINT_STATE_STALE), timeout=10.0, what='stale on NaN')
    commands.clear()
    commands.wait(lambda m: not any(m.data), timeout=10.0, what='zero command')
    diags.wait(lambda a: any(s.message == 'JOINT_STATE_STALE: joint state not finite'
                             for s in a.status), timeout=10.0, what='the reason')
    timer.cancel()
    # Malformed cloud, goal and joint_states (missing joints): dropped, counted, node alive.
    feed.stop()  # the subscription keeps only the newest cloud: no good ones meanwhile
    wrong = xyz_to_cloud(np.zeros((3, 3)), 'base_link', stamp)
    wrong.fields = [PointField(name='x', offset=0, datatype=PointField.FLOAT64, count=1)]
    other_frame = xyz_to_cloud(np.zeros((3, 3)), 'camera_link', stamp)
    goal = PoseStamped()
    goal.header.frame_id = 'base_link'
    goal.pose.orientation.w = 0.0  # zero quaternion
    partial = joint_state(DIA10_JOINTS[:4], np.zeros(4), stamp)
    for pub, msg, text in ((clouds, wrong, 'not a single float32'),
                           (clouds, other_frame, "frame 'camera_link' is not 'base_link'"),
                           (goals, goal, 'dropped a goal pose'),
                           (joints, partial, 'joint_states lacks joints')):
        wait_until(lambda pub=pub, msg=msg, text=text: pub.publish(msg) or text in proc.output(),
                   10.0, text)
    commands.clear()
    commands.wait_count(100, timeout=10.0)
    assert proc.alive()
    out = proc.output()
    assert 'SCHED_FIFO priority 10' in out  # granted or refused, it says so once
    assert out.count('SCHED_FIFO priority 10') == 1


def _controller_values(array):
    for st in array.status:
        if st.name == 'controller: control loop':
            return {kv.key: kv.value for kv in st.values}
    return None


def test_bad_or_unknown_parameter_stops_the_node_naming_it(ros):
    proc = ros.start('controller', params_file=ros.profile(
        {'controller': {'safety.stale_obstacle_action': 'ignore'}}))
    assert proc.wait(timeout=30.0) == 2
    assert "'controller.safety.stale_obstacle_action' = 'ignore'" in proc.output()
    proc = ros.start('controller', params_file=ros.profile(
        {'controller': {'limits.max_acceleration': [1.0, 2.0]}}))
    assert proc.wait(timeout=30.0) == 2
    assert 'limits.max_acceleration' in proc.output()
    proc = ros.start('controller', params_file=ros.profile({'controller': {'kpp': 1.0}}))
    assert proc.wait(timeout=30.0) == 2
    assert 'kpp' in proc.output() and 'unknown parameter' in proc.output()
    # ranges that do not fit together across the profile (core/config/ranges.py)
    proc = ros.start('controller', params_file=ros.profile(
        {'cloud_filter': {'monitor_range': 2.0},
         'controller': {'ssm': {'enabled': True, 'monitor_range': 3.0}}}))
    assert proc.wait(timeout=30.0) == 2
    assert "'controller.ssm.monitor_range' = 3.0: at most cloud_filter.monitor_range" \
        in proc.output()


def _hand(centre, n=300, radius=0.05, seed=0):
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    d *= (radius / np.linalg.norm(d, axis=1))[:, None]
    return (np.asarray(centre) + d).astype(np.float32)


# Retried once: its deadlines (a 100 ms robot timeout, start-up waits, a stream's
# rate) can be missed when the 2-core machine stalls a process; the failures seen
# passed when run again.
@pytest.mark.flaky(reruns=1)
def test_speed_and_separation_monitoring_states_over_dds(ros):
    """With controller.ssm on (the standard's stop: evade_in_stop false): nobody near ->
    NORMAL; a hand 0.15 m from the tool -> PROTECTIVE_STOP with a zero command and the
    monitor's diagnostics; the hand withdraws to
    ~0.5 m and holds still -> the arm resumes (SPEED_REDUCED while ramping / slowed);
    the hand leaves -> NORMAL."""
    profile = ros.profile({'controller': {'ssm': {'enabled': True, 'evade_in_stop': False},
                                          'escape': {'enabled': True},
                                          'diagnostics_rate_hz': 5.0}})
    status = ros.subscribe(Int8, 'controller/status')
    commands = ros.subscribe(Float64MultiArray, CMD)
    diags = ros.subscribe(DiagnosticArray, 'diagnostics')
    ros.start('mock_robot', params_file=profile)
    ctrl_proc = ros.start('controller', params_file=profile)
    feed = CloudFeed(ros)
    status.wait(code_is(S.NORMAL), timeout=30.0, what='NORMAL, nobody near')
    feed.points = _hand(P0 + np.array([0.15, 0.0, 0.0]))
    status.wait(code_is(S.PROTECTIVE_STOP), timeout=10.0, what='PROTECTIVE_STOP')
    commands.clear()
    commands.wait(lambda m: not any(m.data), timeout=10.0, what='zero command when stopped')

    def ssm_values(a):
        for s in a.status:
            if s.name == 'controller: speed and separation monitoring':
                return {v.key: v.value for v in s.values}
        return None

    d = diags.wait(lambda a: (ssm_values(a) or {}).get('state') == 'PROTECTIVE_STOP',
                   timeout=10.0, what='the monitor diagnostics in a stop')
    values = ssm_values(d)
    assert float(values['separation_m']) <= float(values['protective_distance_m'])
    assert int(values['protective_stops']) >= 1
    feed.points = _hand(P0 + np.array([0.7, 0.0, 0.0]))
    status.clear()
    status.wait(code_is(S.SPEED_REDUCED, S.NORMAL, S.AVOIDING), timeout=15.0,
                what='resuming after the stop')
    feed.points = np.zeros((0, 3), dtype=np.float32)
    status.wait(code_is(S.NORMAL), timeout=15.0, what='NORMAL once the hand has left')
    feed.stop()
    assert ctrl_proc.alive()
