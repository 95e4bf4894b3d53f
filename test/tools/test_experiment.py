"""dia10-experiment: both experiments with and without avoidance, the figures and the
summary; the full-length Experiment 1 outcome with the shipped parameters (slow)."""

from __future__ import annotations

import json

import pytest

from dia10_avoidance.tools import experiment


def test_short_experiment_writes_figures_and_summary(tmp_path, capsys):
    assert experiment.main(['exp2', '--output', str(tmp_path), '--duration', '1.0']) == 0
    last = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert last == json.loads((tmp_path / 'summary.json').read_text())
    e = last['exp2']
    assert set(e) >= {'without_avoidance', 'with_avoidance', 'outcome', 'plots'}
    assert e['duration_s'] == 1.0
    for name in ('exp2_path.png', 'exp2_errors.png', 'exp2_controls.png',
                 'exp2_with_avoidance.json', 'exp2_without_avoidance.json'):
        assert (tmp_path / name).stat().st_size > 1000, name
    run = json.loads((tmp_path / 'exp2_with_avoidance.json').read_text())
    assert run['avoidance'] == {'links': True, 'end_effector': True}
    assert run['task']['mode'] == 'waypoints'
    assert e['with_avoidance']['position_error_max_m'] == run['position_error']['max']
    off = json.loads((tmp_path / 'exp2_without_avoidance.json').read_text())
    assert off['avoidance'] == {'links': False, 'end_effector': False}


def test_unknown_experiment_is_refused(tmp_path):
    with pytest.raises(SystemExit) as info:
        experiment.main(['exp3', '--output', str(tmp_path)])
    assert info.value.code == 2


@pytest.mark.slow
def test_experiment_1_outcome_with_the_shipped_parameters(tmp_path, capsys):
    """The figures reported to the lead: without avoidance the person reaches the arm; with
    it the tool gives way by v_max / K_p = 5 mm at most (eq. 22) and is back under 5 mm after
    the person has left. The reaching hand still touches the tool with the paper's
    parameters (see docs/experiments.md): this test pins that outcome, it does not hide it."""
    assert experiment.main(['exp1', '--output', str(tmp_path), '--no-plots']) == 0
    e = json.loads(capsys.readouterr().out.strip().splitlines()[-1])['exp1']
    without, with_ = e['without_avoidance'], e['with_avoidance']
    assert without['contact'] and without['position_error_max_m'] < 1e-6
    assert 3e-3 < with_['position_error_max_m'] <= 0.35 / 70 + 5e-4
    assert e['outcome']['back_under_settle_after_leaving']
    assert with_['position_error_final_m'] < 1e-4
    assert with_['contact']  # the paper's parameters do not keep the hand off the tool
