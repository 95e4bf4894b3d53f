"""dia10-robot-profile writes a profile that loads, starts away from the limits, has its
goal at the start pose, and reports every mesh vertex inside the body spheres."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from dia10_avoidance.core.config.profile import load_profile
from dia10_avoidance.core.model.loading import load_robot
from dia10_avoidance.tools import robot_profile

DATA = Path(__file__).resolve().parents[1] / 'data'
PANDA = DATA / 'example-robot-data' / 'robots' / 'panda_description' / 'urdf' / 'panda.urdf'


def test_starter_profile_of_the_panda(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv('DIA10_SHAPE_CACHE', str(tmp_path / 'cache'))
    out, png = tmp_path / 'panda.yaml', tmp_path / 'panda.png'
    assert robot_profile.main([str(PANDA), '--tool', 'panda_hand_tcp', '--output', str(out),
                               '--png', str(png)]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert png.stat().st_size > 10_000
    profile = load_profile(out)
    robot = profile.robot
    assert robot.joints == tuple(f'panda_joint{i}' for i in range(1, 8))
    model = load_robot(robot)
    theta = np.array(robot.start_configuration)
    span = model.theta_upper - model.theta_lower
    assert np.all(theta - model.theta_lower >= 0.149 * span)
    assert np.all(model.theta_upper - theta >= 0.149 * span)
    position, _ = model.tool_pose(theta)
    np.testing.assert_allclose(profile['controller'].goal_position, position, atol=1e-5)
    meshes = [r for r in summary['links'] if 'margin_m' in r]
    assert len(meshes) == 11 and all(r['margin_m'] > 0 for r in meshes)
    assert all(r['volume_over_hull'] >= 1.0 for r in meshes)
    assert summary['spheres'] == len(robot_profile.sphere_layout(model.shapes, 0.1))


def test_a_missing_tool_frame_is_an_error(tmp_path, capsys):
    assert robot_profile.main([str(PANDA), '--tool', 'nope', '--output',
                               str(tmp_path / 'x.yaml')]) == 2
    assert 'nope' in capsys.readouterr().err
