"""The deterministic scenario runner: the whole loop in simulated time, faster than real time.

One run of a :class:`~.scenario.Scenario` steps the same core objects the nodes run,
configured from the same profile sections, on a simulated clock:

- cameras (each at its ``rate``, 30 Hz by default): the ray caster renders the robot's URDF
  collision shapes at the current joint state, the people at the capture time t_c and the
  room (sim/depth_render.py) -> Kinect noise and 16UC1 (sim/kinect.py, a seeded Generator
  per camera) -> :func:`~dia10_avoidance.core.perception.depth_projection.depth_image` and
  :class:`DepthProjector` (eq. 23-24; the depth_ingest section) -> :class:`BodyFilter` at
  the joint state of t_c (Steps 1-6; the cloud_filter section; several cameras fused as
  cloud_filter does) -> :meth:`ReactiveController.observe` (controller.obstacles);
- pipeline latency: a frame's obstacles reach the controller at t_c + latency (default one
  camera period, ``pipeline.latency``), and their ``time`` is the capture t_c (fused
  frames: their oldest input's), as in the controller node, which times a cloud by its
  stamp; the summary's ``pipeline.capture_to_command_ms`` is t - t_c at the first cycle
  that uses each frame (p50, p99);
- control (controller.rate_hz, 500 Hz): :meth:`ReactiveController.step` with the joint
  state of this instant -> :class:`JointIntegrator` (theta_dot = u, eq. 1; the mock_robot
  section: velocity limits, watchdog).

Per step the run records t, the tool position p, the reference p_d, e_p, ||e_o||, u, the
joint velocities, the controller status and the clearance between the robot's true capsules
(RobotModel.shapes) and the people's capsules (sim/people.py): a :class:`~.series.Series`.
:func:`~.metrics.summarise` turns it into the result (minimum clearance and when,
collisions, error statistics, time back under the settle threshold after the people leave,
joint-limit margins, peak joint speeds, time to finish the task); ``dia10-scenario --ros``
feeds it a series recorded from the live nodes. The core objects are built as the nodes
build them (:mod:`.core_objects`).

With ``metrics.finish_overrun`` > 0 (dia10-eval sets it) a run whose task has an end and
has not finished by the scenario's duration goes on, with everyone at least
``metrics.leave_clearance`` from the robot, until the task has finished (the reference at
its final target and the errors settled for ``metrics.finish_hold``) or the overrun is
spent, so the finish time is measured rather than cut off; ``overrun_s`` says how far the
run went past the duration.

Everything but the wall-clock figures in ``performance`` is a function of the scenario
file: the same scenario twice gives identical results.
"""

from __future__ import annotations

from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
import math
import time
from typing import Any

import numpy as np

from dia10_avoidance.core.config.schema import ConfigError
from dia10_avoidance.core.control.obstacles import ObstacleSet
from dia10_avoidance.core.control.status import ControllerStatus
from dia10_avoidance.core.model.body import capsules
from dia10_avoidance.core.model.kinematics import RobotModel, quaternion_to_matrix
from dia10_avoidance.core.perception.cloud_fusion import CloudFusion
from dia10_avoidance.core.perception.depth_projection import depth_image
from dia10_avoidance.core.perception.occlusion import filter_with_shadows
from dia10_avoidance.core.perception.seen_volume import Frustum, SeenVolume
from dia10_avoidance.core.safety.ssm import protective_separation

from .clearance import approach_speeds, capsule_distances
from .core_objects import (
    build_body_filter,
    build_controller,
    build_drive,
    build_monitor,
    build_projector,
    robot_model,
    start_configuration,
)
from .depth_render import Capsule, robot_primitives
from .metrics import summarise
from .people import PARTS
from .run_records import StopWatch, contact_split, fill_skipped, percentiles, record_cycle
from .scenario import Scenario
from .series import Series, json_clean
from .task_metrics import on_task_fraction, task_figures
from .visibility import approach_visibility, capsule_visibility

_EPS = 1e-9
CLOSE = 0.35  # m: below this clearance it is evaluated at every control step
SPARSE = 10  # otherwise every SPARSE steps


@dataclass
class CameraLog:
    """What one camera's frames carried through the pipeline (totals over the run)."""

    frames: int = 0
    points_raw: int = 0  # after depth_ingest
    points_out: int = 0  # after cloud_filter
    obstacles: int = 0  # obstacle groups seen by the controller


@dataclass
class RunResult:
    """The outcome of one run: the JSON summary and the series behind it."""

    summary: dict[str, Any]
    series: Series
    cameras: dict[str, CameraLog] = field(default_factory=dict)


@dataclass
class _FramesInFlight:
    """The camera frames of a run in capture order, and those on their way to the
    controller: (arrival time, capture order, the perception job)."""

    captures: list[tuple[float, int]]  # (capture time, camera index), sorted
    next: int = 0
    pending: list[tuple[float, int, Future]] = field(default_factory=list)
    perception_s: float = 0.0  # s of perception work (wall clock)
    waited_s: float = 0.0  # s the loop waited for it

    def submit_due(self, t: float, submit: Any) -> None:
        """Hand the frames whose capture time has come to ``submit(camera, t_c)``, which
        returns (arrival time, job)."""
        while self.next < len(self.captures) and self.captures[self.next][0] <= t + _EPS:
            t_c, i = self.captures[self.next]
            arrival, job = submit(i, t_c)
            self.pending.append((arrival, self.next, job))
            self.next += 1

    def arrived(self, t: float) -> tuple[bool, tuple | None]:
        """(whether a frame arrived by ``t``, the (obstacles, monitor) sets of the newest
        that did)."""
        arrived = [p for p in self.pending if p[0] <= t + _EPS]
        if not arrived:
            return False, None
        self.pending = [p for p in self.pending if p[0] > t + _EPS]
        w = time.perf_counter()
        results = [p[2].result() for p in arrived]
        self.waited_s += time.perf_counter() - w
        self.perception_s += sum(r[1] for r in results)
        newest = max(range(len(arrived)), key=lambda m: (arrived[m][0], arrived[m][1]))
        return True, results[newest][0]

    def finish(self) -> None:
        """Wait for the frames still in flight at the end."""
        for p in self.pending:
            p[2].result()


# the runner ---------------------------------------------------------------------------------

class _FinishWatch:
    """Whether a task with an end has finished by the newest recorded cycle: the reference
    rests at the final target and the errors have stayed under the settle thresholds for
    ``metrics.finish_hold`` (the run's overrun ends there)."""

    def __init__(self, target: np.ndarray, metrics: Any, dt: float) -> None:
        self.target = np.asarray(target, dtype=float)
        self.metrics = metrics
        self.needed = max(1, round(metrics.finish_hold / dt))
        self.count = 0
        self.active = bool(np.isfinite(self.target).all())

    def note(self, series: Series, k: int) -> None:
        if not self.active:
            return
        m = self.metrics
        at_target = float(np.linalg.norm(series.p_d[k] - self.target)) <= 1e-6
        settled = (float(np.linalg.norm(series.e_p[k])) <= m.settle_position
                   and float(series.e_o[k]) <= m.settle_orientation)
        self.count = self.count + 1 if at_target and settled else 0

    @property
    def done(self) -> bool:
        return self.active and self.count >= self.needed


class ScenarioRunner:
    """Steps one scenario in simulated time (see the module docstring)."""

    def __init__(self, scenario: Scenario, model: RobotModel | None = None,
                 perceive: bool = True) -> None:
        self.scenario = scenario
        self.perceive = perceive  # False: no camera frames (the task without people)
        self.model = model or robot_model(scenario)
        self.q = start_configuration(scenario, self.model)
        self.ctrl = build_controller(scenario, self.model)
        # The perception worker gets its own model: a RobotModel holds one Pinocchio Data
        # work area, which two threads must not share.
        self.perception_model = robot_model(scenario)
        self.filter = build_body_filter(scenario, self.perception_model)
        # the monitor's own output out to its range, when the controller takes it
        self.monitor = (build_monitor(scenario, self.perception_model)
                        if self.ctrl.monitor_input else None)
        self.drive = build_drive(scenario, self.model, self.q)
        self.q[self.model.ctrl_q] = self.drive.theta
        self.cameras = scenario.cameras
        self.projectors = [build_projector(scenario, c) for c in self.cameras]
        self.renderers = [c.depth_camera() for c in self.cameras]
        seeds = np.random.SeedSequence(scenario.seed).spawn(len(self.cameras))
        self.rngs = [np.random.default_rng(s) for s in seeds]
        cf = scenario.section('cloud_filter')
        self.fusion = CloudFusion(len(self.cameras), round(cf.fusion_max_age * 1e9))
        self.monitor_fusion = CloudFusion(len(self.cameras), round(cf.fusion_max_age * 1e9))
        # occlusion shadows (core/perception/occlusion.py): the viewpoints are the cameras'
        # poses, the extrinsics depth_ingest is given (cloud_filter.viewpoints in a live cell)
        self.occlusion_depth, self.occlusion_step = cf.occlusion_depth, cf.occlusion_step
        if self.occlusion_depth > 0.0 and len(self.cameras) > 1:
            raise ConfigError('cloud_filter.occlusion_depth', self.occlusion_depth,
                              f'0 with {len(self.cameras)} cameras: occlusion shadows are for '
                              'a single camera (as cloud_filter allows them)')
        self.static = scenario.static_primitives()
        self.people = scenario.people
        # per person capsule: the true clearance (m) of that person when a camera first saw
        # any part of them (NaN: not yet seen), against the monitor's slowing distance for
        # an unknown person and the arm at rest (run_records.StopWatch)
        self._first_seen = np.full(len(self.people.labels) // len(PARTS), np.nan)  # per person
        ssm = scenario.section('controller').ssm
        self.slowing_distance = protective_separation(None, 0.0, ssm).total + ssm.slow_margin
        self._static_depth = [r.render(self.static) for r in self.renderers]
        self.period = 1.0 / scenario.section('controller').rate_hz
        self.logs = {c.name: CameraLog() for c in self.cameras}
        self.frusta = [Frustum(c.model, c.extrinsics, c.noise.min_range, c.noise.max_range)
                       for c in self.cameras]
        if scenario.section('controller').unseen.enabled or self.ctrl.reaches_over:
            # the scenario's own cameras, for the guard and the monitor's reach-over
            self.ctrl.set_seen_volume(SeenVolume.of(self.frusta))
        # per frame: (capture time, camera index, each person capsule's visibility share,
        # each person capsule's true clearance to the robot)
        self.visibility: list[tuple[float, int, np.ndarray, np.ndarray]] = []

    # perception ---------------------------------------------------------------------------
    def capture(self, index: int, t_c: float, q: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray | None]:
        """One frame of camera ``index`` at time t_c with the robot at ``q``, through
        ingest and filter: the obstacle points the controller will get (k x 3, base frame)
        and the monitor's (None without a monitor output).

        Frames of one camera must be captured in time order (the noise generator and the
        fusion state advance with each frame)."""
        cam = self.cameras[index]
        scene = robot_primitives(self.perception_model, q)
        caps = self.people.capsules(t_c)
        scene += [Capsule(tuple(a), tuple(b), float(r))
                  for a, b, r in zip(caps.a, caps.b, caps.radii, strict=True)]
        # The room never moves: its depth is rendered once and merged (np.fmin ignores NaN,
        # so this equals rendering everything together).
        depth = np.fmin(self.renderers[index].render(scene), self._static_depth[index])
        self._record_visibility(index, t_c, q, depth, caps)
        raw = cam.noise.to_16uc1(depth, self.rngs[index])
        image = depth_image(raw.tobytes(), '16UC1', raw.shape[1], raw.shape[0],
                            2 * raw.shape[1])
        points = self.projectors[index].project(image)
        geometry = self.filter.geometry(q)
        if self.occlusion_depth > 0.0:  # as cloud_filter: shadows from this camera's centre
            out = filter_with_shadows(self.filter, points, geometry,
                                      self.projectors[index].extrinsics.position,
                                      self.occlusion_depth, self.occlusion_step).points
        else:
            out = self.filter.apply(points, geometry).points
        if self.fusion.sources > 1:
            others = self.fusion.update(index, round(t_c * 1e9), out)
            if others:
                out = self.filter.apply(np.concatenate([out, *others]), geometry).points
        monitor = None
        if self.monitor is not None:  # as cloud_filter's monitor output
            monitor = self.monitor.apply(points, geometry).points
            if self.monitor_fusion.sources > 1:
                others = self.monitor_fusion.update(index, round(t_c * 1e9), monitor)
                if others:
                    monitor = self.monitor.apply(np.concatenate([monitor, *others]),
                                                 geometry).points
        log = self.logs[cam.name]
        log.frames += 1
        log.points_raw += int(points.shape[0])
        log.points_out += int(out.shape[0])
        return out, monitor

    def _record_visibility(self, index: int, t_c: float, q: np.ndarray, depth: np.ndarray,
                           caps: Any) -> None:
        """The true visibility of each person capsule in this frame (sim/visibility.py)."""
        if not len(caps.radii):
            return
        state = self.perception_model.compute(q, jacobians=False)
        gap = capsule_distances(capsules(self.perception_model.shapes, state), caps).min(axis=0)
        vis = capsule_visibility(self.frusta[index], depth, caps)
        self.visibility.append((t_c, index, vis, gap))
        # each person's first sighting: their least gap in the first frame showing any part
        new = np.isnan(self._first_seen) & (vis.reshape(-1, len(PARTS)) > 0.0).any(axis=1)
        self._first_seen[new] = gap.reshape(-1, len(PARTS)).min(axis=1)[new]

    def _seen_in_time(self) -> np.ndarray:
        """Per person capsule: whether a camera first saw that person farther away than the
        monitor's slowing distance (the arm could slow before it had to stop)."""
        with np.errstate(invalid='ignore'):
            return np.repeat(self._first_seen > self.slowing_distance, len(PARTS))

    def _perceive(self, index: int, t_c: float, q: np.ndarray) -> tuple[tuple, float]:
        w = time.perf_counter()
        pts, monitor_pts = self.capture(index, t_c, q)
        many = self.fusion.sources > 1
        # as the controller node's cloud callbacks do (with the tracker when it is on):
        # timed by the capture (fused: the oldest input's), not the arrival
        obstacles = self.ctrl.observe(pts, self.fusion.oldest_ns * 1e-9 if many else t_c)
        monitor = None
        if monitor_pts is not None:
            monitor = self.ctrl.observe_monitor(
                monitor_pts, self.monitor_fusion.oldest_ns * 1e-9 if many else t_c)
        return (obstacles, monitor), time.perf_counter() - w

    def run(self) -> RunResult:
        """Run the scenario to its end.

        A frame's perception depends only on the joint state at its capture and on earlier
        frames, and its result is needed only at its arrival: it runs in a worker thread
        while the control loop goes on (numpy releases the interpreter lock in the image
        work), and the loop waits for it at the arrival time. The frames of all cameras go
        through the one worker in capture order, so the result does not depend on thread
        timing.
        """
        sc = self.scenario
        model, ctrl, drive = self.model, self.ctrl, self.drive
        dt = self.period
        target, _ = self._final_target()
        overrun = sc.metrics.finish_overrun if np.isfinite(target).all() else 0.0
        steps = math.floor(sc.duration / dt + _EPS) + 1
        limit = math.floor((sc.duration + overrun) / dt + _EPS) + 1
        series = Series.empty(limit, model.n)
        finish = _FinishWatch(target, sc.metrics, dt)
        frames = _FramesInFlight(sorted((float(t_c), i) for i, c in enumerate(self.cameras)
                                        for t_c in c.frame_times(sc.duration + overrun))
                                 if self.perceive else [])
        obstacles: ObstacleSet | None = None
        monitor: ObstacleSet | None = None
        shapes = model.shapes
        evaluated = np.zeros(limit, dtype=bool)
        last_clearance = -math.inf
        stop = StopWatch()
        ages: list[float] = []  # capture to the first command that uses it, s
        wall0 = time.perf_counter()
        with ThreadPoolExecutor(max_workers=1, thread_name_prefix='perception') as worker:
            def submit(i: int, t_c: float) -> tuple[float, Future]:
                arrival = t_c + sc.latency(self.cameras[i])
                return arrival, worker.submit(self._perceive, i, t_c, self.q.copy())

            ran = limit
            for k in range(limit):
                # the overrun: on until the task has finished, while nobody is near
                if k >= steps and (finish.done or last_clearance < sc.metrics.leave_clearance):
                    ran = k
                    break
                t = k * dt
                # 1. cameras whose capture time has come see the robot as it is now
                frames.submit_due(t, submit)
                # 2. the newest frame that has arrived becomes the controller's obstacles
                arrived, newest = frames.arrived(t)
                if arrived:
                    obstacles, monitor = newest
                    ages.append(t - obstacles.time)
                elif not self.perceive:  # nothing to see: an empty, fresh obstacle set
                    obstacles = ObstacleSet.empty(t)
                    monitor = None if self.monitor is None else ObstacleSet.empty(t)
                # 3. control with the joint state of this instant
                theta = drive.theta.copy()
                out = ctrl.step(theta, obstacles, t, t, monitor)
                # 4. record
                record_cycle(series, k, t, theta, drive.velocity, out)
                finish.note(series, k)
                # The true clearance at every step while it is below CLOSE, else every
                # SPARSE steps (in SPARSE * dt = 20 ms nothing in the cell moves CLOSE).
                if last_clearance < CLOSE or k % SPARSE == 0 or k == limit - 1:
                    state = model.compute(self.q, jacobians=False)
                    if out.frame is None:
                        series.p[k] = state.tool_position
                    last_clearance = self._clearance(series, k, capsules(shapes, state), t)
                    evaluated[k] = True
                # 5. the drive executes the command until the next cycle
                stopping = out.status is ControllerStatus.PROTECTIVE_STOP
                before = capsules(shapes, model.compute(self.q, jacobians=False)) \
                    if stopping else None
                drive.command(out.u, t)
                self.q[model.ctrl_q] = drive.step(t + dt, dt)
                if stopping:
                    after = capsules(shapes, model.compute(self.q, jacobians=False))
                    speeds = approach_speeds(before, after, self.people.capsules(t), dt)
                    stop.note(float(speeds.max(initial=0.0)), out.ssm.stopped_for,
                              float(speeds[self._seen_in_time()].max(initial=0.0)))
            frames.finish()
        if ran < limit:
            series, evaluated = series.truncate(ran), evaluated[:ran]
        fill_skipped(series, evaluated)
        wall = time.perf_counter() - wall0
        summary = summarise(series, sc, model, self._final_target())
        summary['overrun_s'] = max(float(series.t[-1]) - sc.duration, 0.0)
        summary.update(task_figures(series, sc, model))
        summary['on_task_fraction'] = on_task_fraction(series, sc)
        summary['visibility'] = approach_visibility(
            self.visibility, summary['min_clearance'], self.people.labels, self.cameras)
        summary['pipeline'] = self._pipeline_summary()
        summary['pipeline']['capture_to_command_ms'] = percentiles(ages)
        summary['protective_stop'] = {
            **stop.summary(dt, sc.section('controller').ssm.stop_time),
            **contact_split(series, dt)}
        summary['performance'] = {
            'wall_s': wall,
            'real_time_factor': float(series.t[-1]) / wall if wall > 0 else math.inf,
            'perception_s': frames.perception_s, 'waited_for_perception_s': frames.waited_s,
            'control_steps': len(series)}
        return RunResult(json_clean(summary), series, dict(self.logs))

    def _pipeline_summary(self) -> dict[str, Any]:
        """Each camera's latency and its mean point counts after ingest and filter."""
        return {
            'latency_s': {c.name: self.scenario.latency(c) for c in self.cameras},
            'cameras': {name: {'frames': log.frames,
                               'points_raw_mean': log.points_raw / max(log.frames, 1),
                               'points_out_mean': log.points_out / max(log.frames, 1)}
                        for name, log in self.logs.items()},
        }

    def _clearance(self, series: Series, k: int, robot, t: float) -> float:
        people = self.people.capsules(t)
        if not len(people.radii):
            return math.inf
        surface = capsule_distances(robot, people)
        i, j = np.unravel_index(int(np.argmin(surface)), surface.shape)
        series.clearance[k] = surface[i, j]
        series.robot_capsule[k], series.person_capsule[k] = int(i), int(j)
        return float(surface[i, j])

    def _final_target(self) -> tuple[np.ndarray, np.ndarray]:
        cfg = self.scenario.section('controller')
        rot = quaternion_to_matrix(cfg.goal_orientation)
        if cfg.reference.mode == 'waypoints' and not cfg.reference.loop:
            return np.array(cfg.reference.waypoints[-3:], dtype=float), rot
        if cfg.reference.mode == 'waypoints':
            return np.full(3, np.nan), rot  # a loop never finishes
        return np.array(cfg.goal_position, dtype=float), rot


def run_scenario(scenario: Scenario) -> RunResult:
    """Run one scenario in simulated time."""
    return ScenarioRunner(scenario).run()


def run_nominal(scenario: Scenario) -> RunResult:
    """The same task without people and cameras (nothing to see): the baseline of the
    productivity ratio (sim/task_metrics.py)."""
    return ScenarioRunner(scenario.variant(people=[]), perceive=False).run()
