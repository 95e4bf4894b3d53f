"""dia10-scenario: JSON as the last stdout line and in --output, figures, exit codes; and
``--ros`` (the real nodes at real time) against simulated time for a short scenario."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from dia10_avoidance.sim.runner import run_scenario
from dia10_avoidance.sim.scenario import load_scenario
from dia10_avoidance.tools import scenario as cli

ROOT = Path(__file__).resolve().parents[2]
SHORT = ROOT / 'scenarios' / 'test_reach_short.yaml'
LIVE = ROOT / 'scenarios' / 'test_reach_ros.yaml'


def test_run_writes_json_and_plots(tmp_path, capsys):
    out = tmp_path / 'r' / 'result.json'
    code = cli.main([str(SHORT), '--duration', '0.4', '--output', str(out),
                     '--plots', str(tmp_path / 'plots')])
    assert code == 0
    last = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert last == json.loads(out.read_text())
    assert last['mode'] == 'simulated' and last['duration_s'] == 0.4
    assert last['scenario'] == 'test_reach_short'
    for key in ('min_clearance', 'collisions', 'position_error', 'orientation_error',
                'recovery', 'joint_limit_margin', 'peak_joint_speed', 'task', 'performance'):
        assert key in last
    pngs = sorted(p.name for p in (tmp_path / 'plots').glob('*.png'))
    assert pngs == ['test_reach_short_controls.png', 'test_reach_short_errors.png',
                    'test_reach_short_path.png']
    assert all(p.stat().st_size > 10_000 for p in (tmp_path / 'plots').glob('*.png'))


def test_overrides_from_the_command_line(capsys):
    assert cli.main([str(SHORT), '--duration', '0.2', '--no-avoidance', '--seed', '3']) == 0
    last = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert last['seed'] == 3 and last['avoidance'] == {'links': False, 'end_effector': False}


def test_bad_scenario_exits_2_naming_the_key(tmp_path, capsys):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('task: {mode: waypoints, waypoints: [[0.8, 0.6]]}\n')
    assert cli.main([str(bad)]) == 2
    assert "'task.waypoints[0]'" in capsys.readouterr().err
    assert cli.main([str(tmp_path / 'missing.yaml')]) == 2


def test_help_names_the_format(capsys):
    with pytest.raises(SystemExit) as info:
        cli.main(['--help'])
    assert info.value.code == 0
    assert 'docs/scenarios.md' in capsys.readouterr().out


@pytest.mark.ros
# Retried up to twice: five live node processes on 2 cores sometimes run with obstacle data
# stale most of the time (86 % once in a full-suite run), and then never report AVOIDING.
@pytest.mark.slow
@pytest.mark.flaky(reruns=2)
def test_ros_run_agrees_with_simulated_time(tmp_path, capsys):
    """The same short scenario through sim_camera, depth_ingest, cloud_filter, controller and
    mock_robot at real time, and in simulated time.

    Stated tolerances: the minimum clearance within 2 cm (the people are placed at the
    stamps of a live, jittery pipeline, and the arm moves by millimetres), the final
    position error below 1 mm in simulated time and 5 mm live (measured 1.35 mm once in a
    full-suite run: the live return can still be finishing after a late stale stretch),
    contact in both (the hand reaches the tool), and
    obstacle data reaching the live controller (AVOIDING). The largest position error is
    not compared: a live run on a loaded machine sees stale joint states and stale obstacle
    data that the simulated run does not (sim_camera drops late frames; the controller
    slows, or restarts its reference from the displaced pose), so its excursion differs
    (measured on the 2-core development machine under load: 17 mm, and 0.09 mm with 91 %
    of the cycles OBSTACLE_STALE, against 5.0 mm simulated).
    """
    code = cli.main([str(LIVE), '--ros', '--workdir', str(tmp_path / 'ros'), '--output',
                     str(tmp_path / 'ros.json')])
    err = capsys.readouterr().err
    assert code == 0, err
    live = json.loads((tmp_path / 'ros.json').read_text())
    sim = run_scenario(load_scenario(LIVE)).summary
    assert live['mode'] == 'ros' and live['recorded']['joint_states'] > 1500
    assert all(c == 0 for c in live['recorded']['exit_codes'].values())
    assert live['min_clearance']['distance_m'] == pytest.approx(
        sim['min_clearance']['distance_m'], abs=0.02)
    assert live['position_error']['final'] < 5e-3 and sim['position_error']['final'] < 1e-3
    assert live['collisions']['any'] and sim['collisions']['any']
    assert sim['position_error']['max'] > 2e-3  # the simulated arm gives way
    assert 'AVOIDING' in live['status_fraction']
