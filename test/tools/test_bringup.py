"""dia10-bringup: the bringup section, the command line, and real node processes it starts,
watches and stops."""

from __future__ import annotations

import json
import os
from pathlib import Path
import re
import signal
import subprocess
import sys

import pytest
from ros_harness import ROOT, NodeProcess, wait_until
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from dia10_avoidance.core.config.bringup import BringupConfig
from dia10_avoidance.core.config.profile import load_profile
from dia10_avoidance.core.config.schema import ConfigError, build
from dia10_avoidance.io import bags as _bagio

MODULE = 'dia10_avoidance.tools.bringup'
NS = 1_000_000_000


def config(**values) -> BringupConfig:
    return build(BringupConfig, values, 'bringup')


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', MODULE, *map(str, args)], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)


# the section ------------------------------------------------------------------------------

def test_launches_carry_namespace_remaps_and_instance_names():
    cfg = config(nodes=['mock_robot', 'cam2=bag_player'], namespace='cell',
                 remaps=['joint_states:=/robot/joint_states', 'cam2:__ns:=side',
                         'mock_robot:forward_velocity_controller/commands:=cmd'])
    robot, cam = cfg.launches()
    assert (robot.name, robot.executable) == ('mock_robot', 'mock_robot')
    assert robot.ros_args == ('-r', '__ns:=/cell', '-r', 'joint_states:=/robot/joint_states',
                              '-r', 'forward_velocity_controller/commands:=cmd')
    assert (cam.name, cam.executable) == ('cam2', 'bag_player')
    assert cam.ros_args == ('-r', '__node:=cam2', '-r', '__ns:=/cell', '-r',
                            'joint_states:=/robot/joint_states', '-r', '__ns:=/side')
    assert config().launches()[0].ros_args == ()


@pytest.mark.parametrize('values, fragment', [
    ({'nodes': []}, 'at least 1 elements'),
    ({'nodes': ['mock_robot', 'mock_robot']}, 'must not repeat'),
    ({'nodes': ['mock-robot']}, "'mock-robot' is not"),
    ({'nodes': ['a=']}, "'a=' is not"),
    ({'remaps': ['joint_states']}, "'joint_states' is not"),
    ({'remaps': ['controller:a:=b']}, "rule for 'controller'"),
    ({'remaps': ['__ns:=/a b']}, 'is not a ROS namespace'),
    ({'namespace': '//x'}, 'ROS namespace'),
    ({'shutdown_timeout': 0.1}, '[0.5, 120] s'),
])
def test_bad_sections_are_refused_naming_the_parameter(values, fragment):
    with pytest.raises(ConfigError) as info:
        config(**values)
    assert str(info.value).startswith("parameter 'bringup.")
    assert fragment in str(info.value)


# the command line ---------------------------------------------------------------------------

def write_profile(tmp_path: Path, sections: dict, name: str = 'profile') -> Path:
    import yaml

    doc = yaml.safe_load((ROOT / 'config' / 'dia10.yaml').read_text())
    doc.pop('bringup', None)
    for node, values in sections.items():
        doc[node] = {'ros__parameters': values}
    path = tmp_path / f'{name}.yaml'
    path.write_text(yaml.safe_dump(doc))
    return path


def test_help_and_list():
    result = run_cli('--help')
    assert result.returncode == 0 and 'dia10-bringup PROFILE' in result.stdout
    result = run_cli('--list')
    assert result.returncode == 0
    shipped = load_profile(ROOT / 'config' / 'dia10.yaml')['bringup']
    nodes = ', '.join(n if n == e else f'{n}={e}' for n, e in shipped.entries())
    assert re.search(rf'^\s+dia10\s+{re.escape(nodes)}$', result.stdout, re.MULTILINE), (
        result.stdout)
    assert 'installed nodes:' in result.stdout and 'bag_player' in result.stdout
    result = run_cli('dia10', '--list')
    assert result.returncode == 0
    assert (f'mock_robot: {sys.executable} -m dia10_avoidance.nodes.mock_robot --ros-args '
            f'--params-file {ROOT / "config" / "dia10.yaml"}') in result.stdout


def test_profiles_that_cannot_start_stop_before_anything_runs(tmp_path):
    cases = [
        ({'bringup': {'nodes': ['mock_robot', 'no_such_node']}},
         'not installed: no_such_node'),
        ({'bringup': {'nodes': ['mock_robot'], 'shutdown_timeout': 0.1}},
         "'bringup.shutdown_timeout' = 0.1"),
        ({'mock_robot': {'rate_hz': 1.0}}, "'mock_robot.rate_hz' = 1.0"),
        ({}, 'a bringup section'),
        ({'bringup': {'nodes': ['mock_robot']},
          'cloud_filter': {'occlusion_depth': 0.4, 'viewpoints': [2.0, 0.0, 0.96]}},
         "'cloud_filter.viewpoints' = [2.0, 0.0, 0.96]: depth_ingest.camera_position"),
        ({'bringup': {'nodes': ['cloud_filter', 'controller']},
          'cloud_filter': {'monitor_range': 2.0},
          'controller': {'ssm': {'enabled': True, 'monitor_range': 3.0}}},
         "'controller.ssm.monitor_range' = 3.0: at most cloud_filter.monitor_range"),
    ]
    for k, (sections, fragment) in enumerate(cases):
        result = run_cli(write_profile(tmp_path, sections, f'p{k}'))
        assert result.returncode == 2, result
        assert fragment in result.stderr, result.stderr
        assert 'started' not in result.stdout
    result = run_cli('no_such_profile')
    assert result.returncode == 2 and 'no_such_profile' in result.stderr


# real processes --------------------------------------------------------------------------

pytest_ros = pytest.mark.ros


def start_bringup(ros, profile: Path) -> NodeProcess:
    proc = NodeProcess(MODULE, [str(profile)], ros.env,
                       ros.tmp_path / f'bringup_{len(ros.processes)}.log')
    ros.processes.append(proc)
    return proc


def notes_bag(path: Path, count: int, spacing: float) -> Path:
    types = _bagio.typestore().types
    _bagio.write_bag(path, (('/notes', 'std_msgs/msg/String', 10 * NS + round(k * spacing * NS),
                             types['std_msgs/msg/String'](data=f'note {k}'))
                            for k in range(count)))
    return path


def stopped(proc: NodeProcess, sig: int) -> tuple[int, dict, str]:
    code = proc.stop(sig, timeout=60.0)
    text = proc.log_path.read_text()
    return code, json.loads(text.strip().splitlines()[-1]), text


def started_pids(text: str) -> dict[str, int]:
    return {m.group(1): int(m.group(2))
            for m in re.finditer(r'^\[bringup\] started (\w+) \(pid (\d+)\)', text,
                                 re.MULTILINE)}


def gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


@pytest_ros
def test_starts_the_nodes_prefixes_their_logs_and_stops_them_on_ctrl_c(ros, tmp_path):
    bag = notes_bag(tmp_path / 'notes', 5, 0.1)
    profile = write_profile(tmp_path, {
        'bringup': {'nodes': ['mock_robot', 'bag_player'], 'remaps': ['mock_robot:__ns:=/sim']},
        'bag_player': {'bag': str(bag), 'loop': True}})
    states = ros.subscribe(JointState, '/sim/joint_states')
    notes = ros.subscribe(String, 'notes')
    proc = start_bringup(ros, profile)
    states.wait(timeout=60.0, what='joint_states of mock_robot in /sim')
    notes.wait(timeout=30.0, what='notes of bag_player')
    # Each node's start-up line, prefixed with its name, reaches bringup's output (a loaded
    # machine can deliver a node's first messages before that line has been copied).
    simulating = re.compile(r'^\[mock_robot\] +\[INFO\] .*\[sim\.mock_robot\]: simulating',
                            re.MULTILINE)
    replaying = re.compile(r'^\[bag_player\] +\[INFO\] .*replaying 1 topic', re.MULTILINE)
    wait_until(lambda: simulating.search(proc.output()) and replaying.search(proc.output()),
               30.0, 'the start-up lines of mock_robot and bag_player in the output')
    code, summary, text = stopped(proc, signal.SIGINT)
    assert code == 0, text
    assert summary['ok'] and summary['stopped_by'] == 'SIGINT'
    assert summary['exit_codes'] == {'mock_robot': 0, 'bag_player': 0}
    assert simulating.search(text) and replaying.search(text), text
    pids = started_pids(text)
    assert set(pids) == {'mock_robot', 'bag_player'}
    assert all(gone(pid) for pid in pids.values())


@pytest_ros
def test_one_failing_node_stops_the_others_and_fails_the_bringup(ros, tmp_path):
    profile = write_profile(tmp_path, {
        'bringup': {'nodes': ['mock_robot', 'bag_player']},
        'bag_player': {'bag': str(tmp_path / 'no_bag_here')}})
    proc = start_bringup(ros, profile)
    assert proc.wait(timeout=60.0) == 1
    text = proc.output()
    summary = json.loads(text.strip().splitlines()[-1])
    assert summary['failed'] == ['bag_player'] and not summary['ok']
    assert summary['stopped_by'] == 'bag_player exited with code 2'
    # stopped cleanly, or (bag_player fails at once) interrupted while still importing,
    # which ends on the SIGINT itself: stopped by bringup, not failed
    assert summary['exit_codes']['mock_robot'] in (0, -signal.SIGINT)
    assert '[bringup] FAILED: bag_player (2)' in text
    assert re.search(r'^\[bag_player\] +\[FATAL\] configuration error', text, re.MULTILINE)
    assert all(gone(pid) for pid in started_pids(text).values())


@pytest_ros
# Retried up to twice: bag_player starts when its publisher has matched this test's
# subscriber, which can be a moment before the subscriber has matched the publisher; the
# first notes of the volatile topic are then lost (a clean-clone run got 1 of 3).
@pytest.mark.flaky(reruns=2)
def test_a_node_that_finishes_stops_the_others_cleanly(ros, tmp_path):
    bag = notes_bag(tmp_path / 'short', 3, 0.1)
    profile = write_profile(tmp_path, {
        'bringup': {'nodes': ['mock_robot', 'bag_player']},
        'bag_player': {'bag': str(bag), 'wait_for_subscribers': 1}})
    notes = ros.subscribe(String, 'notes')
    proc = start_bringup(ros, profile)
    # bag_player starts once this test's subscriber is there and is done 0.3 s later; that can
    # be before mock_robot's joint_states reach us, so mock_robot's run is read from the log.
    assert [m.data for m in notes.wait_count(3, timeout=60.0)] == ['note 0', 'note 1', 'note 2']
    assert proc.wait(timeout=60.0) == 0
    text = proc.output()
    summary = json.loads(text.strip().splitlines()[-1])
    assert summary['stopped_by'] == 'bag_player exited with code 0' and summary['ok']
    assert summary['exit_codes']['mock_robot'] == 0
    assert re.search(r'^\[mock_robot\] +\[INFO\] .*simulating', text, re.MULTILINE), text


@pytest_ros
def test_sigterm_stops_everything(ros, tmp_path):
    profile = write_profile(tmp_path, {'bringup': {'nodes': ['mock_robot']}})
    states = ros.subscribe(JointState, 'joint_states')
    proc = start_bringup(ros, profile)
    states.wait(timeout=60.0, what='joint_states')
    code, summary, text = stopped(proc, signal.SIGTERM)
    assert code == 0 and summary['stopped_by'] == 'SIGTERM', text
    assert all(gone(pid) for pid in started_pids(text).values())


def test_every_shipped_profile_with_a_bringup_section_can_start():
    from dia10_avoidance.tools import bringup

    for path in sorted((ROOT / 'config').glob('*.yaml')):
        profile = load_profile(path)
        if 'bringup' in profile.sections:
            bringup.check_installed(profile['bringup'].launches())
