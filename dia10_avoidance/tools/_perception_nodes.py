"""perception, part 2: frame in -> obstacles out through the real depth_ingest and
cloud_filter processes (dia10-bench perception's ``latency_ms``).

The bench publishes the benchmark scene's 16UC1 images with their CameraInfo at ``--rate``
and the robot's joint states at 100 Hz, on a private ROS_DOMAIN_ID (loopback only), and
takes as latency the receipt time of obstacles/points (or of the topic given: cloud_filter's
monitor output, published after the fields' points) minus the image stamp;
``dropped_frames`` counts images with no output. The nodes' RSS growth over the run is
reported too. The nodes run in a ProcessGroup: they are stopped on every exit path.
"""

from __future__ import annotations

from contextlib import contextmanager
import os
from pathlib import Path
import re
import sys
import tempfile
import threading
import time

from dia10_avoidance.core.config.resources import resolve

from ..nodes._fastdds import (
    LOCAL_SMALL_PROFILE,
    LOCALHOST_SWITCH,
    PROFILE_VARIABLES,
    RANGE,
    SWITCH,
    hold_to_localhost,
    keep_large_buffers,
    large_data_env,
    profile_for,
    wants_localhost,
)
from ._bench_perception import RESOLUTIONS, camera_pose, percentiles, rss_mb, scene_frames
from ._bench_ros import BenchRos
from ._processes import ProcessGroup

NODES = ('depth_ingest', 'cloud_filter')
COUNTED = ('frames_in', 'frames_out', 'dropped')


def _messages(robot, q, width: int, camera: tuple):
    """The CameraInfo and the Image messages of the benchmark scene."""
    from sensor_msgs.msg import CameraInfo, Image

    cam, images = scene_frames(robot, q, width, seed=2, camera=camera)
    m = cam.model
    info = CameraInfo(width=m.width, height=m.height, distortion_model='plumb_bob')
    info.k = [m.fx, 0.0, m.cx, 0.0, m.fy, m.cy, 0.0, 0.0, 1.0]
    msgs = []
    for buf in images:
        img = Image(width=m.width, height=m.height, encoding='16UC1', is_bigendian=0,
                    step=2 * m.width)
        img.data = buf
        img.header.frame_id = info.header.frame_id = 'camera_depth_optical_frame'
        msgs.append(img)
    return info, msgs


@contextmanager
def _fastdds_environment(shm_segment_mb: int | None, logs: Path, transport: str = 'package'):
    """This process's Fast DDS settings for the run (restored after); yields the profile
    file the nodes and this process use. The node run is held to this host (LOCALHOST
    discovery, which the package's profiles carry themselves: nodes/_fastdds.py).
    ``transport`` (:data:`TRANSPORTS`): 'package' the package's profiles; 'udp' every
    process on the small-data profile with the kernel's default socket buffers (its buffer
    sizes taken out); 'udp-4mb' every process on the small-data profile as shipped, with
    its 4 MB buffers (``DIA10_FASTDDS_PROFILE=udp``; as far as net.core.rmem_max /
    wmem_max allow); 'rmw-localhost' the package's
    profiles with LOCALHOST left to rmw, which adds its own transports to every node (as
    before the localhost twins)."""
    saved = {k: os.environ.get(k) for k in (*PROFILE_VARIABLES, SWITCH, RANGE,
                                            LOCALHOST_SWITCH, 'ROS_LOCALHOST_ONLY')}
    try:
        os.environ[RANGE] = 'LOCALHOST'
        if transport == 'udp':  # the small-data profile without its buffer sizes
            xml = logs / 'fastdds_udp_kernel_buffers.xml'
            xml.write_text(re.sub(r'\s*<(send|receive)BufferSize>\d+</(send|receive)BufferSize>',
                                  '', resolve(LOCAL_SMALL_PROFILE).read_text()))
            os.environ[PROFILE_VARIABLES[0]] = str(xml)
            hold_to_localhost(os.environ)
        elif transport == 'udp-4mb':  # DIA10_FASTDDS_PROFILE=udp: its 4 MB buffers
            os.environ[SWITCH] = 'udp'
        elif transport == 'rmw-localhost':
            os.environ[LOCALHOST_SWITCH] = 'rmw'
        elif shm_segment_mb is not None and shm_segment_mb > 0:
            # the package's large-data profile (its localhost twin, which rmw is then told
            # to leave alone) with the segment asked for
            localhost = wants_localhost(os.environ)
            xml = logs / 'fastdds_shm.xml'
            xml.write_text(re.sub(r'<segment_size>\d+</segment_size>',
                                  f'<segment_size>{shm_segment_mb << 20}</segment_size>',
                                  resolve(profile_for(None, localhost)).read_text()))
            os.environ[PROFILE_VARIABLES[0]] = str(xml)
            if localhost:
                hold_to_localhost(os.environ)
        elif shm_segment_mb == 0:
            os.environ[SWITCH] = 'none'
        # this process's participant is created after this, so it reads it too; and it
        # publishes the 0.6 MB images, so it keeps its large buffers as the nodes do
        profile_file = large_data_env(os.environ)
        keep_large_buffers()
        yield profile_file
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


TRANSPORTS = ('package', 'udp', 'udp-4mb', 'rmw-localhost')


def cpu_seconds(pid: int | str = 'self') -> float:
    """User + system CPU time of a process so far, s (/proc/<pid>/stat)."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


class _Probe:
    """The bench's publishers and subscriptions on its node."""

    def __init__(self, node, info, msgs, joint_names, positions,
                 topic: str = 'obstacles/points') -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.qos import QoSProfile, qos_profile_sensor_data
        from sensor_msgs.msg import CameraInfo, Image, JointState, PointCloud2

        from dia10_avoidance.io.messages import joint_state, stamp_to_ns

        from ..nodes._realtime import PeriodicThread

        self.clock = node.get_clock()
        self.info, self.msgs = info, msgs
        self.received: dict[int, int] = {}
        self.diagnostics: dict[str, dict[str, str]] = {}
        self.sent: list[int] = []
        self.record = False
        self._k = 0
        self._lock = threading.Lock()
        self._stamp_ns = stamp_to_ns
        node.create_subscription(PointCloud2, topic, self._on_points, QoSProfile(depth=50))
        node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 50)
        self.image_pub = node.create_publisher(Image, 'camera/depth/image_raw',
                                               qos_profile_sensor_data)
        self.info_pub = node.create_publisher(CameraInfo, 'camera/depth/camera_info',
                                              qos_profile_sensor_data)
        joints_pub = node.create_publisher(JointState, 'joint_states', 10)
        self.joints_loop = PeriodicThread(0.01, lambda _now: joints_pub.publish(
            joint_state(joint_names, positions, self.clock.now().to_msg())),
            name='bench_joints')
        self.camera = None
        self._periodic = PeriodicThread

    def _on_points(self, msg) -> None:
        now = self.clock.now().nanoseconds
        with self._lock:
            self.received.setdefault(self._stamp_ns(msg.header.stamp), now)

    def _on_diagnostics(self, msg) -> None:
        for status in msg.status:
            for name in NODES:
                if status.name.startswith(f'/{name}:'):
                    self.diagnostics[name] = {kv.key: kv.value for kv in status.values}

    def _publish(self, _now: float) -> None:
        img = self.msgs[self._k % len(self.msgs)]
        self._k += 1
        stamp = self.clock.now().to_msg()
        img.header.stamp = self.info.header.stamp = stamp
        self.info_pub.publish(self.info)
        self.image_pub.publish(img)
        if self.record:
            self.sent.append(self._stamp_ns(stamp))

    def start(self, rate: float) -> None:
        self.joints_loop.start()
        self.camera = self._periodic(1.0 / rate, self._publish, name='bench_camera')
        self.camera.start()

    def stop(self) -> None:
        if self.camera is not None:
            self.camera.stop()
        self.joints_loop.stop()

    def latencies(self, frames: int) -> list[float]:
        with self._lock:
            return [(self.received[s] - s) / 1e6 for s in self.sent[:frames]
                    if s in self.received]

    def counts(self) -> dict[str, dict[str, int]]:
        return {name: {k: int(v) for k, v in values.items() if k in COUNTED}
                for name, values in self.diagnostics.items()}


def node_latency(profile_path: Path, robot, q, joint_names, args,
                 topic: str = 'obstacles/points') -> dict:
    """Latency through the two node processes (see the module docstring)."""
    from dia10_avoidance.core.config.profile import load_profile

    info, msgs = _messages(robot, q, RESOLUTIONS[args.latency_resolution],
                           camera_pose(load_profile(profile_path)))
    positions = q[robot.joint_index(joint_names)]
    logs = Path(tempfile.mkdtemp(prefix='dia10_bench_perception_'))
    transport = getattr(args, 'transport', 'package')
    with (_fastdds_environment(args.shm_segment_mb, logs, transport) as fastdds_file,
          BenchRos('dia10_bench_perception') as ros, ProcessGroup() as group):
        env = ros.env(**{k: os.environ[k] for k in (*PROFILE_VARIABLES, SWITCH, RANGE,
                                                    LOCALHOST_SWITCH) if k in os.environ})
        for name in NODES:
            group.start(name, [sys.executable, '-m', f'dia10_avoidance.nodes.{name}',
                               '--ros-args', '--params-file', str(profile_path)], env,
                        logs / f'{name}.log')
        probe = _Probe(ros.node, info, msgs, list(joint_names), positions, topic)
        try:
            probe.start(args.rate)
            result = _measure(probe, group, args, logs)
        finally:
            probe.stop()
    result.update(fastdds_profile=fastdds_file, shm_segment_mb=args.shm_segment_mb,
                  transport=transport)
    print(f'  latency ({transport}, {args.latency_resolution} at {args.rate:g} Hz, '
          f'{result["frames"]} frames): p50 {result["p50"]:.2f} ms, p99 {result["p99"]:.2f} '
          f'ms, dropped {result["dropped_frames"]}; CPU % of a core {result["cpu_percent"]}; '
          f'node RSS growth {result["node_rss_growth_mb"]} MB; '
          f'frames per node {result["nodes"]}; processing {result["node_processing_ms"]}; '
          f'input age {result["node_input_age_ms"]}', flush=True)
    return result


def _measure(probe: _Probe, group: ProcessGroup, args, logs: Path) -> dict:
    deadline = time.monotonic() + 90.0
    while not probe.received:  # discovery and start-up: wait for the first output
        group.check(str(logs))
        if time.monotonic() > deadline:
            raise RuntimeError(f'no output within 90 s; see {logs}')
        time.sleep(0.05)
    time.sleep(1.0)  # let the pipeline settle
    counts0 = probe.counts()
    pids = {**group.pids(), 'bench': os.getpid()}  # the bench: camera and subscriber
    rss0 = {name: rss_mb(pid) for name, pid in pids.items() if name != 'bench'}
    cpu0, t0 = {name: cpu_seconds(pid) for name, pid in pids.items()}, time.monotonic()
    probe.record = True
    while len(probe.sent) < args.latency_frames:
        group.check(str(logs))
        time.sleep(0.05)
    probe.record = False
    cpu1, t1 = {name: cpu_seconds(pid) for name, pid in pids.items()}, time.monotonic()
    time.sleep(1.0)  # stragglers
    probe.camera.stop()
    time.sleep(1.2)  # one more diagnostics period
    counts1 = probe.counts()
    rss1 = {name: rss_mb(pid) for name, pid in pids.items() if name != 'bench'}
    lat = probe.latencies(args.latency_frames)
    frames = len(probe.sent[:args.latency_frames])
    diag = probe.diagnostics

    def node_values(key: str) -> dict:
        return {name: {k: diag.get(name, {}).get(f'{key}.{k}') for k in ('p50', 'p99')}
                for name in NODES}

    return dict(percentiles(lat), frames=frames, resolution=args.latency_resolution,
                rate_hz=args.rate, dropped_frames=frames - len(lat),
                node_rss_growth_mb={k: round(rss1[k] - rss0[k], 2) for k in rss0},
                cpu_percent={k: round(100.0 * (cpu1[k] - cpu0[k]) / (t1 - t0), 1)
                             for k in cpu0},
                nodes={name: {key: counts1.get(name, {}).get(key, 0)
                              - counts0.get(name, {}).get(key, 0) for key in COUNTED}
                       for name in NODES},
                node_processing_ms=node_values('processing_ms'),
                node_input_age_ms=node_values('input_age_ms'))
