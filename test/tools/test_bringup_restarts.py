"""dia10-bringup --restarts: a node that dies is started again, up to the limit; the clean-up
of what dead processes leave in /dev/shm."""

from __future__ import annotations

import fcntl
import json
import os
from pathlib import Path
import re
import signal

import pytest
from ros_harness import NodeProcess, wait_until
from sensor_msgs.msg import JointState
import yaml

from dia10_avoidance.nodes._fastdds import remove_stale_shm, stale_shm_files

MODULE = 'dia10_avoidance.tools.bringup'


def _pids(text: str, node: str) -> list[int]:
    return [int(p) for p in re.findall(rf'started {node}(?: again)? \(pid (\d+)\)', text)]


@pytest.mark.ros
def test_a_killed_node_is_started_again_until_the_limit_then_everything_stops(ros, tmp_path):
    profile = tmp_path / 'profile.yaml'
    profile.write_text(yaml.safe_dump({'bringup': {'ros__parameters': {
        'nodes': ['mock_robot'], 'restarts': 1}}}))
    states = ros.subscribe(JointState, 'joint_states')
    proc = NodeProcess(MODULE, [str(profile)], ros.env, tmp_path / 'bringup.log')
    try:
        states.wait(timeout=60.0, what='joint_states')
        first = _pids(proc.output(), 'mock_robot')[-1]
        os.kill(first, signal.SIGKILL)
        wait_until(lambda: len(_pids(proc.output(), 'mock_robot')) == 2, 30.0, 'a restart')
        text = proc.output()
        assert 'mock_robot died (killed by SIGKILL); restarting it (1 of 1)' in text
        states.clear()
        states.wait(timeout=60.0, what='joint_states from the restarted node')
        assert proc.alive()
        os.kill(_pids(proc.output(), 'mock_robot')[-1], signal.SIGKILL)  # no restart left
        assert proc.wait(timeout=60.0) == 1
    finally:
        proc.stop()
    text = proc.output()
    assert 'mock_robot died (killed by SIGKILL); no restart left (1 of 1 used)' in text
    summary = json.loads(text.strip().splitlines()[-1])
    assert summary['restarts'] == {'mock_robot': 1} and not summary['ok']
    assert summary['stopped_by'] == 'mock_robot exited with code -9'


def test_only_files_whose_lock_nobody_holds_are_stale(tmp_path: Path):
    for name in ('fastrtps_0123456789abcdef', 'fastrtps_0123456789abcdef_el',
                 'fastrtps_fedcba9876543210', 'fastrtps_fedcba9876543210_el',
                 'fastrtps_port7411', 'fastrtps_port7411_el', 'sem.fastrtps_port7411_mutex',
                 'fastrtps_port7413', 'fastrtps_port7413_sl', 'sem.fastrtps_port7413_mutex',
                 'other_file'):
        (tmp_path / name).write_bytes(b'')
    live = [os.open(tmp_path / 'fastrtps_fedcba9876543210_el', os.O_RDONLY),
            os.open(tmp_path / 'fastrtps_port7413_sl', os.O_RDONLY)]
    fcntl.flock(live[0], fcntl.LOCK_EX)  # a live segment owner
    fcntl.flock(live[1], fcntl.LOCK_SH)  # a live listener on a shared port
    try:
        dead_segment = {tmp_path / 'fastrtps_0123456789abcdef',
                        tmp_path / 'fastrtps_0123456789abcdef_el'}
        dead_port = {tmp_path / 'fastrtps_port7411', tmp_path / 'fastrtps_port7411_el',
                     tmp_path / 'sem.fastrtps_port7411_mutex'}
        assert set(stale_shm_files(tmp_path)) == dead_segment | dead_port
        assert set(remove_stale_shm(tmp_path)) == dead_segment  # ports stay while running
        assert set(stale_shm_files(tmp_path)) == dead_port
        assert set(remove_stale_shm(tmp_path, ports=True)) == dead_port
        left = {p.name for p in tmp_path.iterdir()}
        assert left == {'fastrtps_fedcba9876543210', 'fastrtps_fedcba9876543210_el',
                        'fastrtps_port7413', 'fastrtps_port7413_sl',
                        'sem.fastrtps_port7413_mutex', 'other_file'}
    finally:
        for fd in live:
            os.close(fd)
    assert {p.name for p in stale_shm_files(tmp_path)} == {  # the holders are gone now
        'fastrtps_fedcba9876543210', 'fastrtps_fedcba9876543210_el', 'fastrtps_port7413',
        'fastrtps_port7413_sl', 'sem.fastrtps_port7413_mutex'}


@pytest.mark.ros
def test_a_reader_deaf_twice_to_a_topic_gets_its_writer_restarted_too(ros, tmp_path):
    """sim_camera without a robot publishes no image, so a restarted depth_ingest is matched
    to it and hears nothing: a deaf restart. Twice in a row to the same topic, and bringup
    restarts the writer as well, naming it from the reader's report."""
    profile = tmp_path / 'profile.yaml'
    profile.write_text(yaml.safe_dump({
        'bringup': {'ros__parameters': {'nodes': ['sim_camera', 'depth_ingest'],
                                        'restarts': 4}},
        '/**': {'ros__parameters': {'inputs': {'silent_timeout': 0.5,
                                               'exit_when_deaf': 1.0}}}}))
    proc = NodeProcess(MODULE, [str(profile)], ros.env, tmp_path / 'bringup.log')
    try:
        wait_until(lambda: _pids(proc.output(), 'depth_ingest'), 60.0, 'depth_ingest')
        camera = _pids(proc.output(), 'sim_camera')[-1]
        os.kill(_pids(proc.output(), 'depth_ingest')[-1], signal.SIGKILL)
        wait_until(lambda: 'restarting sim_camera too' in proc.output(), 120.0,
                   'the writer restarted')
        wait_until(lambda: len(_pids(proc.output(), 'sim_camera')) == 2, 30.0,
                   'sim_camera started again')
        assert _pids(proc.output(), 'sim_camera')[-1] != camera
        assert proc.alive()
    finally:
        proc.stop()
    text = proc.output()
    assert text.count('it came up deaf to an input after its restart') >= 2
    assert re.search(r'restarting sim_camera too \(\d of 4\): depth_ingest came up deaf to '
                     r'its /\S+ twice in a row', text), text[-3000:]
    assert '(/sim_camera)' in text  # the reader named its writer in its log
    summary = json.loads(text.strip().splitlines()[-1])
    assert summary['writer_restarts'] == {'sim_camera': 1}
    assert summary['deaf_exits']['depth_ingest'] >= 2
