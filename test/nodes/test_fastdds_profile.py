"""The Fast DDS profiles: shipped, valid, one per kind of node, and set only when nothing
else was chosen (nodes/_fastdds.py)."""

from __future__ import annotations

import xml.etree.ElementTree as ET

from dia10_avoidance.core.config.resources import resolve
from dia10_avoidance.nodes._fastdds import LARGE_DATA_NODES, PROFILE, SMALL_PROFILE, large_data_env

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
