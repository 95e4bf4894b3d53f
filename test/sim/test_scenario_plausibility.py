"""The loader's plausibility checks (sim/scenario_plausibility.py): a body through the
robot, a reach closing faster than the walking speed, someone still near at the end."""

from __future__ import annotations

from pathlib import Path
import warnings

from dia10_avoidance.sim import scenario_plausibility as sp
from dia10_avoidance.sim.scenario import load_scenario, scenario_from_dict

ROOT = Path(__file__).resolve().parents[2]
SHORT = ROOT / 'scenarios' / 'test_reach_short.yaml'


def test_the_findings_name_the_person_and_the_time():
    doc = load_scenario(SHORT).document
    person = {**doc['people'][0], 'path': [{'x': 1.2, 'y': 0.1}, {'x': 0.1, 'y': 0.0,
                                                                    'pause': 30.0}]}
    bad = scenario_from_dict({**doc, 'people': [person]}, str(SHORT))
    kinds = {f.kind: f.message for f in sp.findings(bad)}
    assert set(kinds) == {'body', 'reach', 'gone'}
    assert 'operator/' in kinds['body'] and 'enters the robot' in kinds['body']
    assert 'faster than 1.1 x the walking speed' in kinds['reach']
    assert 'less than 3.0 s before the end' in kinds['gone']
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter('always')
        load_scenario(SHORT, check=True)
    assert {type(w.message) for w in seen} == {sp.ScenarioWarning}
    assert any('test_reach_short' in str(w.message) for w in seen)
    assert sp.findings(scenario_from_dict({**doc, 'people': []}, str(SHORT))) == []
