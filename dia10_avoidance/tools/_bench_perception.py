"""perception: per-frame ingest + filter time, latency through the real nodes, memory.

Realistic frames: the robot of the profile at its start configuration (the DIA10: q0 of
Experiment 1), a person (capsules) walking in from the robot's right towards the arm (for
the DIA10 from 1.8 m to 0.25 m of the forearm, 1.05-1.3 m from the camera; for another robot
the same walk moved with its tool), the floor and a wall 1.5 m behind the robot (inside the
Kinect's range), rendered by the ray caster from the profile's camera pose with the Kinect v1
noise model (sim/kinect.py), as 16UC1; eight frames along the walk, cycled.

1. ``frame_ms.<WxH>``: in-process time of one frame through the code of both nodes (wall
   time; ``cpu_p50`` is the thread's CPU time):
   decoding the image buffer, eq. (23)-(24) with range gate and workspace crop, the body
   geometry at q, body removal, influence crop, voxel grid, cap, and the monitor's output
   out to cloud_filter.monitor_range (core/perception/monitor_cloud.py) when the profile
   has it; ``frame_ms_without_monitor`` is the same without that output.
2. ``latency_ms``: frame in -> obstacles out through the two real node processes
   (depth_ingest, cloud_filter) over Fast DDS on a private ROS_DOMAIN_ID (loopback only):
   images and camera_info published at ``--rate`` Hz, joint states at 100 Hz; latency is
   the receipt time of the monitor's output (obstacles/monitor, published after
   obstacles/points: both filters' work) minus the image stamp; ``dropped_frames`` counts
   images with no output. ``without_monitor``: a second node run with monitor_range 0, on
   obstacles/points. The nodes' RSS growth over the run is reported too.
3. ``rss_growth_mb``: RSS of this process after ``--memory-frames`` frames in-process
   (with the PointCloud2 conversions of the nodes) minus after a warm-up.

Also ``render_ms.<WxH>``: the ray caster's time per frame of the benchmark scene.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
import tempfile
import time

import numpy as np

from dia10_avoidance.core.config.profile import load_profile
from dia10_avoidance.core.config.resources import resolve
from dia10_avoidance.core.model.kinematics import RobotModel, rpy_to_matrix
from dia10_avoidance.core.model.loading import load_robot
from dia10_avoidance.core.perception.body_filter import BodyFilter
from dia10_avoidance.core.perception.depth_projection import (
    DepthProjector,
    Extrinsics,
    depth_image,
)
from dia10_avoidance.core.perception.monitor_cloud import MonitorCloud
from dia10_avoidance.core.perception.occlusion import filter_with_shadows

from ..nodes import _blas_threads
from ..sim.depth_render import DepthCamera, robot_primitives, room, standing_person
from ..sim.kinect import KinectNoise

RESOLUTIONS = {'320x240': 320, '640x480': 640}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--profile', default='package://dia10_avoidance/config/dia10.yaml',
                        help='params-file profile for the pipeline and the nodes')
    parser.add_argument('--frames', type=int, default=300,
                        help='in-process frames timed per resolution (default 300)')
    parser.add_argument('--latency-frames', type=int, default=300,
                        help='frames sent through the nodes (default 300, 10 s at 30 Hz; '
                        '0 skips the node run)')
    parser.add_argument('--latency-resolution', choices=sorted(RESOLUTIONS),
                        default='640x480', help='image size for the node run')
    parser.add_argument('--rate', type=float, default=30.0, help='frame rate, Hz')
    parser.add_argument('--memory-frames', type=int, default=10000,
                        help='in-process frames for the memory run (default 10000; 0 skips)')
    parser.add_argument('--memory-resolution', choices=sorted(RESOLUTIONS),
                        default='320x240', help='image size for the memory run')
    parser.add_argument('--method', choices=('spheres', 'capsules'), default=None,
                        help='override cloud_filter.method of the profile')
    parser.add_argument('--shm-segment-mb', type=int, default=None,
                        help='Fast DDS shared-memory segment for the node run, MB (default: '
                        'the package profile config/fastdds_large_data.xml, 64 MB, which the '
                        'nodes load themselves; 0: the middleware defaults, a 0.5 MB segment, '
                        'so every larger message goes over fragmented UDP)')
    parser.add_argument('--transports', default='package',
                        help='comma-separated transports for the node run, each run in turn '
                        '(--transport-rounds times, alternating): package (the package '
                        'profiles: shared memory for images and clouds, UDP for the rest), '
                        'udp (UDP only in every process, nothing in /dev/shm, the kernel '
                        'default socket buffers), udp-4mb (the same with 4 MB socket buffers: '
                        'DIA10_FASTDDS_PROFILE=udp, as far as net.core.rmem_max allows), '
                        'rmw-localhost (the package profiles with LOCALHOST discovery left to '
                        'rmw, which adds its own shared memory to every node); default '
                        'package')
    parser.add_argument('--transport-rounds', type=int, default=1,
                        help='runs of each transport in --transports, alternating (default 1)')


# realistic frames -------------------------------------------------------------------------
class Pipeline:
    """The code of depth_ingest + cloud_filter for one camera model, in-process."""

    def __init__(self, profile, robot: RobotModel, camera: DepthCamera, method: str,
                 monitor: bool = True) -> None:
        di, cf = profile['depth_ingest'], profile['cloud_filter']
        # the monitor's output (core/perception/monitor_cloud.py), as cloud_filter makes it
        self.monitor = (MonitorCloud(robot, method, profile.robot.sphere_spacing, cf.padding,
                                     cf.monitor_range, cf.monitor_voxel_size,
                                     cf.monitor_max_points)
                        if monitor and cf.monitor_range > 0.0 else None)
        rotation = rpy_to_matrix(*di.camera_rpy)
        ext = Extrinsics(rotation, np.array(di.camera_position))
        self.projector = DepthProjector(camera.model, ext, di.min_range, di.max_range,
                                        (np.array(di.workspace_min),
                                         np.array(di.workspace_max)), di.decimation)
        self.filter = BodyFilter(robot, method, profile.robot.sphere_spacing, cf.padding,
                                 cf.influence_range, cf.voxel_size, cf.max_points)
        self.width, self.height = camera.model.width, camera.model.height
        self.out = self.projector.output_buffer()  # as depth_ingest: one output buffer
        # occlusion shadows as cloud_filter casts them (the camera's own centre)
        self.shadows = (cf.occlusion_depth, cf.occlusion_step, ext.position)

    def __call__(self, buffer: bytes, q: np.ndarray):
        depth = depth_image(buffer, '16UC1', self.width, self.height, 2 * self.width)
        points = self.projector.project(depth, self.out)
        depth_m, step, viewpoint = self.shadows
        geometry = self.filter.geometry(q)
        if depth_m > 0.0:
            result = filter_with_shadows(self.filter, points, geometry, viewpoint, depth_m,
                                         step)
        else:
            result = self.filter.apply(points, geometry)
        if self.monitor is not None:
            self.monitored = self.monitor.apply(points, geometry).points.shape[0]
        return points, result


# The DIA10's tool at q0 (x, y), where the walk below was laid out; other robots' walks are
# moved with their tool.
_P0_XY = np.array([0.816, 0.656])


def camera_pose(profile) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The profile's camera (depth_ingest.camera_position, camera_rpy)."""
    di = profile['depth_ingest']
    return tuple(di.camera_position), tuple(di.camera_rpy)


def scene_frames(robot: RobotModel, q: np.ndarray, width: int, count: int = 8,
                 seed: int = 0, camera: tuple | None = None) -> tuple[DepthCamera, list[bytes]]:
    """16UC1 frames (bytes) of the person approaching the arm, with Kinect noise, seen by
    ``camera`` (position, rpy; default the paper's Kinect)."""
    cam = DepthCamera.kinect(width) if camera is None else DepthCamera.kinect(width, *camera)
    noise = KinectNoise()
    rng = np.random.default_rng(seed)
    prims = robot_primitives(robot, q) + room(floor=True, back_wall_x=-1.5)
    near_tool = robot.tool_pose(q)[0][:2] - _P0_XY
    start = np.array([0.95, -1.1]) + near_tool
    end = np.array([1.2, 0.3]) + near_tool
    yaw = math.atan2(*(end - start)[::-1])  # facing where they walk
    frames = []
    for k in range(count):
        x, y = start + (end - start) * k / max(1, count - 1)
        depth = cam.render(prims + standing_person(x, y, yaw=yaw))
        frames.append(noise.to_16uc1(depth, rng).astype('<u2').tobytes())
    return cam, frames


def percentiles(ms: list[float] | np.ndarray) -> dict[str, float]:
    a = np.asarray(ms, dtype=float)
    if a.size == 0:
        return {'p50': None, 'p99': None, 'mean': None, 'max': None}
    return {'p50': round(float(np.percentile(a, 50)), 3),
            'p99': round(float(np.percentile(a, 99)), 3),
            'mean': round(float(a.mean()), 3), 'max': round(float(a.max()), 3)}


def rss_mb(pid: int | str = 'self') -> float:
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1]) / 1024.0
    return math.nan


# 1. in-process time per frame -------------------------------------------------------------
def frame_times(profile, robot, q, method: str, frames: int, monitor: bool = True) -> dict:
    out = {}
    for name, width in RESOLUTIONS.items():
        cam, images = scene_frames(robot, q, width, camera=camera_pose(profile))
        pipe = Pipeline(profile, robot, cam, method, monitor)
        for buf in images:  # warm-up
            pipe(buf, q)
        times, cpu, raw, kept = [], [], [], []
        for k in range(frames):
            buf = images[k % len(images)]
            t0, c0 = time.perf_counter(), time.thread_time()
            points, result = pipe(buf, q)
            times.append((time.perf_counter() - t0) * 1e3)
            cpu.append((time.thread_time() - c0) * 1e3)
            raw.append(points.shape[0])
            kept.append(result.points.shape[0])
        # p50/p99 are wall time (the target); cpu_p50: this thread's CPU time, which CPU
        # sharing with other processes does not inflate
        out[name] = dict(percentiles(times), cpu_p50=round(float(np.median(cpu)), 3),
                         frames=frames, raw_points=int(np.median(raw)),
                         obstacle_points=int(np.median(kept)),
                         monitor_points=getattr(pipe, 'monitored', 0))
        with_monitor = 'with' if pipe.monitor is not None else 'without'
        print(f'  {name} ({with_monitor} the monitor output): ingest + filter p50 '
              f'{out[name]["p50"]:.2f} ms, '
              f'p99 {out[name]["p99"]:.2f} ms (CPU p50 {out[name]["cpu_p50"]:.2f} ms; '
              f'{out[name]["raw_points"]} raw points -> '
              f'{out[name]["obstacle_points"]} obstacle points)', flush=True)
    return out


def render_times(robot, q, frames: int) -> dict:
    """ms per frame of the ray caster (sim/depth_render.py) for the benchmark scene."""
    out = {}
    for name, width in RESOLUTIONS.items():
        cam = DepthCamera.kinect(width)
        prims = robot_primitives(robot, q) + room(floor=True, back_wall_x=-1.5)
        times = []
        for k in range(frames):
            person = standing_person(0.95 + 0.25 * (k % 8) / 7, -1.1 + 1.4 * (k % 8) / 7)
            t0 = time.perf_counter()
            cam.render(prims + person)
            times.append((time.perf_counter() - t0) * 1e3)
        out[name] = dict(percentiles(times), frames=frames, primitives=len(prims) + 6)
        print(f'  render {name}: p50 {out[name]["p50"]:.2f} ms, p99 {out[name]["p99"]:.2f} ms '
              f'({len(prims) + 6} primitives)', flush=True)
    return out


# 3. memory over many frames ---------------------------------------------------------------
def memory_growth(profile, robot, q, method: str, frames: int, resolution: str) -> dict:
    from builtin_interfaces.msg import Time

    from dia10_avoidance.io.messages import cloud_to_xyz, xyz_to_cloud

    cam, images = scene_frames(robot, q, RESOLUTIONS[resolution], seed=1,
                               camera=camera_pose(profile))
    pipe = Pipeline(profile, robot, cam, method)
    warm = min(500, max(1, frames // 10))
    baseline = None
    peak = 0.0
    t_start = time.perf_counter()
    for k in range(frames + warm):
        if k == warm:
            baseline = rss_mb()
        depth = depth_image(images[k % len(images)], '16UC1', pipe.width, pipe.height,
                            2 * pipe.width)
        cloud = xyz_to_cloud(pipe.projector.project(depth), 'base_link', Time(sec=k))
        result = pipe.filter.apply(cloud_to_xyz(cloud), pipe.filter.geometry(q))
        xyz_to_cloud(result.points, 'base_link', cloud.header.stamp)
        if k % 500 == 0:
            peak = max(peak, rss_mb())
    end = rss_mb()
    growth = round(end - (baseline if baseline is not None else end), 3)
    print(f'  memory: {frames} frames ({resolution}) in {time.perf_counter() - t_start:.1f} s,'
          f' RSS {baseline:.1f} -> {end:.1f} MB (growth {growth:+.2f} MB)', flush=True)
    return {'frames': frames, 'resolution': resolution, 'rss_start_mb': round(baseline, 1),
            'rss_end_mb': round(end, 1), 'rss_peak_mb': round(max(peak, end), 1),
            'rss_growth_mb': growth}


def _node_run(profile_path: Path, changes: dict, robot, q, joints, args, topic: str) -> dict:
    """Latency through the real nodes with the profile's cloud_filter section changed,
    measured on ``topic`` (the monitor's output comes after the fields' points)."""
    from ._perception_nodes import node_latency

    node_profile = profile_path
    if changes:
        import yaml

        doc = yaml.safe_load(profile_path.read_text())
        section = doc.setdefault('cloud_filter', {}).setdefault('ros__parameters', {})
        section.update(changes)
        node_profile = Path(tempfile.mkdtemp(prefix='dia10_bench_')) / 'profile.yaml'
        node_profile.write_text(yaml.safe_dump(doc))
    lat = node_latency(node_profile, robot, q, joints, args, topic)
    print(f'  nodes, {topic}: latency p50 {lat["p50"]} ms, p99 {lat["p99"]} ms, '
          f'{lat["dropped_frames"]} dropped', flush=True)
    return {'latency_ms': {k: lat[k] for k in ('p50', 'p99', 'mean', 'max')},
            'latency': {k: v for k, v in lat.items() if k not in ('p50', 'p99', 'mean', 'max')},
            'latency_topic': topic, 'dropped_frames': lat['dropped_frames'],
            'cpu_percent': lat['cpu_percent'], 'transport': lat['transport']}


def _transports(text: str) -> list[str]:
    from ._perception_nodes import TRANSPORTS

    names = [t.strip() for t in text.split(',') if t.strip()]
    bad = [t for t in names if t not in TRANSPORTS]
    if not names or bad:
        raise SystemExit(f'--transports: {", ".join(bad) or "empty"}: choose from '
                         f'{", ".join(TRANSPORTS)}')
    return names


def _compare_transports(profile_path: Path, changes: dict, robot, q, joints, args,
                        topic: str, first: dict) -> dict:
    """The node run once per transport and round, alternating; ``first`` is the first
    run (the first transport), already made."""
    names = _transports(args.transports)
    runs: dict[str, list[dict]] = {name: [] for name in names}
    for k in range(max(1, args.transport_rounds)):
        for name in names:
            if k == 0 and name == names[0]:
                run = first
            else:
                run = _node_run(profile_path, changes, robot, q, joints,
                                argparse.Namespace(**{**vars(args), 'transport': name}), topic)
            runs[name].append({'latency_ms': run['latency_ms'],
                               'dropped_frames': run['dropped_frames'],
                               'frames': run['latency']['frames'],
                               'cpu_percent': run['cpu_percent'],
                               'clouds_received': run['latency']['nodes']})
    print('  transports, side by side (latency p50 / p99 ms, dropped, CPU % of a core):',
          flush=True)
    for name, rows in runs.items():
        for row in rows:
            lat = row['latency_ms']
            print(f'    {name:8s} {lat["p50"]:7.2f} / {lat["p99"]:7.2f}  '
                  f'{row["dropped_frames"]:4d} of {row["frames"]}  {row["cpu_percent"]}',
                  flush=True)
    return runs


def run(args: argparse.Namespace) -> dict:
    profile_path = resolve(args.profile)
    profile = load_profile(profile_path)
    method = args.method or profile['cloud_filter'].method
    robot_cfg = profile.robot
    robot = load_robot(robot_cfg)
    q = robot.neutral()
    q[robot.joint_index(robot_cfg.joints)] = robot_cfg.start_configuration
    blas = _blas_threads.limit(1)  # as in the nodes
    print(f'perception benchmark ({method}, load average {os.getloadavg()[0]:.2f}, BLAS: '
          f'{blas}):', flush=True)
    monitor = profile['cloud_filter'].monitor_range > 0.0
    result: dict = {'method': method, 'blas_threads': blas, 'monitor_output': monitor,
                    'frame_ms': frame_times(profile, robot, q, method, args.frames)}
    if monitor:
        result['frame_ms_without_monitor'] = frame_times(profile, robot, q, method,
                                                         args.frames, monitor=False)
    result['render_ms'] = render_times(robot, q, max(10, args.frames // 10))
    if args.latency_frames > 0:
        changes = {'method': args.method} if args.method else {}
        names = _transports(args.transports)
        topic = 'obstacles/monitor' if monitor else 'obstacles/points'
        first = _node_run(profile_path, changes, robot, q, robot_cfg.joints,
                          argparse.Namespace(**{**vars(args), 'transport': names[0]}), topic)
        result.update(first)
        if len(names) > 1 or args.transport_rounds > 1:
            result['transports'] = _compare_transports(profile_path, changes, robot, q,
                                                       robot_cfg.joints, args, topic, first)
        if monitor:  # the same without the monitor's output: the fields' points only
            without = _node_run(profile_path, {**changes, 'monitor_range': 0.0}, robot, q,
                                robot_cfg.joints, args, 'obstacles/points')
            result['without_monitor'] = {k: without[k] for k in ('latency_ms',
                                                                 'dropped_frames')}
    if args.memory_frames > 0:
        mem = memory_growth(profile, robot, q, method, args.memory_frames,
                            args.memory_resolution)
        result['rss_growth_mb'] = mem['rss_growth_mb']
        result['memory'] = mem
    result['load_average'] = round(os.getloadavg()[0], 2)
    return result
