"""Scenario files: the robot task, people, cameras, avoidance, profile, duration and seed.

A scenario (YAML, docs/scenarios.md) describes one run of the cell. :func:`load_scenario`
reads and validates it into a frozen :class:`Scenario`; every rejection is a
:class:`~dia10_avoidance.core.config.schema.ConfigError` naming the key (``task.waypoints[2]``,
``cameras[0].rate``, ``people[1].path[0].pause``, ``overrides.controller.kp``).

The parameters come from a profile (``profile``, default ``config/dia10.yaml``, the
ros2 params file the nodes read) with ``overrides`` applied, and the scenario's ``task``,
``avoidance`` and ``start_configuration`` written into the sections they belong to
(controller, ``/**`` robot): the scenario runner (:mod:`.runner`) and the live nodes
(``dia10-scenario --ros``, :meth:`Scenario.params_document`) are configured from one and
the same set of parameters.

The parts live beside it: the task and the avoidance layers in :mod:`.scenario_task`, the
cameras in :mod:`.scenario_cameras`, the profile, the overrides and the params-file output
in :mod:`.scenario_params`, the people in :mod:`.people_description`.

Pure: no ROS, no clock; ``t`` is scenario time (s from 0).
"""
from __future__ import annotations

from collections.abc import Mapping
import copy
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from dia10_avoidance.core.config.profile import Profile, profile_from_params
from dia10_avoidance.core.config.resources import resolve
from dia10_avoidance.core.config.schema import ConfigError, build, param
from dia10_avoidance.core.config.sections import SECTIONS

from .depth_render import Primitive, room
from .people import Crowd
from .people_description import crowd_from_list
from .scenario_cameras import CameraSpec, cameras_from_list
from .scenario_params import WILDCARD, apply_overrides, dump_params, group, nest, profile_params
from .scenario_task import Avoidance, TaskDescription, apply_task, avoidance_from, task_values

DEFAULT_PROFILE = 'package://dia10_avoidance/config/dia10.yaml'
TOP_KEYS = ('name', 'description', 'duration', 'seed', 'profile', 'overrides',
            'start_configuration', 'task', 'avoidance', 'people', 'cameras', 'room',
            'pipeline', 'metrics')


# schemas of the scenario's own parts ----------------------------------------------------

@dataclass(frozen=True)
class Settings:
    """The scalar top-level settings of a scenario."""

    name: str = param('scenario', 'label of the scenario (results and plots carry it)')
    description: str = param('', 'free text')
    duration: float = param(20.0, 'simulated time the run lasts', low=0.0, low_open=True,
                            high=3600.0, unit='s')
    seed: int = param(0, 'seed of every random draw (Kinect noise): same seed, same run',
                      low=0, high=2**32 - 1)
    profile: str = param(DEFAULT_PROFILE, 'params-file profile the parameters come from '
                         '(package:// URI, or a path relative to the scenario file)')


@dataclass(frozen=True)
class RoomDescription:
    """The static background the cameras see."""

    floor: bool = param(True, 'the floor plane z = 0')
    back_wall: bool = param(True, 'a wall x = back_wall_x behind the robot')
    back_wall_x: float = param(-1.5, 'position of the back wall', low=-50.0, high=50.0,
                               unit='m')


@dataclass(frozen=True)
class PipelineDescription:
    """How the perception pipeline's timing is modelled by the runner."""

    latency: float = param(
        -1.0, "time from a frame's capture to its obstacles reaching the controller "
        '(< 0: one camera period)', low=-1.0, high=5.0, unit='s')


@dataclass(frozen=True)
class MetricsDescription:
    """Thresholds of the result's figures."""

    settle_position: float = param(0.005, 'position error counted as back on the task',
                                   low=0.0, low_open=True, high=1.0, unit='m')
    settle_orientation: float = param(0.01, '||e_o|| counted as back on the task', low=0.0,
                                      low_open=True, high=1.0)
    leave_clearance: float = param(
        0.6, 'the people have left once the true clearance stays above this (the range of '
        'influence eta_lim = rho)', low=0.0, low_open=True, high=10.0, unit='m')
    finish_overrun: float = param(
        0.0, 'a task with an end (a goal, way-points without a loop) that has not finished '
        'by the duration, with nobody within leave_clearance of the robot: the run goes on, '
        'the people where their paths left them, until it has (settled for finish_hold) or '
        'for at most this long; 0: the run ends at the duration (dia10-eval sets 20 s)',
        low=0.0, high=600.0, unit='s')
    finish_hold: float = param(
        0.5, 'the overrun ends once the reference rests at the final target and the errors '
        'have stayed under settle_position and settle_orientation this long', low=0.0,
        low_open=True, high=10.0, unit='s')


# the scenario -----------------------------------------------------------------------------

@dataclass(frozen=True)
class Scenario:
    """A validated scenario: settings, the parameter profile, people, cameras, room."""

    settings: Settings
    task: TaskDescription
    avoidance: Avoidance
    profile: Profile  # validated, with overrides, task and avoidance applied
    params: Mapping[str, Mapping[str, Any]]  # the same as flat params ({'**': robot.*})
    people: Crowd
    cameras: tuple[CameraSpec, ...]
    room: RoomDescription
    pipeline: PipelineDescription
    metrics: MetricsDescription
    document: Mapping[str, Any]  # the scenario as read (for variants)
    source: str  # the file it came from ('' for a document)

    @property
    def name(self) -> str:
        return self.settings.name

    @property
    def duration(self) -> float:
        return self.settings.duration

    @property
    def seed(self) -> int:
        return self.settings.seed

    def section(self, node: str) -> Any:
        """A node's validated section of the profile (defaults when the profile has none)."""
        got = self.profile.sections.get(node)
        return got if got is not None else build(SECTIONS[node], {}, node)

    def latency(self, camera: CameraSpec) -> float:
        """Capture-to-controller delay of a camera's frames (s)."""
        lat = self.pipeline.latency
        return camera.period if lat < 0 else lat

    def static_primitives(self) -> list[Primitive]:
        """The room the cameras see besides the robot and the people."""
        return room(self.room.floor, self.room.back_wall_x if self.room.back_wall else None)

    def params_document(self) -> dict[str, Any]:
        """The parameters as a ros2 params-file document (``--params-file``), so live nodes
        run with exactly the scenario's parameters."""
        out: dict[str, Any] = {}
        for node, flat in self.params.items():
            key = '/**' if node == WILDCARD else node
            out[key] = {'ros__parameters': nest(flat)}
        return out

    def write_params_file(self, path: str | Path) -> Path:
        path = Path(path)
        path.write_text(dump_params(self.params_document()), encoding='utf-8')
        return path

    def variant(self, **changes: Any) -> Scenario:
        """The same scenario with top-level keys replaced (e.g. ``avoidance=False``,
        ``duration=5.0``), validated again."""
        doc = copy.deepcopy(dict(self.document))
        doc.update(changes)
        return scenario_from_dict(doc, self.source)


def load_scenario(path: str | Path, check: bool = False) -> Scenario:
    """Read and validate a scenario file (a path or a package:// URI). ``check``: also warn
    (ScenarioWarning) when its people are not physically plausible
    (:mod:`.scenario_plausibility`: a body through the robot, a reach closing faster than
    the walking speed, someone still near at the end; it samples the whole run, about a
    second, so the tools that run a scenario ask for it and the tests do not)."""
    try:
        resolved = resolve(path)
    except FileNotFoundError as exc:
        raise ConfigError('<scenario>', str(path), f'an existing scenario file ({exc})') \
            from None
    try:
        doc = yaml.safe_load(resolved.read_text(encoding='utf-8'))
    except yaml.YAMLError as exc:
        raise ConfigError('<scenario>', str(resolved), f'valid YAML ({exc})') from None
    scenario = scenario_from_dict(doc, str(resolved))
    if check:
        from .scenario_plausibility import warn  # (it imports this module)

        warn(scenario)
    return scenario


def scenario_from_dict(doc: Any, source: str = '') -> Scenario:
    """Validate a scenario document; ``source`` (its file) anchors a relative profile path."""
    if not isinstance(doc, Mapping):
        raise ConfigError('<scenario>', doc, 'a mapping of scenario keys: ' + ', '.join(TOP_KEYS))
    unknown = sorted(str(k) for k in doc if k not in TOP_KEYS)
    if unknown:
        raise ConfigError(unknown[0], doc[unknown[0]], 'unknown key; known: '
                          + ', '.join(TOP_KEYS))
    settings = build(Settings, {k: doc[k] for k in ('name', 'description', 'duration', 'seed',
                                                    'profile') if doc.get(k) is not None})
    task = build(TaskDescription, task_values(doc.get('task')), 'task')
    avoidance = avoidance_from(doc.get('avoidance', True))
    params = profile_params(settings.profile, source)
    apply_overrides(params, doc.get('overrides'))
    apply_task(params, task, avoidance, doc.get('start_configuration'))
    try:
        profile = profile_from_params(params, settings.profile)
    except ConfigError as exc:
        raise ConfigError(exc.name, exc.value, exc.allowed + " (after the scenario's "
                          'overrides, task, avoidance and start_configuration)') from None
    ingest = profile.sections.get('depth_ingest') or build(SECTIONS['depth_ingest'], {},
                                                          'depth_ingest')
    cameras = cameras_from_list(doc.get('cameras'), ingest)
    people = crowd_from_list(doc.get('people'))
    room_desc = build(RoomDescription, group(doc.get('room'), 'room'), 'room')
    pipeline = build(PipelineDescription, group(doc.get('pipeline'), 'pipeline'), 'pipeline')
    metrics = build(MetricsDescription, group(doc.get('metrics'), 'metrics'), 'metrics')
    return Scenario(settings, task, avoidance, profile, params, people, cameras, room_desc,
                    pipeline, metrics, copy.deepcopy(dict(doc)), source)
