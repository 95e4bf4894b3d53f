"""dia10-eval: the suite files, the variants' overrides, the claim checks, the table and
JSON, the filters. Fast: short scenarios and one or two variants, never the whole suite."""

from __future__ import annotations

import ast
import json
from pathlib import Path

import numpy as np
import pytest

from dia10_avoidance.core.config.schema import ConfigError
from dia10_avoidance.core.model.body import capsules
from dia10_avoidance.sim import scenario_plausibility as plausibility
from dia10_avoidance.sim.clearance import capsule_distances
from dia10_avoidance.sim.core_objects import robot_model, start_configuration
from dia10_avoidance.sim.runner import ScenarioRunner
from dia10_avoidance.sim.scenario import load_scenario, scenario_from_dict
from dia10_avoidance.tools import _eval_claims as cl
from dia10_avoidance.tools import _eval_table as tb
from dia10_avoidance.tools import _eval_variants as va
from dia10_avoidance.tools import eval as ev

ROOT = Path(__file__).resolve().parents[2]
SUITE = sorted((ROOT / 'scenarios' / 'suite').glob('*.yaml'))
SHORT = ROOT / 'scenarios' / 'test_reach_short.yaml'


# the suite ----------------------------------------------------------------------------------

def test_the_suite_covers_the_speeds_two_people_two_cameras_and_waypoints():
    assert len(SUITE) >= 12
    assert ev.suite_files() == SUITE  # the default is the package's suite folder
    scenarios = [load_scenario(f) for f in SUITE]
    speeds = {round(va.approach_speed(s), 2) for s in scenarios}
    assert {0.3, 0.5, 0.8, 1.0, 1.6} <= speeds
    assert any(len(s.people.people) >= 2 for s in scenarios)
    assert any(len(s.cameras) >= 2 for s in scenarios)
    assert any(s.task.mode == 'waypoints' for s in scenarios)
    assert len({s.name for s in scenarios}) == len(scenarios)


def test_setup_installs_the_suite_into_share():
    """setup.py's data_files (its functions only; setup() itself is not called) put every
    suite file into share/dia10_avoidance/scenarios/suite, where package:// finds it."""
    tree = ast.parse((ROOT / 'setup.py').read_text(encoding='utf-8'))
    defs = [n for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom, ast.FunctionDef,
                                                   ast.Assign))]
    ns = {'__file__': str(ROOT / 'setup.py')}
    exec(compile(ast.Module(defs, []), 'setup.py', 'exec'), ns)
    installed = {(dest, Path(f).name) for dest, files in ns['_data_files']() for f in files}
    for path in SUITE:
        assert ('share/dia10_avoidance/scenarios/suite', path.name) in installed, path.name


@pytest.mark.parametrize('path', SUITE, ids=[p.stem for p in SUITE])
def test_suite_file_loads_and_is_physically_plausible(path):
    """Validates (load_scenario), says what it tests, and its people behave: nobody's body
    (head, torso, legs) ever enters the robot held at its start pose, an arm comes within
    2 cm of it (the suite discriminates), and every person has left (clearance above the
    leave threshold) at least 3 s before the end, so recovery can be measured."""
    text = path.read_text(encoding='utf-8')
    assert text.startswith('# Suite scenario'), 'a comment header saying what it tests'
    assert 'Tests:' in text.split('\nname:')[0]
    s = load_scenario(path)
    # the loader's checks (sim/scenario_plausibility.py): no body through the robot, no reach
    # closing faster than the walking speed, everybody gone 3 s before the end
    assert plausibility.findings(s) == []
    if s.task.mode == 'regulation':  # the way-point task moves the tool into the hand
        model = robot_model(s)
        robot = capsules(model.shapes, model.compute(start_configuration(s, model),
                                                     jacobians=False))
        arm = np.array(['arm' in label for label in s.people.labels])
        t = np.arange(0.0, s.duration, 0.02)
        d = np.array([capsule_distances(robot, s.people.capsules(ti))[:, arm].min()
                      for ti in t])
        assert d.min() < 0.02, 'nobody comes near: the scenario cannot discriminate'


@pytest.mark.parametrize('path', SUITE, ids=[p.stem for p in SUITE])
def test_suite_reaches_close_no_faster_than_the_walking_speed(path):
    """The approach speed in a file's name and in the claims is the walking ``speed``; a
    reach must not close faster (before, every reach closed on the robot at 1.1-1.9 m/s
    whatever the walking speed, so the speed sweep did not sweep). While each reach rises,
    the person's nearest part closes on the robot held at its start pose at no more than
    1.1 x the walking speed, and the slowest people (<= 0.5 m/s) are at least half as fast
    as that (the reach is not made needlessly slow)."""
    s = load_scenario(path)
    fastest = plausibility.reach_closing_speeds(s, step=0.01)  # the loader's, a finer grid
    assert set(fastest) == {p.motion.name for p in s.people.people}  # everyone reaches
    for person in s.people.people:
        name = person.motion.name
        assert fastest[name] <= 1.1 * person.motion.speed, (name, fastest[name])
        assert fastest[name] >= 0.5 * person.motion.speed, (name, fastest[name])


# variants -----------------------------------------------------------------------------------

def test_variant_overrides_are_gated_by_the_controller_keys():
    everything = {'escape.enabled', 'ssm.enabled', 'ee_yield.enabled', 'ee_yield.links',
                  'obstacles.min_points', 'ssm.evade_in_stop', 'posture.enabled',
                  'ee_yield.proportional', 'unseen.enabled', 'unseen.occlusion',
                  'ssm.reach_over'}
    assert va.variant_overrides('full', everything, {}) == (
        True, {'escape.enabled': True, 'ssm.enabled': True, 'ee_yield.enabled': True,
               'ee_yield.links': True, 'obstacles.min_points': 5,
               'ssm.evade_in_stop': False, 'ssm.reach_over': True, 'posture.enabled': True,
               'ee_yield.proportional': True, 'unseen.enabled': True,
               'unseen.occlusion': True})
    assert va.variant_overrides('full_evade', everything, {})[1]['ssm.evade_in_stop'] is True
    assert va.variant_overrides('none', everything, {})[0] is False
    # a layer the controller does not have is off already; a variant that needs it fails
    assert va.variant_overrides('paper', {'ee_yield.enabled'}, {}) == (
        True, {'ee_yield.enabled': False})
    with pytest.raises(ConfigError, match='escape'):
        va.variant_overrides('paper_escape', {'ee_yield.enabled'}, {})
    with pytest.raises(ConfigError, match='variant'):
        va.variant_overrides('everything', everything, {})
    tuned = va.variant_overrides('full', everything | {'ee_yield.max_offset'},
                                 {'full': {'ee_yield.max_offset': 0.2}})
    assert tuned[1]['ee_yield.max_offset'] == 0.2


def test_variants_reach_the_controller_config():
    base = scenario_from_dict({**load_scenario(SHORT).document,
                               'overrides': {'controller': {'kp': 50.0}}}, str(SHORT))
    known = va.controller_keys()
    for name in va.VARIANT_NAMES:
        avoidance, keys = va.VARIANTS[name]
        if any(k not in known and v is not False for k, v in keys.items()):
            with pytest.raises(ConfigError):
                va.apply_variant(base, name)
            continue
        cfg = va.apply_variant(base, name).section('controller')
        assert cfg.link_avoidance is avoidance and cfg.ee_avoidance is avoidance
        assert cfg.kp == 50.0  # the scenario's own overrides stay
        for key, value in keys.items():
            if key in known:
                obj = cfg
                for part in key.split('.'):
                    obj = getattr(obj, part)
                assert obj is value, (name, key)
    assert va.apply_variant(base, 'paper', duration=1.5).duration == 1.5


def test_occlusion_shadows_for_paper_escape_with_one_camera():
    """paper_escape casts occlusion shadows (cloud_filter.occlusion_depth) in the
    one-camera scenarios; no other variant (full: as config/real_cell.yaml, SSM without
    shadows), not s14 (two cameras), whose runner refuses them as cloud_filter does."""
    one = load_scenario(ROOT / 'scenarios' / 'suite' / 's01_front_0p3.yaml')
    two = load_scenario(ROOT / 'scenarios' / 'suite' / 's14_two_cameras.yaml')
    for name in va.VARIANT_NAMES:
        depth = va.apply_variant(one, name).section('cloud_filter').occlusion_depth
        assert depth == (0.4 if name == 'paper_escape' else 0.0), name
        assert va.apply_variant(two, name).section('cloud_filter').occlusion_depth == 0.0
    forced = scenario_from_dict({**two.document, 'overrides': {
        'cloud_filter': {'occlusion_depth': 0.4}}}, str(SUITE[-1]))
    with pytest.raises(ConfigError, match='occlusion_depth'):
        ScenarioRunner(forced)


# claims -------------------------------------------------------------------------------------

def _row(scenario, variant, speed=0.3, clearance=0.2, collision=False, leave=5.0,
         recover=1.0, seen=1.0, finish=10.0, margin=0.5, limit_share=0.0, moving=None,
         stop=None, in_time='stop', after='stop'):
    return {'scenario': scenario, 'variant': variant, 'approach_speed_m_s': speed,
            'collision': collision, 'contact_time_s': 0.4 if collision else 0.0,
            'contact_moving_s': (0.4 if collision else 0.0) if moving is None else moving,
            'stop_approach_m_s': stop,
            'stop_approach_seen_in_time_m_s': stop if in_time == 'stop' else in_time,
            'stop_approach_after_stop_time_m_s': stop if after == 'stop' else after,
            'first_contact_s': 3.0 if collision else None,
            'deepest_overlap_m': 0.02 if collision else 0.0, 'min_clearance_m': clearance,
            'min_clearance_time_s': 3.1, 'robot_part': 'arm_left_link_7_t_0',
            'person_part': 'p/lower_arm_right', 'sensed_at_min_m': 0.3, 'leave_time_s': leave,
            'time_to_recover_s': recover, 'seen_s': seen, 'seen_part': 'p/lower_arm_right',
            'finish_time_s': finish, 'error_3s_after_leave_m': 0.0,
            'final_limit_margin_rad': margin, 'final_limit_joint': 'arm_left_joint_6_b',
            'joint_limit_fraction_after_leave': limit_share}


def test_claims_pass():
    rows = [_row('a', 'full', 1.6, 0.01, stop=0.12, in_time=0.0, after=0.0),
            _row('b', 'full', 0.3, -0.02, recover=3.0, collision=True, moving=0.0),
            _row('a', 'full_evade', 1.6, 0.05),
            _row('a', 'paper_escape', 1.6, -0.05, collision=True, recover=None),
            _row('b', 'paper_escape', 0.5, 0.15, recover=2.0),
            _row('c', 'paper_escape', 0.3, 0.4, leave=None, recover=None),
            _row('d', 'paper_escape', 0.3, 0.02, seen=0.29),  # the hand was not seen
            _row('a', 'none', 0.3, -0.1, collision=True)]
    claims = cl.check_claims(rows)
    # full: a person reaching into the arm at rest is not the claim's, but it is listed
    assert claims['a']['result'] == 'PASS' and claims['a']['scenarios'] == ['a', 'b', 'a']
    assert claims['a']['contact_at_rest'] == ['b']
    assert 'at rest in: b' in cl.format_claims(claims)
    # braking toward someone first seen inside the slowing distance: listed, not failed
    assert claims['a']['braking_toward_late_sighting'] == ['a (0.120 m/s)']
    assert 'first seen inside the slowing distance' in cl.format_claims(claims)
    assert claims['b']['result'] == 'PASS' and claims['b']['scenarios'] == ['b', 'c']
    assert claims['b']['not_seen'] == ['d (p/lower_arm_right seen 0.29 s)']
    assert claims['c']['result'] == 'PASS' and claims['c']['scenarios'] == ['a', 'b']
    assert claims['d']['result'] == 'PASS' and len(claims['d']['scenarios']) == 8
    assert 'not applicable' in cl.format_claims(claims)


def test_claims_fail_with_the_reason():
    rows = [_row('a', 'full', 1.6, -0.01, collision=True), _row('b', 'full', stop=0.0),
            _row('i', 'full', stop=0.02), _row('j', 'full_evade', collision=True, moving=0.0),
            _row('k', 'full', stop=0.05, in_time=0.0, after=0.03),
            _row('l', 'full', stop=0.05, in_time=0.04, after=0.0),
            _row('b', 'paper_escape', 0.5, 0.149), _row('c', 'paper_escape', 0.3, 0.3),
            _row('e', 'full', recover=3.01), _row('f', 'full', recover=None, finish=None),
            _row('g', 'paper', margin=0.09), _row('h', 'paper', limit_share=0.05)]
    claims = cl.check_claims(rows)
    assert claims['a']['result'] == 'FAIL'
    a = claims['a']['failures']
    assert [f['scenario'] for f in a] == ['a', 'i', 'k', 'l', 'j']
    assert 'while the arm moved' in a[0]['why'] and 'link_7_t' in a[0]['why']
    assert '0.020 m/s during PROTECTIVE_STOP' in a[1]['why']
    # at rest too slowly after the stopping time, or braking toward someone seen in time
    assert '0.030 m/s during PROTECTIVE_STOP' in a[2]['why']
    assert '0.040 m/s during PROTECTIVE_STOP' in a[3]['why']
    assert a[4]['why'].startswith('full_evade: contact')  # the evasion: no contact at all
    b = claims['b']
    assert b['result'] == 'FAIL'
    assert [f['scenario'] for f in b['failures']] == ['b']
    assert 'clearance 0.149' in b['failures'][0]['why']
    assert 'sensed 0.300 m' in b['failures'][0]['why']  # the gap the controller saw
    c = claims['c']
    assert [f['scenario'] for f in c['failures']] == ['e', 'f']
    assert 'until 3.01 s' in c['failures'][0]['why']
    assert 'did not finish' in c['failures'][1]['why'] and 'by the end' in c['failures'][1]['why']
    d = claims['d']
    assert [f['scenario'] for f in d['failures']] == ['g paper', 'h paper']
    assert '0.090 rad' in d['failures'][0]['why'] and '5.0 %' in d['failures'][1]['why']
    assert cl.check_claims([_row('a', 'paper')])['a']['result'] == 'SKIPPED'
    assert cl.check_claims([_row('a', 'paper')])['b']['result'] == 'SKIPPED'
    # a person passing a fixed part closer than 0.15 m: the bound less 5 mm is the claim
    bound = {'distance_m': 0.078, 'robot_part': 'torso_link_b1_0',
             'person_part': 'p/lower_arm_right', 'time_s': 5.8}
    at_bound = cl.check_claims([{**_row('e', 'paper_escape', 0.5, 0.0731),
                                 'fixed_bound': bound}])['b']
    assert at_bound['result'] == 'PASS'
    below = cl.check_claims([{**_row('e', 'paper_escape', 0.5, 0.072),
                              'fixed_bound': bound}])['b']
    assert below['result'] == 'FAIL' and '< 0.073 m' in below['failures'][0]['why']


@pytest.mark.parametrize('stem', ['s01_front_0p3', 's13_hidden_behind_arm'])
def test_fixed_part_bound(stem):
    """The people of s13 reach past the torso column (it turns in place, no joint moves it
    away): the bound is their forearm's least distance from it, checked against the
    capsule distance at that moment; in s01 nobody comes near it."""
    s = load_scenario(ROOT / 'scenarios' / 'suite' / f'{stem}.yaml')
    bound = ev.fixed_part_bound(s)
    model = robot_model(s)
    robot = capsules(model.shapes, model.compute(start_configuration(s, model),
                                                 jacobians=False))
    d = capsule_distances(robot, s.people.capsules(bound['time_s']))
    i = [sh.name for sh in model.shapes].index(bound['robot_part'])
    j = s.people.labels.index(bound['person_part'])
    assert d[i, j] == pytest.approx(bound['distance_m'], abs=1e-9)
    assert bound['robot_part'] == 'torso_link_b1_0'
    if stem == 's13_hidden_behind_arm':
        assert 0.05 < bound['distance_m'] < cl.CLAIM_CLEARANCE
        assert bound['person_part'] == 'technician/lower_arm_right'
    else:
        assert bound['distance_m'] > 0.5


def test_table_cells():
    r = {**_row('a', 'paper', 0.5, -0.0123, collision=True), 'error_after_leave_m': 0.0031,
         'finish_time_s': None, 'productivity': 0.5, 'travel_calm_m': 0.012,
         'max_error_far_m': 0.0205, 'posture_distance_rad': 0.25,
         'limit_margin_after_leave_rad': 0.4, 'joint_limit_fraction_after_leave': 0.021}
    cells = tb.table_rows([r])[0]
    assert cells == ['a', 'paper', '0.5', 'yes 0.40 s (0.40 moving)', '-0.012', '+0.300',
                     'link_7_t/lower_arm_right', '1.00', '-', '1.00', '3.1', '0.0', '-',
                     '0.50', '12.0', '20.5', '0.25', '0.40', '2.1']
    assert len(cells) == len(tb.COLUMNS)
    stop = tb.COLUMNS.index('stop v (m/s)')
    assert tb.table_rows([{**r, 'stop_approach_m_s': 0.1176,
                           'stop_approach_seen_in_time_m_s': 0.0012,
                           'stop_approach_after_stop_time_m_s': 0.0}])[0][stop] == \
        '0.118/0.001/0.000'
    recover = tb.COLUMNS.index('recover (s)')
    assert tb.table_rows([{**r, 'time_to_recover_s': None}])[0][recover] == 'never'
    assert tb.table_rows([{**r, 'leave_time_s': None}])[0][recover] == '-'
    assert tb.table_rows([{**r, 'sensed_at_min_m': None}])[0][5] == '-'
    text = tb.format_table([r, r])
    assert text.splitlines()[0].split()[:2] == ['scenario', 'variant']
    assert len(text.splitlines()) == 4


# filters ------------------------------------------------------------------------------------

def test_filters_select_scenarios_by_stem_or_name():
    scenarios = {f: load_scenario(f) for f in SUITE[:3]}
    assert list(ev.select(scenarios, None)) == SUITE[:3]
    assert list(ev.select(scenarios, [SUITE[1].stem])) == [SUITE[1]]
    assert list(ev.select(scenarios, [scenarios[SUITE[2]].name])) == [SUITE[2]]
    assert list(ev.select(scenarios, ['s0[12]*'])) == SUITE[:2]
    with pytest.raises(ConfigError):
        ev.select(scenarios, ['nothing_like_it'])


def test_bad_arguments_exit_2(tmp_path, capsys):
    assert ev.main([str(SHORT), '--scenario', 'nope', '-o', str(tmp_path)]) == 2
    assert ev.main([str(tmp_path / 'missing.yaml'), '-o', str(tmp_path)]) == 2
    with pytest.raises(SystemExit) as info:
        ev.main(['--variant', 'bogus'])
    assert info.value.code == 2
    assert not (tmp_path / 'eval.json').exists()


# a real run ---------------------------------------------------------------------------------

def _leaving(tmp_path: Path) -> Path:
    """A 5.5 s scenario: the person reaches for the tool at once and walks off (gone ~2.7 s)."""
    doc = load_scenario(SHORT).document
    person = dict(doc['people'][0])
    person.update(speed=1.5, acceleration=2.0,
                  path=[{'x': 1.2, 'y': 0.1, 'pause': 0.5}, {'x': 1.2, 'y': -1.5}])
    person['reach'] = [{'arm': 'right', 'start': 0.1, 'ramp': 0.4, 'duration': 0.3,
                        'target': [0.816, 0.656, 1.337]}]
    path = tmp_path / 'leaving.yaml'
    path.write_text(json.dumps({**doc, 'name': 'leaving', 'duration': 5.5,
                                'people': [person]}), encoding='utf-8')
    return path


def test_eval_writes_table_json_runs_and_plots(tmp_path, capsys):
    scenario = _leaving(tmp_path)
    out = tmp_path / 'out'
    assert ev.main([str(scenario), '-V', 'none', '-V', 'paper', '-o', str(out),
                    '--jobs', '2']) == 0
    printed = capsys.readouterr().out.strip().splitlines()
    report = json.loads(printed[-1])
    assert report == json.loads((out / 'eval.json').read_text())
    assert printed[0].split()[:2] == ['scenario', 'variant']
    assert any(line.startswith('claim (a) SKIPPED') for line in printed)
    assert set(report) >= {'date', 'variants', 'scenarios', 'rows', 'claims', 'plots'}
    assert list(report['variants']) == ['none', 'paper']
    assert report['variants']['none']['avoidance'] is False
    rows = report['rows']
    assert [(r['scenario'], r['variant']) for r in rows] == [('leaving', 'none'),
                                                            ('leaving', 'paper')]
    for r in rows:
        run = json.loads((out / 'runs' / f"leaving__{r['variant']}.json").read_text())
        assert r['min_clearance_m'] == run['min_clearance']['distance_m']
        assert r['collision'] == run['collisions']['any']
        # recovery against the task's own goal (sim/task_metrics.py), the reference's kept
        assert r['time_to_recover_s'] == run['task_return']['time_to_task_s']
        assert r['time_to_recover_reference_s'] == run['recovery']['time_to_recover_s']
        assert r['seen_part'] == run['visibility']['part']
        assert r['productivity'] is not None and 0.0 <= r['productivity'] <= 1.0 + 1e-9
        assert run['avoidance']['links'] is (r['variant'] == 'paper')
        assert r['approach_speed_m_s'] == 1.5
        # the scenario's fixed-part bound, the same in every row (computed once)
        assert r['fixed_bound'] == rows[0]['fixed_bound']
        assert r['fixed_bound']['robot_part'] in ('base_link_0', 'torso_link_b1_0')
        assert r['fixed_bound']['distance_m'] >= r['min_clearance_m'] - 1e-9
        # the person left before 2 s: the error 2 s later is measured, and agrees with
        # the recovery time
        assert r['leave_time_s'] is not None and r['leave_time_s'] + 2.0 <= 5.5
        assert r['error_after_leave_m'] is not None
        if r['time_to_recover_s'] is not None and r['time_to_recover_s'] <= 2.0:
            assert r['error_after_leave_m'] <= 0.005
    assert rows[0]['collision'] and rows[0]['max_position_error_m'] < 1e-6
    assert rows[1]['max_position_error_m'] > 1e-3  # the paper's law gave way
    nominal = json.loads((out / 'runs' / 'leaving__nominal.json').read_text())
    assert nominal['on_task_fraction'] == 1.0  # nobody there: the tool holds p0 throughout
    for name in ('eval_summary.png', 'eval_clearance.png'):
        assert (out / name).stat().st_size > 5000


def test_inline_and_pool_runs_agree(tmp_path):
    """jobs 1 runs in this process; the figures of a run do not depend on where it ran."""
    got = ev.run_all([(str(SHORT), 'paper')], 1, 0.6, log=lambda m: None)[0]
    again = ev.run_one(str(SHORT), 'paper', 0.6)
    keep = ('performance',)
    assert ({k: v for k, v in got['summary'].items() if k not in keep}
            == {k: v for k, v in again['summary'].items() if k not in keep})
    assert got['row']['min_clearance_m'] == again['row']['min_clearance_m']
