"""Other arms in the scenario runner: the Panda (collision meshes) and the dual-arm Baxter
(one arm controlled, the rest locked), each with a person reaching for the tool under the
full safety chain (the scenario files' overrides): no contact, the hand close."""

from __future__ import annotations

from pathlib import Path

import pytest

from dia10_avoidance.sim.runner import run_scenario
from dia10_avoidance.sim.scenario import load_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / 'data' / 'scenarios'


@pytest.mark.parametrize('arm, tool_part', [('panda', 'panda_hand'),
                                            ('baxter', 'l_gripper')])
def test_a_person_reaching_for_the_tool_is_not_touched(arm, tool_part, tmp_path,
                                                       monkeypatch):
    monkeypatch.setenv('DIA10_SHAPE_CACHE', str(tmp_path))
    scenario = load_scenario(SCENARIOS / f'{arm}_reach.yaml')
    scenario = scenario.variant(duration=2.6)
    result = run_scenario(scenario).summary
    assert not result['collisions']['any']
    closest = result['min_clearance']
    assert 0.0 < closest['distance_m'] < 0.12  # the hand came close: the test is not idle
    assert closest['robot_part'].startswith(tool_part)
    assert closest['person_part'] == 'operator/lower_arm_right'
    assert result['status_fraction'].get('PROTECTIVE_STOP', 0.0) > 0.0


def test_every_node_starts_and_runs_the_baxter_cell(tmp_path, monkeypatch, capsys):
    """The real nodes (mock_robot, depth_ingest, cloud_filter, controller, sim_camera) with
    the Baxter profile at real time (dia10-scenario --ros): one start, several checks. The
    person's reach is not timed here (live timing on a loaded machine differs)."""
    import json

    from dia10_avoidance.tools import scenario as cli

    monkeypatch.setenv('DIA10_SHAPE_CACHE', str(tmp_path / 'cache'))
    out = tmp_path / 'ros.json'
    code = cli.main([str(SCENARIOS / 'baxter_reach.yaml'), '--ros', '--duration', '2.5',
                     '--workdir', str(tmp_path / 'ros'), '--output', str(out)])
    assert code == 0, capsys.readouterr().err
    live = json.loads(out.read_text())
    assert live['mode'] == 'ros'
    assert set(live['recorded']['exit_codes']) == {'mock_robot', 'depth_ingest',
                                                   'cloud_filter', 'controller', 'sim_camera'}
    assert all(c == 0 for c in live['recorded']['exit_codes'].values())
    assert live['recorded']['joint_states'] > 500
    assert set(live['joint_limit_margin']['per_joint_rad']) == {
        'left_s0', 'left_s1', 'left_e0', 'left_e1', 'left_w0', 'left_w1', 'left_w2'}
    assert live['status_fraction']  # the controller's statuses were recorded
