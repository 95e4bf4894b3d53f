"""dia10-demo: a short live run (real node processes, private domain) gives its summary,
plots and exit code 0; the summary's figures are the true geometry's and its timing figures
the recording's; the shipped profiles load (real_cell only listed: nothing is sent to its
robot address)."""

from __future__ import annotations

import json
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest
import yaml

from dia10_avoidance.core.config.profile import load_profile
from dia10_avoidance.core.config.robot import DIA10_JOINTS, DIA10_START
from dia10_avoidance.core.config.schema import ConfigError
from dia10_avoidance.core.model.body import CapsuleSet
from dia10_avoidance.sim.clearance import min_clearance
from dia10_avoidance.sim.people_description import crowd_from_list
from dia10_avoidance.tools import _demo_record, _demo_summary, bringup, demo

ROOT = Path(__file__).resolve().parents[2]
P0 = (0.816, 0.656, 1.337)


def test_summary_is_the_true_geometry_of_the_recording(robot):
    crowd = crowd_from_list([{'name': 'p', 'path': [[1.3, 0.5]]}])
    rec = demo.Recording()
    rec.start_ns = 10 * demo.NS
    q = np.array(DIA10_START)
    for k in range(200):  # 2 s at 100 Hz; the torso turns away by 0.1 rad in the second
        qk = q.copy()
        qk[0] += 0.1 * max(0.0, (k - 100) / 100)
        rec.joints.append((rec.start_ns + k * demo.NS // 100, list(qk)))
    summary, series = demo.summarise(rec, robot, DIA10_JOINTS, crowd, P0, (0, 0, 0, 1), 2.0)
    assert summary['samples'] == 200
    full = robot.neutral()
    full[robot.joint_index(DIA10_JOINTS)] = q
    a, b, r = robot.shape_segments(full)
    at_q0 = min_clearance(CapsuleSet(a, b, r), crowd.capsules(0.0)).distance
    assert series['clearance'][0] == pytest.approx(at_q0, abs=1e-12)
    assert summary['clearance']['min_m'] == pytest.approx(series['clearance'].min())
    assert series['e_p'][0] == pytest.approx(np.zeros(3), abs=1e-6)  # q0 puts the tool at p0
    assert summary['position_error_mm']['final'] > 10.0  # 0.1 rad of torso: centimetres
    empty, _ = demo.summarise(demo.Recording(), robot, DIA10_JOINTS, crowd, P0,
                              (0, 0, 0, 1), 2.0)
    assert empty['samples'] == 0 and not empty['scenario_started']


def test_timing_figures_from_the_recording():
    """Status shares of the time from the controller's first fresh input, rates from the
    counts and the frame counters, the camera's share of its frames, the obstacle age."""
    rec = demo.Recording()
    ns = demo.NS
    start = rec.start_ns = 100 * ns
    stale, normal, avoiding = 5, 0, 1
    rec.status = [(start - ns, stale), (start + ns, normal), (start + 5 * ns, avoiding),
                  (start + 6 * ns, stale), (start + 7 * ns, normal)]
    rec.counts = {'joint_states': [(start + k * ns, 500 * k) for k in range(11)]}
    rec.cloud_age_ms = [10.0, 12.0, 30.0]
    for k in range(12):  # the camera publishes 27 frames a second, the loop 500 cycles
        stamp = start + k * ns
        rec.diagnostics_history.setdefault('/sim_camera: sim camera', []).append(
            (stamp, {'frames_out': str(27 * k)}))
        rec.diagnostics_history.setdefault(_demo_record.LOOP_DIAGNOSTICS, []).append(
            (stamp, {'loop.cycles': str(500 * k), 'obstacles.age_s': '0.02',
                     'obstacles.capture_to_command_p50_ms': '41.5',
                     'obstacles.capture_to_command_p99_ms': '70.25'}))
    rec.diagnostics = {k: v[-1][1] for k, v in rec.diagnostics_history.items()}
    t = _demo_summary.timing(rec, start, 10.0, camera_rate=30.0)
    assert t['controller_ready_s'] == pytest.approx(1.0)
    assert t['controller_status_share'] == {'NORMAL': pytest.approx(7 / 9, abs=1e-4),
                                            'AVOIDING': pytest.approx(1 / 9, abs=1e-4),
                                            'JOINT_STATE_STALE': pytest.approx(1 / 9,
                                                                               abs=1e-4)}
    assert t['rates_hz']['joint_states'] == pytest.approx(500.0)
    assert t['rates_hz']['sim camera'] == pytest.approx(27.0)
    assert t['rates_hz']['controller loop'] == pytest.approx(500.0)
    assert t['camera_share'] == pytest.approx(0.9)
    assert t['obstacle_age_ms']['at_controller_p50'] == pytest.approx(20.0)
    assert t['obstacle_age_ms']['cloud_arrival_p50'] == pytest.approx(12.0)
    assert t['obstacle_age_ms']['capture_to_command_p50'] == pytest.approx(41.5)
    assert t['obstacle_age_ms']['capture_to_command_p99'] == pytest.approx(70.25)
    text = '\n'.join(_demo_summary.format_timing(t))
    assert 'from t = 1.00 s' in text and 'sim camera 27.0 Hz' in text
    assert 'capture to command p50 41.5 ms, p99 70.2 ms' in text


def test_profile_overrides_and_shipped_profiles(tmp_path):
    path = demo.write_profile(ROOT / 'config' / 'sim_cell.yaml', 'scenarios/demo_exp1.yaml', 5,
                              tmp_path, ['sim_camera.rate_hz=15', 'controller.limits.'
                                         'max_tool_speed=0.4'])
    p = load_profile(path)
    assert p['sim_camera'].rate_hz == 15 and p['sim_camera'].seed == 5
    assert p['controller'].limits.max_tool_speed == 0.4
    assert Path(p['sim_camera'].scenario_file).name == 'demo_exp1.yaml'
    with pytest.raises(ConfigError):
        demo.write_profile(ROOT / 'config' / 'sim_cell.yaml', 'scenarios/demo_exp1.yaml',
                           None, tmp_path, ['nodot=1'])
    expected = {
        'sim_cell': {'sim_camera', 'depth_ingest', 'cloud_filter', 'controller', 'mock_robot'},
        'sim_cell_udp': {'sim_camera', 'depth_ingest', 'cloud_filter', 'controller',
                         'hsc_bridge', 'mock_nx100'},
        'bag_replay': {'bag_player', 'depth_ingest', 'cloud_filter', 'controller'},
        'real_cell': {'depth_ingest', 'cloud_filter', 'controller', 'hsc_bridge'},
    }
    for name, nodes in expected.items():
        profile = load_profile(ROOT / 'config' / f'{name}.yaml')
        assert {n for n, _ in profile['bringup'].entries()} == nodes, name
    shadow = load_profile(ROOT / 'config' / 'bag_replay.yaml')['controller']
    assert shadow.topics.command != 'forward_velocity_controller/commands'
    real = load_profile(ROOT / 'config' / 'real_cell.yaml')['hsc_bridge']
    assert real.robot_address.startswith('192.0.2.')  # a documentation placeholder
    assert real.key_file == '' and real.key_env == ''  # no key in the profile


def test_real_cell_is_only_listed(capsys):
    assert bringup.main(['real_cell', '--list']) == 0
    out = capsys.readouterr().out
    assert 'hsc_bridge' in out and 'camera/depth/image_raw:=' in out


# Retried once: its deadlines (a 100 ms robot timeout, start-up waits, a stream's
# rate) can be missed when the 2-core machine stalls a process; the failures seen
# passed when run again.
@pytest.mark.flaky(reruns=1)
@pytest.mark.ros
@pytest.mark.slow
def test_a_short_demo_run_prints_its_summary_and_writes_the_plots(tmp_path):
    out = tmp_path / 'demo'
    result = subprocess.run(
        [sys.executable, '-m', 'dia10_avoidance.tools.demo', '--duration', '5', '--out',
         str(out)], capture_output=True, text=True, timeout=240, cwd=ROOT)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    lines = result.stdout.strip().splitlines()
    summary = json.loads(lines[-1])
    assert 'minimum clearance robot-person' in result.stdout
    assert 'control loop (500 Hz)' in result.stdout
    assert 'real time (targets of a quiet 2-core machine)' in result.stdout
    assert 'CPU share per node process' in result.stdout
    assert summary['completed'] and summary['nodes_ok'] and summary['samples'] > 50
    assert summary['controller_loop']['cycles'] > 500
    assert set(summary['cpu']['nodes']) >= {'sim_camera', 'controller', 'mock_robot'}
    assert isinstance(summary['realtime_ok'], bool) and summary['verdict']
    assert summary['clearance']['min_m'] is not None
    # In 5 s the person arrives (t = 1-2.5 s) and starts to reach (from 4 s): near the arm.
    assert summary['clearance']['min_m'] < 0.4
    assert summary['position_error_mm']['max_while_person_away'] < 2.0
    for name in ('tool_path.png', 'errors.png', 'joint_commands.png', 'clearance.png',
                 'summary.json', 'nodes.log', 'profile.yaml'):
        assert (out / name).stat().st_size > 0, name
    assert yaml.safe_load((out / 'summary.json').read_text()) == summary
    assert '[controller]' in (out / 'nodes.log').read_text()
