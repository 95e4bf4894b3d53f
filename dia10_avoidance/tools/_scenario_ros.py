"""``dia10-scenario --ros``: a scenario through the real nodes over DDS at real time.

Starts sim_camera, depth_ingest, cloud_filter, controller and mock_robot as processes
(``python -m dia10_avoidance.nodes.<node> --ros-args --params-file P``), P being the
scenario's parameters (:meth:`Scenario.params_document`: the profile, its overrides, the
task, avoidance and start configuration) with the sim_camera and depth_ingest sections set
to the scenario's camera, on a private ROS_DOMAIN_ID with LOCALHOST discovery. An in-process
recorder takes joint_states, the controller's status, commands and reference marker, and
sim_camera's ~/scenario_start (the ROS time of scenario time 0). When the joint states reach
the scenario's duration, the nodes are stopped (SIGINT, then SIGTERM/SIGKILL) and the
recording becomes a :class:`~dia10_avoidance.sim.series.Series` on scenario time, whose
summary is computed exactly as for a simulated run, the people evaluated at the stamps.
The controller and mock_robot run their loops under SCHED_FIFO (80, 70, as the sim_cell
profiles) and every node process under the scheduling plan of dia10-demo, where the system
allows it; the run ends with how the loop kept its rate and how fresh its inputs were
(``summary['realtime']``, docs/realtime.md).
"""

from __future__ import annotations

from collections.abc import Sequence
import contextlib
import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time
from typing import Any

import numpy as np

from dia10_avoidance.core.config.schema import ConfigError
from dia10_avoidance.core.config.sections import SECTIONS
from dia10_avoidance.core.control.status import ControllerStatus
from dia10_avoidance.core.model.body import capsules
from dia10_avoidance.core.model.kinematics import quaternion_to_matrix

from ..nodes._fastdds import large_data_env
from ..sim.clearance import capsule_distances
from ..sim.core_objects import robot_model
from ..sim.metrics import orientation_error_norm, summarise
from ..sim.scenario import Scenario, dump_params
from ..sim.series import Series
from ._demo_record import Recording, on_diagnostics
from ._ros_domain import claim_domain

NODES = ('mock_robot', 'sim_camera', 'depth_ingest', 'cloud_filter', 'controller')
PACKAGE = 'dia10_avoidance'


def live_params(scenario: Scenario) -> dict[str, Any]:
    """The params-file document of the live run: the scenario's parameters, sim_camera
    rendering the scenario's people through its camera, depth_ingest calibrated to it."""
    if 'sim_camera' not in SECTIONS:
        raise ConfigError('--ros', True, 'the sim_camera node (not in this installation)')
    if len(scenario.cameras) != 1:
        raise ConfigError('cameras', [c.name for c in scenario.cameras],
                          'exactly one camera for --ros (sim_camera is one Kinect)')
    cam = scenario.cameras[0]
    size = f'{cam.model.width}x{cam.model.height}'
    choices = SECTIONS['sim_camera'].__dataclass_fields__['resolution'].metadata['spec'].choices
    if size not in choices:
        raise ConfigError('cameras[0].width', cam.model.width,
                          f'a sim_camera resolution for --ros: {", ".join(choices)}')
    if not scenario.source:
        raise ConfigError('--ros', scenario.name, 'a scenario read from a file (sim_camera '
                          'reads the people from it)')
    doc = scenario.params_document()
    quat = [float(v) for v in cam.quaternion]
    position = [float(v) for v in cam.extrinsics.position]
    noise = cam.noise
    sim = doc.setdefault('sim_camera', {'ros__parameters': {}})['ros__parameters']
    sim.update({
        'scenario_file': str(Path(scenario.source).resolve()), 'resolution': size,
        'rate_hz': cam.rate, 'camera_position': position, 'camera_quaternion': quat,
        'noise': noise.noise_coefficient > 0 or noise.edge_dropout > 0,
        'noise_coefficient': noise.noise_coefficient, 'edge_dropout': noise.edge_dropout,
        'min_range': noise.min_range, 'max_range': noise.max_range, 'seed': scenario.seed,
        'floor': scenario.room.floor, 'back_wall': scenario.room.back_wall,
        'back_wall_x': scenario.room.back_wall_x})
    ingest = doc.setdefault('depth_ingest', {'ros__parameters': {}})['ros__parameters']
    ingest.update({'camera_position': position, 'camera_quaternion': quat})
    for node, priority in (('controller', 80), ('mock_robot', 70)):  # as config/sim_cell.yaml
        doc.setdefault(node, {'ros__parameters': {}})['ros__parameters'].setdefault(
            'realtime_priority', priority)
    doc.pop('bringup', None)
    return doc


class _Recorder:
    """The in-process rclpy node that records the live run."""

    def __init__(self, joints: Sequence[str], n: int) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import DurabilityPolicy, QoSProfile
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray, Header, Int8
        from visualization_msgs.msg import MarkerArray

        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(args=[], context=self.context)
        self.node = rclpy.create_node('scenario_recorder', context=self.context)
        self.lock = threading.Lock()
        self.joints = list(joints)
        self.n = n
        self.states: list[tuple[int, np.ndarray, np.ndarray]] = []
        self.status: list[tuple[int, int]] = []
        self.commands: list[tuple[int, np.ndarray]] = []
        self.references: list[tuple[int, np.ndarray]] = []
        self.start_ns: int | None = None
        self.timing = Recording()  # the controller status and every node's diagnostics
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        node = self.node
        node.create_subscription(JointState, 'joint_states', self._on_state, 200)
        node.create_subscription(Int8, 'controller/status', self._on_status, latched)
        node.create_subscription(Float64MultiArray, 'forward_velocity_controller/commands',
                                 self._on_command, 200)
        node.create_subscription(MarkerArray, 'controller/markers', self._on_markers, 10)
        node.create_subscription(Header, 'sim_camera/scenario_start', self._on_start, latched)
        node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 50)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(node)
        self.thread = threading.Thread(target=self._spin, name='recorder', daemon=True)
        self.thread.start()

    def _now(self) -> int:
        return self.node.get_clock().now().nanoseconds

    def _spin(self) -> None:
        with contextlib.suppress(Exception):
            while self.context.ok():
                self.executor.spin_once(timeout_sec=0.1)

    def _on_state(self, msg) -> None:
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        index = {name: i for i, name in enumerate(msg.name)}
        try:
            q = np.array([msg.position[index[j]] for j in self.joints], dtype=float)
        except (KeyError, IndexError):
            return
        vel = np.full(len(self.joints), np.nan)
        if len(msg.velocity) == len(msg.name):
            vel = np.array([msg.velocity[index[j]] for j in self.joints], dtype=float)
        with self.lock:
            self.states.append((stamp, q, vel))

    def _on_status(self, msg) -> None:
        now = self._now()
        with self.lock:
            self.status.append((now, int(msg.data)))
        with self.timing.lock:
            self.timing.status.append((now, int(msg.data)))

    def _on_diag(self, msg) -> None:
        on_diagnostics(self.timing, msg, self._now())

    def _on_command(self, msg) -> None:
        u = np.asarray(msg.data, dtype=float)
        if u.shape == (self.n,):
            with self.lock:
                self.commands.append((self._now(), u))

    def _on_markers(self, msg) -> None:
        for m in msg.markers:
            if m.ns == 'reference' and m.action == 0:
                p = m.pose.position
                with self.lock:
                    self.references.append((self._now(), np.array([p.x, p.y, p.z])))

    def _on_start(self, msg) -> None:
        with self.lock:
            self.start_ns = msg.stamp.sec * 1_000_000_000 + msg.stamp.nanosec

    def newest_stamp(self) -> int | None:
        with self.lock:
            return self.states[-1][0] if self.states else None

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.context.try_shutdown()
        self.thread.join(timeout=5.0)
        with contextlib.suppress(Exception):
            self.node.destroy_node()


def run_ros(scenario: Scenario, workdir: Path, log=print,
            startup_timeout: float = 60.0) -> dict[str, Any]:
    """Run ``scenario`` through the live nodes; returns {'summary': ..., 'series': Series}.
    At the end ``log`` says how the 500 Hz loop kept its rate and how fresh its inputs were
    (tools/_live_report.py), and plainly when the machine was too slow."""
    workdir.mkdir(parents=True, exist_ok=True)
    params = workdir / 'params.yaml'
    params.write_text(dump_params(live_params(scenario)), encoding='utf-8')
    domain, lock = claim_domain()
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               PYTHONUNBUFFERED='1', RCUTILS_LOGGING_BUFFERED_STREAM='0')
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    large_data_env(os.environ)  # this process's participant: the tools' localhost profile
    model = robot_model(scenario)
    recorder = _Recorder(scenario.profile.robot.joints, model.n)
    live = _Live(params, env, workdir, startup_timeout)
    try:
        live.run(scenario, recorder, log, domain)
    finally:
        live.stop()
        recorder.close()
        lock.close()
    series = recorded_series(scenario, model, recorder)
    summary = summarise(series, scenario, model, _final_target(scenario))
    summary['mode'] = 'ros'
    summary['recorded'] = {'joint_states': len(recorder.states),
                           'commands': len(recorder.commands),
                           'status': len(recorder.status),
                           'references': len(recorder.references),
                           'exit_codes': {n: p.returncode for n, p in live.procs.items()}}
    summary['realtime'] = _realtime(scenario, recorder, live.cpu)
    for line in summary['realtime']['lines']:
        log(line)
    return {'summary': summary, 'series': series}


def _final_target(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    cfg = scenario.section('controller')
    rot = quaternion_to_matrix(cfg.goal_orientation)
    if cfg.reference.mode == 'waypoints':
        target = (np.array(cfg.reference.waypoints[-3:], dtype=float) if not cfg.reference.loop
                  else np.full(3, np.nan))
    else:
        target = np.array(cfg.goal_position, dtype=float)
    return target, rot


def _realtime(scenario: Scenario, rec: _Recorder, cpu: dict[str, Any]) -> dict[str, Any]:
    """The loop's figures, status shares, rates and CPU shares of the run, and the verdict."""
    from ._demo_summary import format_timing, timing
    from ._live_report import verdict

    if rec.start_ns is None:
        return {'lines': ['  real time: the scenario never started'], 'ok': False}
    with rec.lock:  # every joint state and command arrived by callback: their counts
        rec.timing.counts = {
            'joint_states': [(s[0], i + 1) for i, s in enumerate(rec.states)],
            'commands': [(c[0], i + 1) for i, c in enumerate(rec.commands)]}
    out = timing(rec.timing, rec.start_ns, scenario.duration, scenario.cameras[0].rate)
    out['cpu'] = cpu
    out['verdict'], out['ok'] = verdict(out['controller_loop'],
                                        out['controller_status_share'],
                                        out.get('camera_share'), cpu.get('machine_busy'))
    out['lines'] = ['--ros: how the live run kept real time', *format_timing(out)]
    return out


class _Live:
    """The node processes of a live run: started, watched, stopped; their CPU shares."""

    def __init__(self, params: Path, env: dict[str, str], workdir: Path,
                 startup_timeout: float) -> None:
        from ._live_report import DEFAULT_PLAN, CpuMonitor, parse_plan

        self.params, self.env, self.workdir = params, env, workdir
        self.startup_timeout = startup_timeout
        self.procs: dict[str, subprocess.Popen] = {}
        self.logs: dict[str, Any] = {}
        self.monitor = CpuMonitor(lambda: {n: p.pid for n, p in self.procs.items()
                                           if p.poll() is None} | {'tool': os.getpid()},
                                  plan=parse_plan([], DEFAULT_PLAN))
        self.cpu: dict[str, Any] = {}

    def start(self, node: str) -> None:
        self.logs[node] = open(self.workdir / f'{node}.log', 'wb')  # noqa: SIM115 closed below
        self.procs[node] = subprocess.Popen(
            [sys.executable, '-m', f'{PACKAGE}.nodes.{node}', '--ros-args',
             '--params-file', str(self.params)], env=self.env, stdout=self.logs[node],
            stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True)

    def wait(self, what: str, ready, deadline: float) -> None:
        while not ready():
            _check_alive(self.procs, self.workdir)
            if time.monotonic() > deadline:
                raise RuntimeError(f'{what} not within {self.startup_timeout:g} s (logs in '
                                   f'{self.workdir})')
            time.sleep(0.05)

    def run(self, scenario: Scenario, recorder: _Recorder, log, domain: int) -> None:
        """The pipeline first, then the camera: scenario time starts with sim_camera's first
        frame, and no frame of the script should be lost to nodes still starting."""
        deadline = time.monotonic() + self.startup_timeout
        for node in NODES:
            if node != 'sim_camera':
                self.start(node)
        self.monitor.start()
        log(f'--ros: {", ".join(NODES)} on ROS_DOMAIN_ID {domain}; logs in {self.workdir}')
        graph = recorder.node
        self.wait('the pipeline', lambda: (
            recorder.newest_stamp() is not None and bool(recorder.status)
            and graph.count_subscribers('camera/depth/image_raw') > 0
            and graph.count_subscribers('obstacles/cloud_raw') > 0
            and graph.count_subscribers('obstacles/points') > 0), deadline)
        self.start('sim_camera')
        self.wait('the scenario start from sim_camera', lambda: recorder.start_ns is not None,
                  deadline)
        self.monitor.mark()
        end_ns = recorder.start_ns + int(scenario.duration * 1e9)
        deadline = time.monotonic() + 2.0 * scenario.duration + 30.0
        while (recorder.newest_stamp() or 0) < end_ns:
            _check_alive(self.procs, self.workdir)
            if time.monotonic() > deadline:
                raise RuntimeError('joint states stopped before the end of the scenario')
            time.sleep(0.05)
        # the controller's loop figures: its diagnostics sent after the end
        recorder.timing.wait_diagnostics(time.time_ns(), 3.0)

    def stop(self) -> None:
        self.cpu = self.monitor.stop()
        for proc in self.procs.values():
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGINT)
        for proc in self.procs.values():
            try:
                proc.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(timeout=5.0)
        for f in self.logs.values():
            f.close()


def _check_alive(procs: dict[str, subprocess.Popen], workdir: Path) -> None:
    for name, proc in procs.items():
        if proc.poll() is not None:
            raise RuntimeError(f'node {name} exited with {proc.returncode} (log: '
                               f'{workdir / (name + ".log")})')


def recorded_series(scenario: Scenario, model, rec: _Recorder) -> Series:
    """The recording on scenario time, in the runner's Series form."""
    start = rec.start_ns
    states = [s for s in rec.states if 0 <= s[0] - start <= scenario.duration * 1e9 + 1e6]
    if not states:
        raise RuntimeError('no joint states recorded during the scenario')
    t = np.array([(s[0] - start) * 1e-9 for s in states])
    q_all = np.array([s[1] for s in states])
    vel_all = np.array([s[2] for s in states])
    robot = scenario.profile.robot
    joint_q = model.joint_index(robot.joints)
    ctrl_cols = [list(robot.joints).index(j) for j in robot.controlled_joints]
    n = model.n
    series = Series.empty(len(t), n)
    series.t[:] = t
    series.theta[:] = q_all[:, ctrl_cols]
    series.velocity[:] = vel_all[:, ctrl_cols]
    cfg = scenario.section('controller')
    r_d = quaternion_to_matrix(cfg.goal_orientation)
    refs = rec.references
    ref_t = np.array([(r[0] - start) * 1e-9 for r in refs]) if refs else np.zeros(0)
    ref_p = np.array([r[1] for r in refs]) if refs else np.zeros((0, 3))
    q = model.neutral()
    for k in range(len(t)):
        q[joint_q] = q_all[k]
        state = model.compute(q, jacobians=False)
        series.p[k] = state.tool_position
        if cfg.reference.mode == 'regulation' or ref_t.size == 0:
            p_d = np.array(cfg.goal_position, dtype=float)
        else:
            p_d = np.array([np.interp(t[k], ref_t, ref_p[:, i]) for i in range(3)])
        series.p_d[k] = p_d
        series.e_p[k] = p_d - state.tool_position
        series.e_o[k] = orientation_error_norm(state.tool_rotation, r_d)
        people = scenario.people.capsules(t[k])
        if len(people.radii):
            surface = capsule_distances(capsules(model.shapes, state), people)
            i, j = np.unravel_index(int(np.argmin(surface)), surface.shape)
            series.clearance[k] = surface[i, j]
            series.robot_capsule[k], series.person_capsule[k] = int(i), int(j)
    series.u[:] = _hold(rec.commands, start, t, np.zeros(n))
    codes = _hold([(s, np.array([c])) for s, c in rec.status], start, t,
                  np.array([int(ControllerStatus.OBSTACLE_STALE)]))
    series.status[:] = codes[:, 0].astype(np.int8)
    return series


def _hold(samples: Sequence[tuple[int, np.ndarray]], start: int, t: np.ndarray,
          before: np.ndarray) -> np.ndarray:
    """Zero-order hold of received samples onto the times ``t`` (scenario time)."""
    out = np.tile(before, (len(t), 1)).astype(float)
    if not samples:
        return out
    times = np.array([(s[0] - start) * 1e-9 for s in samples])
    values = np.array([s[1] for s in samples], dtype=float)
    idx = np.searchsorted(times, t, side='right') - 1
    ok = idx >= 0
    out[ok] = values[idx[ok]]
    return out


__all__ = ['NODES', 'claim_domain', 'live_params', 'recorded_series', 'run_ros']
