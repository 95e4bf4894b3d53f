"""The safety variants of dia10-eval: none, paper, paper_escape, full and full_evade, as
scenario overrides (full: the standard's protective stop; full_evade: the opt-in evasion).

Each variant switches the controller's layers on or off through its parameters (the
controller section, core/config/controller.py) and, for paper_escape, the occlusion
shadows of cloud_filter; :data:`TUNING` holds the values tuned for the suite, each with its
reason (docs/evaluation.md, 'Tuning'). The core laws are never changed here.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from dia10_avoidance.core.config.schema import ConfigError, flatten_mapping, leaves
from dia10_avoidance.core.config.sections import SECTIONS

from ..sim.scenario import Scenario

VARIANT_NAMES = ('none', 'paper', 'paper_escape', 'full', 'full_evade')
# Keeping the task (beyond the paper): the null-space posture objective (posture.py), the
# reaction in proportion to the threat (reaction.py) and the yield kept out of space no camera
# sees (unseen_space.py, the scenario's cameras; the space behind obstacles included, V4), in
# the variants that yield.
TASK_KEEPING: dict[str, Any] = {'posture.enabled': True, 'ee_yield.proportional': True,
                                'unseen.enabled': True, 'unseen.occlusion': True}
# What each variant sets: (avoidance on, controller overrides). The keys are the contract
# with the controller's safety wiring (core/config/controller.py).
VARIANTS: dict[str, tuple[bool, dict[str, Any]]] = {
    'none': (False, {'escape.enabled': False, 'ssm.enabled': False,
                     'ee_yield.enabled': False, 'ee_yield.links': False}),
    'paper': (True, {'escape.enabled': False, 'ssm.enabled': False,
                     'ee_yield.enabled': False, 'ee_yield.links': False}),
    'paper_escape': (True, {'escape.enabled': True, 'ssm.enabled': False,
                            'ee_yield.enabled': True, 'ee_yield.links': True,
                            'obstacles.min_points': 5, **TASK_KEEPING}),
    'full': (True, {'escape.enabled': True, 'ssm.enabled': True, 'ee_yield.enabled': True,
                    'ee_yield.links': True, 'obstacles.min_points': 5,
                    'ssm.evade_in_stop': False, 'ssm.reach_over': True, **TASK_KEEPING}),
    'full_evade': (True, {'escape.enabled': True, 'ssm.enabled': True,
                          'ee_yield.enabled': True, 'ee_yield.links': True,
                          'obstacles.min_points': 5, 'ssm.evade_in_stop': True,
                          **TASK_KEEPING}),
}
# The finish time is measured, not cut off: a run whose task has not finished by the scenario's
# duration, with everyone gone, goes on for up to this long (s; metrics.finish_overrun).
FINISH_OVERRUN = 20.0
# What each variant sets in the cloud_filter section (core/config/perception.py): occlusion
# shadows (core/perception/occlusion.py, docs/perception.md) for paper_escape, in the scenarios
# with one camera (cloud_filter allows them only with one). Not for full: with speed and
# separation monitoring the separation includes the shadows, the evasive stop takes the
# arm farther and the task came back 5.7-8.8 s after the people left instead of 0.0-0.5 s
# (s01, s09, s10; s12 not by the end), and SSM's intrusion distance C is the standard's
# allowance for what reaches in unseen; full is what config/real_cell.yaml ships.
PERCEPTION: dict[str, dict[str, Any]] = {
    'paper_escape': {'occlusion_depth': 0.4},
}
# Parameter values tuned for the suite, per variant (controller keys, dotted). Each entry
# says why (docs/evaluation.md, 'Tuning'); the core laws are never changed here.
TUNING: dict[str, dict[str, Any]] = {
    # o_max 0.4 m (the profiles ship 0.1 m, which dates from Experiment 2 stalling at a
    # joint limit with 0.15 and 0.3 m, before the links' drive and min_points; it finishes
    # with 0.4 m under paper_escape): with the occlusion shadows the offset sat at 0.3 m
    # while a person stood close, and s01 and s12 kept 0.147 and 0.097 m; with 0.4 m, 0.176
    # and 0.208 m.
    # link_speed V of Y3 0.7 m/s (the profiles ship 0.35): the links back away twice as fast
    # from a hand; before the shadows the least clearance grew by 6-15 mm in s01-s05, s08,
    # s10, s13 and contact went in s06; full changed by 2 mm at most. The runs are in
    # docs/evaluation.md ('Tuning'); the profiles keep theirs until a live cell has run these.
    'paper_escape': {'ee_yield.max_offset': 0.4, 'ee_yield.link_speed': 0.7},
    'full': {'ee_yield.max_offset': 0.4, 'ee_yield.link_speed': 0.7},
    'full_evade': {'ee_yield.max_offset': 0.4, 'ee_yield.link_speed': 0.7},
}


def controller_keys() -> set[str]:
    """The dotted parameter names of the controller section (as the override check has)."""
    return {leaf.name for leaf in leaves(SECTIONS['controller'])}


def variant_overrides(name: str, known: set[str] | None = None,
                      tuning: Mapping[str, Mapping[str, Any]] | None = None
                      ) -> tuple[bool, dict[str, Any]]:
    """(avoidance on, controller overrides) of variant ``name``.

    A key the controller does not have yet is left out when the variant switches it off (a
    layer that does not exist is off); a variant that needs it raises ConfigError."""
    if name not in VARIANTS:
        raise ConfigError('--variant', name, 'one of ' + ', '.join(VARIANT_NAMES))
    known = controller_keys() if known is None else known
    avoidance, keys = VARIANTS[name]
    out: dict[str, Any] = {}
    for key, value in {**keys, **dict((tuning if tuning is not None else TUNING)
                                      .get(name, {}))}.items():
        if key in known:
            out[key] = value
        elif value is not False:
            raise ConfigError(f'controller.{key}', value,
                              f'a controller parameter (variant {name!r} needs the safety '
                              'layer wired into the controller: controller.escape, .ssm)')
    return avoidance, out


def apply_variant(scenario: Scenario, name: str, duration: float | None = None,
                  tuning: Mapping[str, Mapping[str, Any]] | None = None) -> Scenario:
    """The scenario under variant ``name``: its own overrides, then the variant's."""
    avoidance, keys = variant_overrides(name, tuning=tuning)
    overrides = {k: dict(v) if isinstance(v, Mapping) else v
                 for k, v in dict(scenario.document.get('overrides') or {}).items()}
    controller = flatten_mapping(dict(overrides.get('controller') or {}))
    controller.update(keys)
    overrides['controller'] = controller
    if PERCEPTION.get(name) and len(scenario.cameras) == 1:  # shadows: one camera only
        overrides['cloud_filter'] = {**dict(overrides.get('cloud_filter') or {}),
                                     **PERCEPTION[name]}
    changes: dict[str, Any] = {'avoidance': avoidance, 'overrides': overrides}
    metrics = dict(scenario.document.get('metrics') or {})
    if duration is not None:  # a quick check: the run ends at that duration
        changes['duration'] = duration
        metrics['finish_overrun'] = 0.0
    else:
        metrics.setdefault('finish_overrun', FINISH_OVERRUN)
    changes['metrics'] = metrics
    return scenario.variant(**changes)


def approach_speed(scenario: Scenario) -> float:
    """The scenario's approach speed: the largest walking speed of its people (m/s)."""
    return max((p.motion.speed for p in scenario.people.people), default=0.0)
