"""Silent inputs (nodes/_liveness.py): the verdict, then a real node that reports one."""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import numpy as np
import pytest
from sensor_msgs.msg import JointState, PointCloud2

from dia10_avoidance.io.messages import xyz_to_cloud
from dia10_avoidance.nodes._liveness import (
    EXIT_DEAF,
    RESTARTED,
    InputCount,
    deaf_since_start,
    judge,
)


def test_a_stream_with_a_publisher_and_nothing_for_the_timeout_is_silent():
    count = InputCount('/points')
    assert not judge(count, 0, 0.0, 2.0).silent  # nobody publishes: not deaf
    assert not judge(count, 1, 10.0, 2.0).silent  # a publisher appears at 10 s
    assert not judge(count, 1, 11.9, 2.0).silent
    state = judge(count, 1, 12.1, 2.0)
    assert state.silent and state.age is None and state.publishers == 1
    count.received, count.last = 1, 12.5  # a message: no longer silent
    assert not judge(count, 1, 14.4, 2.0).silent
    assert judge(count, 1, 14.6, 2.0).silent  # and silent again 2 s after it
    assert not judge(count, 0, 15.0, 2.0).silent  # publisher gone: the count starts again
    assert not judge(count, 1, 16.0, 2.0).silent
    assert judge(count, 1, 18.1, 2.0).silent


def test_an_event_input_is_never_silent():
    count = InputCount('/goal', event=True)
    judge(count, 1, 0.0, 2.0)
    assert not judge(count, 1, 100.0, 2.0).silent


def test_a_taken_input_is_silent_only_when_a_late_take_found_nothing():
    count = InputCount('/joint_states', taken=True)
    judge(count, 1, 0.0, 2.0)
    assert not judge(count, 1, 5.0, 2.0).silent  # the node's thread did not try: starved
    count.last_empty = 1.0  # a take found nothing, but within the timeout
    assert not judge(count, 1, 5.0, 2.0).silent
    count.last_empty = 2.5  # nothing 2.5 s after the publisher appeared: deaf
    assert judge(count, 1, 5.0, 2.0).silent


def test_deaf_since_start_needs_a_publisher_for_the_whole_wait_and_no_message_at_all():
    count = InputCount('/points')
    judge(count, 1, 10.0, 2.0)  # a publisher first seen at 10 s
    assert not deaf_since_start(count, 1, 14.9, 5.0)
    assert deaf_since_start(count, 1, 15.1, 5.0)
    assert not deaf_since_start(count, 1, 15.1, 0.0)  # 0: never
    assert not deaf_since_start(count, 0, 15.1, 5.0)  # nobody publishes now
    count.received = 1  # one message since the start: heard, whatever came after
    assert not deaf_since_start(count, 1, 100.0, 5.0)
    event = InputCount('/goal', event=True)
    judge(event, 1, 0.0, 2.0)
    assert not deaf_since_start(event, 1, 100.0, 5.0)


def _inputs(msg: DiagnosticArray, node: str) -> DiagnosticStatus | None:
    return next((s for s in msg.status if s.name == f'{node}: inputs'), None)


@pytest.mark.ros
def test_cloud_filter_reports_a_matched_cloud_publisher_that_delivers_nothing(ros):
    diags = ros.subscribe(DiagnosticArray, '/diagnostics', 50)
    proc = ros.start('cloud_filter', '-p', 'inputs.silent_timeout:=1.0')
    from rclpy.qos import qos_profile_sensor_data

    clouds = ros.publisher(PointCloud2, 'obstacles/cloud_raw', qos_profile_sensor_data)
    joints = ros.publisher(JointState, 'joint_states', 10)
    ros.wait_for_subscribers(clouds, timeout=60.0)

    def silent_cloud(msg):
        status = _inputs(msg, 'cloud_filter')
        return status is not None and status.level == DiagnosticStatus.ERROR and \
            '/obstacles/cloud_raw' in status.message

    got = diags.wait(silent_cloud, timeout=30.0, what='a silent cloud input reported')
    values = {kv.key: kv.value for kv in _inputs(got, 'cloud_filter').values}
    assert values['/obstacles/cloud_raw publishers'] == '1'
    assert values['/obstacles/cloud_raw received'] == '0'
    # The cloud arrives: the input is no longer silent (joint states keep coming too).
    cloud = xyz_to_cloud(np.array([[3.0, 3.0, 1.0]], np.float32), 'base_link',
                         ros.node.get_clock().now().to_msg())

    def arriving(msg):
        joints.publish(JointState(name=[], position=[]))
        clouds.publish(cloud)
        status = _inputs(msg, 'cloud_filter')
        return status is not None and '/obstacles/cloud_raw' not in status.message and \
            int({kv.key: kv.value for kv in status.values}[
                '/obstacles/cloud_raw received']) > 0

    diags.wait(arriving, timeout=30.0, what='the cloud input arriving again')
    assert proc.alive()
    assert 'input /obstacles/cloud_raw is silent' in proc.output()


@pytest.mark.ros
def test_a_restarted_node_that_comes_up_deaf_exits_to_be_started_again(ros):
    # A cloud publisher matched but silent, as a participant that came up deaf sees it. A
    # first start only reports it; a restart (DIA10_RESTARTED, set by dia10-bringup) ends.
    from rclpy.qos import qos_profile_sensor_data

    clouds = ros.publisher(PointCloud2, 'obstacles/cloud_raw', qos_profile_sensor_data)
    proc = ros.start('cloud_filter', '-p', 'inputs.silent_timeout:=0.5',
                     '-p', 'inputs.exit_when_deaf:=1.0', extra_env={RESTARTED: '1'})
    ros.wait_for_subscribers(clouds, timeout=60.0)
    code = proc.wait(timeout=30.0)
    assert code == EXIT_DEAF, proc.output()[-2000:]
    assert 'came up deaf' in proc.output()
    # run as ``python -m``, it still took the shared-memory profile of the perception nodes
    assert 'Fast DDS profile: ' in proc.output()
    assert 'fastdds_large_data' in proc.output().split('Fast DDS profile: ')[1][:300]


def test_a_profile_checks_the_inputs_parameters(tmp_path):
    from dia10_avoidance.core.config.profile import profile_from_params
    from dia10_avoidance.core.config.schema import ConfigError

    ok = {'controller': {'inputs.silent_timeout': 0.5}, '**': {'inputs.period': 2.0}}
    profile_from_params(ok, check_urdf=False)
    with pytest.raises(ConfigError, match='silent_timeout'):
        profile_from_params({'cloud_filter': {'inputs.silent_timeout': 0.0}}, check_urdf=False)
    with pytest.raises(ConfigError, match=r'inputs\.nothing'):
        profile_from_params({'cloud_filter': {'inputs.nothing': 1.0}}, check_urdf=False)
