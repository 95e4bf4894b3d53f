"""controller: compute time per control cycle and the 500 Hz loop timing of the node.

Compute time at 0 / 1k / 5k / 20k obstacle points; the loop of the real node, alone and
with a CPU load in other processes.

compute_ms.<points>: one ReactiveController.step (the profile's joints and control spheres,
a synthetic person of that many points near the robot's tool, re-indexed at 30 Hz as the node
does in its callback) plus publishing the command with rclpy (compute_cpu_ms: the same as
the thread's CPU time, which other processes' load does not inflate; the collector's
generations frozen after the controller is built, as the node does); index_ms: grouping and
indexing one cloud (the callback's share, not in the loop). period_error_ms, late_cycles
(woke > 1 ms after the deadline), loop_compute_ms: the controller node itself, in this
process, for --duration seconds, closed around mock_robot (its own process) with a cloud
feeder process publishing --loop-points points at 30 Hz. ``loaded``: the same with
--load-processes busy processes. Loopback only (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) on
a private ROS_DOMAIN_ID.

Scheduling: the node's ``realtime_priority`` (--realtime-priority, default 50) applies
to the loop runs (SCHED_FIFO for the control thread, one below for its callbacks) and to the
compute sweep's thread, as the loop runs; ``scheduling`` and ``compute_scheduling`` in the
JSON say what the system granted. cloud_handover_ms: from a cloud's callback to its obstacle
set handed to the loop (the indexing waits for the loop's cycles, nodes/controller.py).
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import os
from pathlib import Path
import subprocess
import sys
import threading
import time

import numpy as np

from dia10_avoidance.core.config.profile import load_profile
from dia10_avoidance.core.config.resources import resolve
from dia10_avoidance.core.control.controller import ReactiveController
from dia10_avoidance.core.control.loop_timing import loop_timing, percentiles
from dia10_avoidance.core.control.obstacles import ObstacleSet
from dia10_avoidance.core.model.control_points import ControlPoints
from dia10_avoidance.core.model.loading import load_robot

from ..nodes._fastdds import large_data_env
from ._processes import ProcessGroup

POINT_COUNTS = (0, 1000, 5000, 20000)
DEFAULT_PROFILE = 'package://dia10_avoidance/config/dia10.yaml'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--profile', default=DEFAULT_PROFILE, help='params-file profile')
    parser.add_argument('--cycles', type=int, default=3000,
                        help='control cycles timed per point count (default 3000)')
    parser.add_argument('--points', type=int, nargs='+', default=list(POINT_COUNTS),
                        help='obstacle point counts (default 0 1000 5000 20000)')
    parser.add_argument('--duration', type=float, default=30.0,
                        help='seconds of the 500 Hz node loop per run (default 30)')
    parser.add_argument('--loop-points', type=int, default=5000,
                        help='points of the cloud fed to the node at 30 Hz (default 5000)')
    parser.add_argument('--load-processes', type=int, default=os.cpu_count() or 2,
                        help='busy processes of the loaded run (default: one per CPU)')
    parser.add_argument('--no-loaded', action='store_true', help='skip the loaded run')
    parser.add_argument('--realtime-priority', type=int, default=50,
                        help="the node's realtime_priority parameter for the loop runs "
                        '(SCHED_FIFO priority of its control thread, its callbacks one '
                        'below; default 50, as config/real_cell.yaml asks on a robot PC; '
                        "0: normal scheduling; -1: the profile's value). Where the system "
                        'refuses it the runs go on with normal scheduling and the JSON says so')
    parser.add_argument('--no-compute', action='store_true',
                        help='skip the compute sweep (loop timing only)')


# a synthetic person near the robot's tool ---------------------------------------------------
P0 = np.array([0.816, 0.656, 1.337])  # the DIA10's tool at its start: the person's layout


def _capsule_surface(a, b, radius, count, rng) -> np.ndarray:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    axis = b - a
    length = float(np.linalg.norm(axis))
    u = axis / length
    ref = np.array([1.0, 0, 0]) if abs(u[0]) < 0.9 else np.array([0, 1.0, 0])
    e1 = np.cross(u, ref)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(u, e1)
    t = rng.uniform(-radius, length + radius, count)
    phi = rng.uniform(0, 2 * np.pi, count)
    r = np.where((t >= 0) & (t <= length), radius,
                 np.sqrt(np.maximum(radius**2 - np.minimum(t, length - t) ** 2, 0.0)))
    return (a + np.clip(t, 0, length)[:, None] * u + r[:, None] * np.cos(phi)[:, None] * e1
            + r[:, None] * np.sin(phi)[:, None] * e2)


def tool_offset(profile) -> np.ndarray:
    """Where the synthetic person is moved to for this robot: the tool at the start
    configuration minus the DIA10's p0 (the person keeps its place relative to the tool)."""
    robot, q = _model(profile)
    return robot.tool_pose(q)[0] - P0


def person_cloud(count: int, seed: int = 0, offset: np.ndarray | None = None) -> np.ndarray:
    """``count`` points on a person standing in front of the arm, reaching toward the tool
    (torso 0.26 m, hand 0.15 m from the tool; laid out at the DIA10's p0, moved by
    ``offset``)."""
    if count <= 0:
        return np.zeros((0, 3))
    rng = np.random.default_rng(seed)
    parts = [((1.25, 0.60, 0.90), (1.25, 0.60, 1.50), 0.17, 0.55),  # torso
             ((1.25, 0.60, 1.62), (1.25, 0.60, 1.68), 0.10, 0.10),  # head
             ((1.15, 0.45, 1.42), (0.97, 0.55, 1.30), 0.05, 0.20),  # reaching arm
             ((1.22, 0.78, 1.42), (1.20, 0.82, 1.05), 0.05, 0.15)]  # other arm
    sizes = [round(share * count) for *_, share in parts]
    sizes[0] += count - sum(sizes)
    pts = np.vstack([_capsule_surface(a, b, r, n, rng)
                     for (a, b, r, _), n in zip(parts, sizes, strict=True)])
    return pts + (np.zeros(3) if offset is None else offset)


# compute time per cycle ---------------------------------------------------------------------
def _model(profile):
    robot_cfg = profile.robot
    robot = load_robot(robot_cfg)
    q = robot.neutral()
    q[robot.joint_index(robot_cfg.joints)] = robot_cfg.start_configuration
    return robot, q


def compute_sweep(profile, counts, cycles: int, node) -> tuple[dict, dict]:
    import array

    from std_msgs.msg import Float64MultiArray

    pub = node.create_publisher(Float64MultiArray, 'bench/commands', 1)
    msg = Float64MultiArray()  # published as the node does (nodes/controller.py _cycle)
    robot, q0 = _model(profile)
    near_tool = robot.tool_pose(q0)[0] - P0
    cfg = profile['controller']
    period = 1.0 / cfg.rate_hz
    frame_every = max(1, round(cfg.rate_hz / 30.0))
    compute, compute_cpu, index = {}, {}, {}
    for count in counts:
        ctrl = ReactiveController(robot, cfg, profile.robot.sphere_spacing, q0)
        # As the node does before its loop starts (nodes/controller.py): what exists now
        # lives on, out of the cyclic collector's full passes (100 ms at 130k objects).
        gc.freeze()
        theta = robot.controlled(q0)
        times, builds, cpu = [], [], []
        obstacles = None
        for k in range(cycles + 50):
            t = k * period
            if k % frame_every == 0:
                # The person sways a little so the arm keeps reacting.
                sway = np.array([0.03 * np.sin(2 * np.pi * 0.5 * t), 0.0, 0.0])
                cloud = person_cloud(count, seed=k, offset=near_tool + sway)
                b0 = time.perf_counter()
                obstacles = ObstacleSet.build(cloud, t, cfg.obstacles.cluster_tolerance,
                                              cfg.obstacles.max_obstacles)
                builds.append(time.perf_counter() - b0)
            c0 = time.thread_time()
            t0 = time.perf_counter()
            out = ctrl.step(theta, obstacles, t)
            msg.data = array.array('d', out.u.tobytes())
            pub.publish(msg)
            elapsed = time.perf_counter() - t0
            if k >= 50:  # warm-up
                times.append(elapsed * 1e3)
                cpu.append((time.thread_time() - c0) * 1e3)
            theta = theta + out.u * period
        compute[str(count)] = _ms(percentiles(times, 'x'))
        # CPU time of the thread: what the cycle costs without the other processes' share.
        compute_cpu[str(count)] = _ms(percentiles(cpu, 'x'))
        index[str(count)] = _ms(percentiles(np.array(builds) * 1e3, 'x'))
        print(f'  compute {count:6d} points: p50 {compute[str(count)]["p50"]:.3f} ms, '
              f'p99 {compute[str(count)]["p99"]:.3f} ms, max {compute[str(count)]["max"]:.3f}'
              f' ms (CPU p50 {compute_cpu[str(count)]["p50"]:.3f}, p99 '
              f'{compute_cpu[str(count)]["p99"]:.3f} ms); index p50 '
              f'{index[str(count)]["p50"]:.2f} ms', flush=True)
    node.destroy_publisher(pub)
    return compute, compute_cpu, index


def _ms(p: dict[str, float]) -> dict[str, float]:
    return {k.rsplit('_', 1)[1]: v for k, v in p.items()}


# the node's loop ----------------------------------------------------------------------------
def loop_run(profile_path: str, duration: float, points: int, env: dict) -> dict:
    with ProcessGroup() as group:
        group.start('mock_robot', [sys.executable, '-m', 'dia10_avoidance.nodes.mock_robot',
                                   '--ros-args', '--params-file', profile_path], env,
                    stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        profile = load_profile(profile_path)
        feed = [str(points), *(f'{v:.6f}' for v in tool_offset(profile)),
                profile.robot.base_frame]
        group.start('cloud_feed', [sys.executable, '-m', __name__, '--feed', *feed], env,
                    stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        periods, compute, lateness, statuses, handover, realtime = _node_loop(duration)
    result = loop_timing(periods, lateness, 1e3 / profile_rate(profile_path))
    out = {'period_error_ms': {k: result[f'period_error_ms_{k}'] for k in ('p50', 'p99', 'max')},
           'late_cycles': int(result['late_cycles']), 'cycles': len(lateness),
           'loop_compute_ms': _ms(percentiles(compute, 'x')),
           'period_ms': _ms(percentiles(periods, 'x')), 'status_at_end': statuses,
           'cloud_handover_ms': _ms(percentiles(handover, 'x')), 'scheduling': realtime}
    print(f'  loop {duration:g} s: period error p50 {out["period_error_ms"]["p50"]:.3f} ms, '
          f'p99 {out["period_error_ms"]["p99"]:.3f} ms, max {out["period_error_ms"]["max"]:.2f}'
          f' ms; late (> 1 ms) {out["late_cycles"]} of {out["cycles"]}; compute in loop p99 '
          f'{out["loop_compute_ms"]["p99"]:.3f} ms; cloud hand-over p50 '
          f'{out["cloud_handover_ms"]["p50"]:.1f} ms, max {out["cloud_handover_ms"]["max"]:.1f}'
          f' ms; scheduling {realtime}', flush=True)
    return out


def _node_loop(duration: float) -> tuple:
    """The controller node in this process for ``duration`` once it has both inputs."""
    from rclpy.executors import SingleThreadedExecutor

    from ..nodes._realtime import LoopStats
    from ..nodes.controller import Controller

    node = Controller()
    executor = SingleThreadedExecutor(context=node.context)  # as the node's main() runs it
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        deadline = time.monotonic() + 30.0  # wait for both inputs
        while time.monotonic() < deadline:
            out = node._last_out
            if out is not None and out.frame is not None and node._obstacles is not None:
                break
            time.sleep(0.05)
        else:
            raise RuntimeError('the controller got no joint states or clouds in 30 s')
        node.loop.stats = LoopStats(int(duration * node.cfg.rate_hz) + 10)
        time.sleep(duration)
        periods, compute, lateness = node.loop.stats.samples()
        realtime = {'loop': node.loop.realtime_error or
                    ('SCHED_FIFO' if node.loop.realtime_active else 'off'),
                    'callbacks': node._callbacks_realtime or 'off'}
        return (periods, compute, lateness, node._last_out.status.name, list(node.cloud_ms),
                realtime)
    finally:
        node.loop.stop()
        executor.shutdown(timeout_sec=1.0)
        spinner.join(5.0)  # no callback may still run (and publish) while the node goes
        node.close()
        node.destroy_node()


def profile_rate(path: str) -> float:
    return load_profile(path)['controller'].rate_hz


@contextlib.contextmanager
def loop_scheduling(priority: int):
    """The calling thread under SCHED_FIFO ``priority`` (as the node's loop runs) while
    inside; yields what it got ('SCHED_FIFO', 'off' or why it was refused)."""
    from ..nodes._realtime import enter_realtime

    if priority <= 0:
        yield 'off'
        return
    error = enter_realtime(priority)
    try:
        yield error or 'SCHED_FIFO'
    finally:
        if error is None:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


@contextlib.contextmanager
def cpu_load(processes: int):
    """``processes`` busy loops in their own processes (stopped on every exit path)."""
    with ProcessGroup(shutdown_timeout=2.0) as group:
        for k in range(processes):
            group.start(f'load{k}', [sys.executable, '-c', 'while True: pass'])
        yield


def _sweep_and_loop(args, profile, profile_path: str, priority: int, bench_node,
                    env: dict) -> dict:
    """The compute sweep (unless --no-compute) and the node's loop, once."""
    out: dict = {}
    if not args.no_compute:
        with loop_scheduling(priority) as out['compute_scheduling']:
            out['compute_ms'], out['compute_cpu_ms'], out['index_ms'] = compute_sweep(
                profile, args.points, args.cycles, bench_node)
    out.update(loop_run(profile_path, args.duration, args.loop_points, env))
    return out


def run(args: argparse.Namespace) -> dict:
    import rclpy

    profile_path = str(resolve(args.profile))
    profile = load_profile(profile_path)
    domain = 150 + os.getpid() % 50
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    large_data_env(os.environ, 'controller')  # the controller runs in this process
    env = dict(os.environ)
    ros_args = ['bench', '--ros-args', '--params-file', profile_path]
    if args.realtime_priority < 0:
        args.realtime_priority = None
    priority = (profile['controller'].realtime_priority if args.realtime_priority is None
                else args.realtime_priority)
    if args.realtime_priority is not None:
        ros_args += ['-p', f'controller:realtime_priority:={args.realtime_priority}']
    rclpy.init(args=ros_args)
    try:
        bench_node = rclpy.create_node('bench_controller')
        robot, _ = _model(profile)
        spheres = len(ControlPoints(robot, profile.robot.sphere_spacing))
        print(f'dia10-bench controller: {len(profile.robot.controlled_joints)} joints, '
              f'{spheres} control spheres, {args.cycles} cycles per point count, loop '
              f'{args.duration:g} s at '
              f'{profile["controller"].rate_hz:g} Hz (ROS_DOMAIN_ID {domain})', flush=True)
        result = _sweep_and_loop(args, profile, profile_path, priority, bench_node, env)
        if not args.no_loaded:
            print(f' loaded: {args.load_processes} busy processes', flush=True)
            with cpu_load(args.load_processes):
                loaded = _sweep_and_loop(args, profile, profile_path, priority, bench_node,
                                         env)
                loaded['load_processes'] = args.load_processes
            result['loaded'] = loaded
        bench_node.destroy_node()
    finally:
        rclpy.try_shutdown()
    result['robot'] = {'joints': len(profile.robot.controlled_joints),
                       'control_spheres': spheres}
    result['settings'] = {'cycles': args.cycles, 'duration_s': args.duration,
                          'loop_points': args.loop_points, 'cpus': os.cpu_count(),
                          'realtime_priority': priority,
                          'load_average': os.getloadavg()}
    return result


def _feed(count: int, offset: np.ndarray, frame: str) -> None:
    """A cloud feeder process: the synthetic person at 30 Hz on obstacles/points."""
    import rclpy
    from sensor_msgs.msg import PointCloud2

    from dia10_avoidance.io.messages import xyz_to_cloud

    rclpy.init()
    node = rclpy.create_node('bench_cloud_feed')
    pub = node.create_publisher(PointCloud2, 'obstacles/points', 1)
    clouds = [person_cloud(count, seed=k, offset=offset) for k in range(8)]
    state = {'k': 0}

    def tick():
        state['k'] += 1
        pub.publish(xyz_to_cloud(clouds[state['k'] % len(clouds)], frame,
                                 node.get_clock().now().to_msg()))

    node.create_timer(1 / 30, tick)
    with contextlib.suppress(KeyboardInterrupt, Exception):
        rclpy.spin(node)
    rclpy.try_shutdown()


if __name__ == '__main__' and len(sys.argv) == 7 and sys.argv[1] == '--feed':
    _feed(int(sys.argv[2]), np.array([float(v) for v in sys.argv[3:6]]), sys.argv[6])
elif __name__ == '__main__':
    raise SystemExit(f'{Path(__file__).name} is a suite of dia10-bench: '
                     'dia10-bench controller --help')
