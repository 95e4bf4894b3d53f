"""Ranges that must fit together across a profile's sections (core/config/ranges.py)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from dia10_avoidance.core.config.controller import ControllerConfig
from dia10_avoidance.core.config.perception import CloudFilterConfig
from dia10_avoidance.core.config.profile import load_profile
from dia10_avoidance.core.config.ranges import (
    check_node_profile,
    check_ranges,
    check_sections,
    params_files,
    slowing_range,
)
from dia10_avoidance.core.config.schema import ConfigError

ROOT = Path(__file__).resolve().parents[3]


def _ssm(**changes) -> ControllerConfig:
    cfg = ControllerConfig()
    return replace(cfg, ssm=replace(cfg.ssm, enabled=True, **changes))


def test_every_shipped_profile_fits_together():
    for path in sorted((ROOT / 'config').glob('*.yaml')):
        check_sections(dict(load_profile(path).sections))


def test_a_field_reaching_farther_than_the_filter_passes_is_refused():
    cf = CloudFilterConfig()
    with pytest.raises(ConfigError, match=r'controller.link_eta_lim.*influence_range'):
        check_ranges(replace(ControllerConfig(), link_eta_lim=0.8), cf)
    with pytest.raises(ConfigError, match=r'controller.ee_rho.*influence_range'):
        check_ranges(replace(ControllerConfig(), ee_rho=0.7), cf)
    check_ranges(replace(ControllerConfig(), ee_rho=0.7, ee_avoidance=False), cf)


def test_a_monitor_range_beyond_its_input_is_refused():
    with pytest.raises(ConfigError, match=r'ssm.monitor_range.*cloud_filter.monitor_range'):
        check_ranges(_ssm(monitor_range=3.5), CloudFilterConfig())
    # without the monitor's own input the monitor sees the fields' cloud only (0.6 m)
    cfg = _ssm()
    cfg = replace(cfg, topics=replace(cfg.topics, monitor=''))
    with pytest.raises(ConfigError, match=r'ssm.monitor_range.*cloud_filter.influence_range'):
        check_ranges(cfg, CloudFilterConfig())
    # the controller waits for a monitor input the filter does not make
    with pytest.raises(ConfigError, match=r'cloud_filter.monitor_range.*topics.monitor'):
        check_ranges(_ssm(), replace(CloudFilterConfig(), monitor_range=0.0))


def test_a_monitor_that_would_first_see_a_person_inside_s_p_is_refused():
    need = slowing_range(_ssm())
    assert need == pytest.approx(1.6 * 0.5 + 0.5 * 0.2 + 0.05 + 0.1 + 0.05 + 0.02 + 0.3)
    check_ranges(_ssm(monitor_range=need + 0.01), CloudFilterConfig())
    with pytest.raises(ConfigError, match=r'ssm.monitor_range.*S_p \+ slow_margin'):
        check_ranges(_ssm(monitor_range=need - 0.01), CloudFilterConfig())


def test_a_node_checks_its_own_section_against_the_other_in_its_params_files(tmp_path):
    argv = ['x', '--ros-args', '--params-file', str(tmp_path / 'a.yaml'), '-p', 'k:=1',
            '--params-file', str(tmp_path / 'b.yaml')]
    assert params_files(argv) == [str(tmp_path / 'a.yaml'), str(tmp_path / 'b.yaml')]
    (tmp_path / 'a.yaml').write_text('cloud_filter:\n  ros__parameters:\n'
                                     '    monitor_range: 1.0\n')
    (tmp_path / 'b.yaml').write_text('controller:\n  ros__parameters:\n'
                                     '    use_sim_time: true\n')
    with pytest.raises(ConfigError, match=r'ssm\.monitor_range'):
        check_node_profile(params_files(argv), 'controller', _ssm())
    check_node_profile(params_files(argv), 'controller', ControllerConfig())  # SSM off
    with pytest.raises(ConfigError, match='link_eta_lim'):
        check_node_profile([str(tmp_path / 'b.yaml')], 'cloud_filter',
                           replace(CloudFilterConfig(), influence_range=0.5))
