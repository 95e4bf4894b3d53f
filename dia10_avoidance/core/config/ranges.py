"""Ranges that must fit together across the sections of a profile.

cloud_filter passes what the controller can feel: its ``obstacles/points`` keep the points
within ``influence_range`` of the padded body, its monitor output those within
``monitor_range`` (core/perception/monitor_cloud.py). A field or a monitor that reaches
farther than its input sees nothing there, silently. :func:`check_ranges` refuses such a
profile, naming the parameters:

- a field reaching farther than the filter passes: ``controller.link_eta_lim`` (eq. 16-17,
  with ``link_avoidance``) or ``controller.ee_rho`` (eq. 19, with ``ee_avoidance``) above
  ``cloud_filter.influence_range``;
- the monitor's input: with the controller's ``topics.monitor`` set and SSM or escape on, the
  controller waits for it, so ``cloud_filter.monitor_range`` must be > 0; without it the
  monitor sees the fields' points only;
- a monitor range beyond its input: ``controller.ssm.monitor_range`` above that input's
  range (``cloud_filter.monitor_range``, or ``influence_range`` without a monitor input);
- a monitor too short for its own law: ``ssm.monitor_range`` below S_p + ``slow_margin`` at
  the unknown person speed and the robot at ``limits.max_tool_speed`` (S1-S5), where a
  person first seen is already inside S_p and the first reaction is a stop, never a slowing.

Called by the controller and cloud_filter nodes at start-up (with their profile file) and by
dia10-bringup before it starts anything; the scenario runner checks its sections too.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from dia10_avoidance.core.config.controller import ControllerConfig
from dia10_avoidance.core.config.perception import CloudFilterConfig
from dia10_avoidance.core.config.schema import ConfigError


def monitor_input(controller: ControllerConfig) -> bool:
    """Whether the controller takes the monitor's own input (``topics.monitor``): when it
    is set and the monitor runs. The escape alone tracks the fields' points: the longer
    range would cost the controller's process about a tenth of a core at 30 Hz for
    velocities the escape uses only within the fields' range."""
    return bool(controller.topics.monitor) and controller.ssm.enabled


def slowing_range(controller: ControllerConfig) -> float:
    """S_p + slow_margin (m) at the unknown person speed and the robot at its tool speed
    limit: where slowing starts for a person of unknown speed (S1-S6)."""
    from dia10_avoidance.core.safety.ssm import protective_separation

    ssm = controller.ssm
    return protective_separation(None, controller.limits.max_tool_speed, ssm).total \
        + ssm.slow_margin


def check_ranges(controller: ControllerConfig, cloud_filter: CloudFilterConfig) -> None:
    """Raise ConfigError naming the first pair of parameters that do not fit together (the
    module docstring)."""
    reach = cloud_filter.influence_range
    for on, name, value in ((controller.link_avoidance, 'link_eta_lim',
                             controller.link_eta_lim),
                            (controller.ee_avoidance, 'ee_rho', controller.ee_rho)):
        if on and value > reach:
            raise ConfigError(f'controller.{name}', value,
                              f'at most cloud_filter.influence_range ({reach:g} m): the '
                              'filter drops the points beyond it')
    ssm = controller.ssm
    if monitor_input(controller):
        if cloud_filter.monitor_range <= 0.0:
            raise ConfigError('cloud_filter.monitor_range', cloud_filter.monitor_range,
                              "> 0: the controller waits for the monitor's input on "
                              f'topics.monitor ({controller.topics.monitor!r}; empty: none)')
        source, reach = 'cloud_filter.monitor_range', cloud_filter.monitor_range
    else:
        source = 'cloud_filter.influence_range'
    if not ssm.enabled:
        return
    if ssm.monitor_range > reach:
        raise ConfigError('controller.ssm.monitor_range', ssm.monitor_range,
                          f'at most {source} ({reach:g} m), its input')
    need = slowing_range(controller)
    if ssm.monitor_range < need:
        raise ConfigError('controller.ssm.monitor_range', ssm.monitor_range,
                          f'at least S_p + slow_margin = {need:.3f} m (unknown person speed '
                          f'{ssm.unknown_person_speed:g} m/s, robot at limits.max_tool_speed '
                          f'{controller.limits.max_tool_speed:g} m/s): a person must be seen '
                          'before they are inside S_p')


def check_sections(sections: dict[str, Any]) -> None:
    """:func:`check_ranges` on a profile's built sections (defaults for a missing one)."""
    check_ranges(sections.get('controller') or ControllerConfig(),
                 sections.get('cloud_filter') or CloudFilterConfig())


def params_files(argv: Sequence[str]) -> list[str]:
    """The ``--params-file`` arguments of a node's command line, in order."""
    return [argv[k + 1] for k in range(len(argv) - 1) if argv[k] == '--params-file']


def check_node_profile(files: Sequence[str], node: str, own: Any) -> None:
    """At a node's start-up: :func:`check_ranges` with its own section ``own`` (as declared,
    overrides included) and the other one from its params files (later files win; defaults
    when absent)."""
    from dia10_avoidance.core.config.profile import ROS_BUILTINS, read_params_file
    from dia10_avoidance.core.config.schema import build
    from dia10_avoidance.core.config.sections import SECTIONS

    other = 'cloud_filter' if node == 'controller' else 'controller'
    flat: dict[str, Any] = {}
    for path in files:
        for name, values in read_params_file(path).items():
            if name == other:
                flat.update({k: v for k, v in values.items()
                             if not k.startswith(('robot.', 'inputs.')) and k not in ROS_BUILTINS})
    sections = {node: own, other: build(SECTIONS[other], flat, other)}
    check_sections(sections)
