"""The Fast DDS profiles: shipped, valid, one per kind of node, and set only when nothing
else was chosen (nodes/_fastdds.py)."""

from __future__ import annotations

import contextlib
from pathlib import Path
import xml.etree.ElementTree as ET

import pytest

from dia10_avoidance.core.config.resources import resolve
from dia10_avoidance.nodes._fastdds import (
    LARGE_DATA_NODES,
    LOCAL_PROFILE,
    LOCAL_SMALL_PROFILE,
    PROFILE,
    SMALL_PROFILE,
    large_data_env,
)

NS = {'p': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}


def test_the_profile_gives_a_shared_memory_segment_for_a_640x480_cloud_history():
    root = ET.parse(resolve(PROFILE)).getroot()
    shm = [t for t in root.iterfind('p:transport_descriptors/p:transport_descriptor', NS)
           if t.findtext('p:type', namespaces=NS) == 'SHM']
    assert len(shm) == 1
    segment = int(shm[0].findtext('p:segment_size', namespaces=NS))
    assert segment >= 5 * 640 * 480 * 12  # keep-last 5 raw clouds of every pixel
    participant = root.find('p:participant', NS)
    assert participant.get('is_default_profile') == 'true'
    used = [e.text for e in participant.iterfind('p:rtps/p:userTransports/p:transport_id', NS)]
    assert shm[0].findtext('p:transport_id', namespaces=NS) in used
    assert participant.findtext('p:rtps/p:useBuiltinTransports', namespaces=NS) == 'false'


def test_the_package_profile_is_set_when_nothing_else_is_chosen():
    env = {}
    path = large_data_env(env)
    assert path == env['FASTRTPS_DEFAULT_PROFILES_FILE'] == str(resolve(PROFILE))


def _transports(uri: str) -> list[str]:
    root = ET.parse(resolve(uri)).getroot()
    kinds = {t.findtext('p:transport_id', namespaces=NS): t.findtext('p:type', namespaces=NS)
             for t in root.iterfind('p:transport_descriptors/p:transport_descriptor', NS)}
    participant = root.find('p:participant', NS)
    assert participant.get('is_default_profile') == 'true'
    assert participant.findtext('p:rtps/p:useBuiltinTransports', namespaces=NS) == 'false'
    return [kinds[e.text] for e in
            participant.iterfind('p:rtps/p:userTransports/p:transport_id', NS)]


def test_only_the_nodes_of_large_messages_use_shared_memory():
    assert _transports(SMALL_PROFILE) == ['UDPv4']
    assert _transports(PROFILE) == ['SHM', 'UDPv4']
    for node in ('controller', 'hsc_bridge', 'mock_robot', 'mock_nx100'):
        env = {}
        assert large_data_env(env, node) == str(resolve(SMALL_PROFILE))
    for node in [*sorted(LARGE_DATA_NODES), None]:  # None: a tool
        env = {}
        assert large_data_env(env, node) == str(resolve(PROFILE))


def test_a_parents_package_profile_is_replaced_by_the_nodes_own():
    # dia10-bringup or the test harness set the large-data profile for their own process;
    # the controller they start gets its own, a user's file would be kept (below).
    env = {'FASTRTPS_DEFAULT_PROFILES_FILE': str(resolve(PROFILE))}
    assert large_data_env(env, 'controller') == str(resolve(SMALL_PROFILE))
    assert env['FASTRTPS_DEFAULT_PROFILES_FILE'] == str(resolve(SMALL_PROFILE))


def test_shared_memory_everywhere_on_request():
    env = {'DIA10_FASTDDS_PROFILE': 'shm'}
    assert large_data_env(env, 'controller') == str(resolve(PROFILE))


def test_a_users_choice_is_left_alone():
    for name in ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE'):
        env = {name: '/etc/my_profile.xml'}
        assert large_data_env(env) == '/etc/my_profile.xml'
        assert large_data_env(env, 'controller') == '/etc/my_profile.xml'
        assert env == {name: '/etc/my_profile.xml'}
    for env in ({'DIA10_FASTDDS_PROFILE': 'none'}, {'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'}):
        before = dict(env)
        assert large_data_env(env) is None
        assert env == before


def test_another_profile_file_can_be_selected(tmp_path):
    other = tmp_path / 'other.xml'
    other.write_text('<profiles/>')
    env = {'DIA10_FASTDDS_PROFILE': str(other)}
    assert large_data_env(env) == str(other) == env['FASTRTPS_DEFAULT_PROFILES_FILE']


def test_large_buffers_are_kept_by_glibc():
    import sys

    from dia10_avoidance.nodes._fastdds import keep_large_buffers

    assert keep_large_buffers() is sys.platform.startswith('linux')


def test_a_node_run_as_a_module_is_known_by_its_executable(monkeypatch):
    # ``python -m dia10_avoidance.nodes.cloud_filter`` (dia10-bringup, the tests, the benches)
    # runs the module as __main__: it must still get the large-data profile.
    import importlib.machinery
    import sys
    import types

    from dia10_avoidance.nodes._runner import executable
    from dia10_avoidance.nodes.cloud_filter import CloudFilter

    assert executable(CloudFilter) == 'cloud_filter'
    main = types.ModuleType('__main__')
    main.__spec__ = importlib.machinery.ModuleSpec('dia10_avoidance.nodes.cloud_filter', None)
    monkeypatch.setitem(sys.modules, '__main__', main)
    run_as_main = type('CloudFilter', (), {'__module__': '__main__'})
    assert executable(run_as_main) == 'cloud_filter'
    assert large_data_env({}, executable(run_as_main)) == str(resolve(PROFILE))


def _descriptors(uri: str) -> dict[str, ET.Element]:
    root = ET.parse(resolve(uri)).getroot()
    return {t.findtext('p:transport_id', namespaces=NS): t
            for t in root.iterfind('p:transport_descriptors/p:transport_descriptor', NS)}


def _builtin_addresses(uri: str, what: str) -> list[str]:
    participant = ET.parse(resolve(uri)).getroot().find('p:participant', NS)
    return [a.text for a in participant.iterfind(
        f'p:rtps/p:builtin/p:{what}/p:locator/p:udpv4/p:address', NS)]


def test_the_localhost_twins_have_their_profiles_transports_and_hold_discovery_here():
    for base, twin in ((PROFILE, LOCAL_PROFILE), (SMALL_PROFILE, LOCAL_SMALL_PROFILE)):
        assert _transports(twin) == _transports(base)
        shm = [t for t in _descriptors(twin).values()
               if t.findtext('p:type', namespaces=NS) == 'SHM']
        base_shm = [t for t in _descriptors(base).values()
                    if t.findtext('p:type', namespaces=NS) == 'SHM']
        assert [t.findtext('p:segment_size', namespaces=NS) for t in shm] == \
            [t.findtext('p:segment_size', namespaces=NS) for t in base_shm]
        udp = [t for t in _descriptors(twin).values()
               if t.findtext('p:type', namespaces=NS) == 'UDPv4']
        assert len(udp) == 1
        assert int(udp[0].findtext('p:maxInitialPeersRange', namespaces=NS)) >= 32
        assert [a.text for a in udp[0].iterfind('p:interfaceWhiteList/p:address', NS)] == \
            ['127.0.0.1']
        # unicast discovery on loopback (so no multicast locator is made), loopback peers
        assert _builtin_addresses(twin, 'metatrafficUnicastLocatorList') == ['127.0.0.1']
        assert _builtin_addresses(twin, 'initialPeersList') == ['127.0.0.1']
        assert _builtin_addresses(twin, 'metatrafficMulticastLocatorList') == []


def test_localhost_discovery_gets_the_twin_and_rmw_is_told_to_leave_it_alone():
    # rmw_fastrtps_cpp adds shared memory and a second UDP transport to any profile under
    # LOCALHOST; under SYSTEM_DEFAULT it adds nothing.
    env = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    assert large_data_env(env, 'controller') == str(resolve(LOCAL_SMALL_PROFILE))
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SYSTEM_DEFAULT'
    # a child started with this environment (the harness, dia10-bringup) gets its own twin
    child = dict(env)
    assert large_data_env(child, 'cloud_filter') == str(resolve(LOCAL_PROFILE))
    assert large_data_env(dict(child), 'hsc_bridge') == str(resolve(LOCAL_SMALL_PROFILE))
    shm = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'DIA10_FASTDDS_PROFILE': 'shm'}
    assert large_data_env(shm, 'controller') == str(resolve(LOCAL_PROFILE))
    old = {'ROS_LOCALHOST_ONLY': '1'}
    assert large_data_env(old, 'mock_robot') == str(resolve(LOCAL_SMALL_PROFILE))
    assert 'ROS_LOCALHOST_ONLY' not in old
    assert old['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SYSTEM_DEFAULT'


def test_other_ranges_and_a_users_file_keep_the_range_they_have(tmp_path):
    for asked in ('SUBNET', 'SYSTEM_DEFAULT', 'OFF'):
        env = {'ROS_AUTOMATIC_DISCOVERY_RANGE': asked}
        assert large_data_env(env, 'controller') == str(resolve(SMALL_PROFILE))
        assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == asked
    peers = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_STATIC_PEERS': '10.0.0.2'}
    assert large_data_env(peers, 'controller') == str(resolve(SMALL_PROFILE))
    assert peers['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    other = tmp_path / 'other.xml'
    other.write_text('<profiles/>')
    for env in ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
                 'FASTRTPS_DEFAULT_PROFILES_FILE': str(other)},
                {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
                 'DIA10_FASTDDS_PROFILE': str(other)}):
        assert large_data_env(env, 'controller') == str(other)
        assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'


def _process_tree(pid: int) -> list[int]:
    pids, todo = [], [pid]
    while todo:
        p = todo.pop()
        pids.append(p)
        for task in Path(f'/proc/{p}/task').glob('*'):
            with contextlib.suppress(OSError):
                todo += [int(c) for c in (task / 'children').read_text().split()]
    return pids


def _open_files(pid: int) -> tuple[list[str], set[int]]:
    """The /dev/shm files a process tree holds open, and the inodes of its sockets."""
    shm, sockets = [], set()
    for p in _process_tree(pid):
        for fd in Path(f'/proc/{p}/fd').glob('*'):
            try:
                target = str(fd.readlink())
            except OSError:
                continue
            if target.startswith('/dev/shm/'):
                shm.append(target)
            elif target.startswith('socket:['):
                sockets.add(int(target[8:-1]))
    return shm, sockets


def _udp_addresses(inodes: set[int]) -> list[str]:
    """The local IPv4 addresses of the UDP sockets with these inodes (/proc/net/udp)."""
    found = []
    for line in Path('/proc/net/udp').read_text().splitlines()[1:]:
        fields = line.split()
        if int(fields[9]) in inodes:
            hex_ip = fields[1].split(':')[0]
            found.append('.'.join(str(int(hex_ip[i:i + 2], 16)) for i in (6, 4, 2, 0)))
    return found


@pytest.mark.ros
def test_under_localhost_a_500hz_node_opens_no_shared_memory_and_listens_on_loopback(ros):
    from sensor_msgs.msg import JointState

    states = ros.subscribe(JointState, 'joint_states')
    robot = ros.start('mock_robot')
    camera = ros.start('sim_camera')
    states.wait(timeout=60.0)  # it runs and is heard by this process's participant
    shm, sockets = _open_files(robot.proc.pid)
    assert shm == [], shm
    addresses = _udp_addresses(sockets)
    assert addresses and set(addresses) == {'127.0.0.1'}, addresses
    # the perception node keeps its shared memory (its data segment and its ports)
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import Image

    images = ros.subscribe(Image, 'camera/depth/image_raw', qos_profile_sensor_data)
    images.wait(timeout=60.0)
    shm, sockets = _open_files(camera.proc.pid)
    assert any('fastrtps_port' in f for f in shm), shm
    assert set(_udp_addresses(sockets)) == {'127.0.0.1'}
    assert 'fastdds_small_data_localhost.xml' in robot.output()
    assert 'fastdds_large_data_localhost.xml' in camera.output()


def test_udp_everywhere_on_request_and_its_buffers_are_checked_against_the_kernel(tmp_path):
    from dia10_avoidance.nodes._fastdds import udp_buffer_shortfall

    for localhost, expected in ((False, SMALL_PROFILE), (True, LOCAL_SMALL_PROFILE)):
        env = {'DIA10_FASTDDS_PROFILE': 'udp'}
        if localhost:
            env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        path = large_data_env(env, 'cloud_filter')
        assert path == str(resolve(expected))
        assert _transports(expected) == ['UDPv4']
        small = {'rmem_max': 212992, 'wmem_max': 212992}  # a stock kernel's limits
        warning = udp_buffer_shortfall(path, 'cloud_filter', small)
        assert warning and 'net.core.rmem_max 212992' in warning
        assert 'net.core.wmem_max 212992' in warning and 'sysctl' in warning
        big = {'rmem_max': 4 << 20, 'wmem_max': 4 << 20}
        assert udp_buffer_shortfall(path, 'cloud_filter', big) is None
        assert udp_buffer_shortfall(path, 'controller', small) is None  # small messages
    for shm in (PROFILE, LOCAL_PROFILE):  # shared memory carries the large messages
        assert udp_buffer_shortfall(str(resolve(shm)), 'cloud_filter', {'rmem_max': 1}) is None
    bare = tmp_path / 'udp.xml'  # UDP only, no sizes: the kernel's defaults
    bare.write_text(resolve(SMALL_PROFILE).read_text().replace(
        '<sendBufferSize>4194304</sendBufferSize>', '').replace(
        '<receiveBufferSize>4194304</receiveBufferSize>', ''))
    warning = udp_buffer_shortfall(str(bare), 'depth_ingest', {'rmem_max': 4 << 20})
    assert warning and 'receiveBufferSize not set' in warning
