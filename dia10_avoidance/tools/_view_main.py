"""dia10-view's set-up and its loops: the profile -> the model, topics and cameras; the
viser server and page; the drawing loop for ROS sources and the playback of a run."""

from __future__ import annotations

import argparse
from dataclasses import dataclass
import json
import math
import os
from pathlib import Path
import signal
import tempfile
import threading
import time
from typing import Any

import numpy as np

from dia10_avoidance.core.config.profile import Profile, load_profile
from dia10_avoidance.core.config.schema import ConfigError
from dia10_avoidance.core.model.kinematics import RobotModel, quaternion_to_matrix, rpy_to_matrix
from dia10_avoidance.core.model.loading import load_robot

from . import _view_geometry as geo
from ._view_scene import CameraView

DEFAULT_PROFILE = 'dia10'
BAG_PROFILE = 'bag_replay'
DEFAULT_BAG = 'package://dia10_avoidance/bags/exp1_sim'
SHIPPED_PEOPLE = 'package://dia10_avoidance/bags/exp1_sim_scenario.yaml'
# The page's first camera (m, base frame; vertical field of view, rad): the cell from the
# robot's left, above the shoulder, the Kinect on the left of the picture.
VIEW_EYE = (-0.6, 3.3, 2.4)
VIEW_TARGET = (0.9, 0.3, 0.9)
VIEW_FOV = math.radians(55.0)


@dataclass
class View:
    """What every source shares: the profile, the model, the page."""

    profile: Profile
    model: RobotModel
    server: Any
    scene: Any
    app: Any
    url: str


def _cameras(profile: Profile, scenario=None) -> list[CameraView]:
    if scenario is not None:
        return [CameraView(c.name, c.extrinsics.position, c.extrinsics.rotation,
                           *geo.pinhole_frustum(c.model.fx, c.model.fy, c.model.width,
                                                c.model.height)) for c in scenario.cameras]
    cfg = profile.sections.get('depth_ingest')
    if cfg is None:
        from dia10_avoidance.core.config.perception import DepthIngestConfig

        cfg = DepthIngestConfig()
    rotation = (quaternion_to_matrix(cfg.camera_quaternion) if cfg.camera_quaternion
                else rpy_to_matrix(*cfg.camera_rpy))
    return [CameraView('depth', np.asarray(cfg.camera_position, dtype=float), rotation)]


def _section(profile: Profile, node: str):
    from dia10_avoidance.core.config import sections
    from dia10_avoidance.core.config.schema import build

    return profile.sections.get(node) or build(sections.SECTIONS[node], {}, node)


def make_view(profile: Profile, args: argparse.Namespace, title: str,
              scenario=None) -> View:
    """The model, the viser server on --host:--port and the page."""
    import viser

    from ._view_app import ViewApp
    from ._view_scene import CellScene

    r = profile.robot
    model = load_robot(r)
    ctrl = _section(profile, 'controller')
    try:
        server = viser.ViserServer(host=args.host, port=args.port, verbose=False)
    except OSError as exc:
        raise ConfigError('--port', args.port, f'a free port ({exc})') from None
    server.initial_camera.position = VIEW_EYE
    server.initial_camera.look_at = VIEW_TARGET
    server.initial_camera.up = (0.0, 0.0, 1.0)
    server.initial_camera.fov = VIEW_FOV
    scene = CellScene(server, model, r.sphere_spacing, ctrl.link_eta_lim,
                      ctrl.ssm.slow_margin, _cameras(profile, scenario), args.max_points)
    pause_said = threading.Event()

    def said(frame) -> None:
        q = [] if frame.q is None else [round(float(v), 6) for v in frame.q]
        print(f'dia10-view: paused at t = {frame.t:.2f} s (stamp {frame.stamp} ns, status '
              f'{frame.status}) q {json.dumps(q)}', flush=True)
        pause_said.set()

    app = ViewApp(server, scene, title, args.history, args.pause_at, args.max_points, said)
    url = f'http://{args.host}:{server.get_port()}'
    return View(profile, model, server, scene, app, url)


def build(args: argparse.Namespace) -> View:
    from .bringup import profile_path

    name = args.profile or (BAG_PROFILE if args.bag else DEFAULT_PROFILE)
    path = profile_path(name)
    profile = load_profile(path)
    title = f'bag {args.bag}' if args.bag else f'live: {path.name}'
    view = make_view(profile, args, title)
    view.profile_path = path
    return view


def _topics(profile: Profile):
    from ._view_ros import ViewTopics

    ctrl, ingest = _section(profile, 'controller'), _section(profile, 'depth_ingest')
    flt = _section(profile, 'cloud_filter')
    return ViewTopics(joint_states=ctrl.topics.joint_states, cloud_raw=ingest.cloud_topic,
                      points=flt.points_topic, camera_info=ingest.camera_info_topic,
                      image=ingest.image_topic,
                      goal=ctrl.topics.goal)


class _Stop:
    """Ctrl-C / SIGTERM / --exit-after: one event the loops wait on."""

    def __init__(self, after: float | None) -> None:
        self.event = threading.Event()
        self.deadline = math.inf if after is None else time.monotonic() + after
        for s in (signal.SIGINT, signal.SIGTERM):
            signal.signal(s, lambda *_: self.event.set())

    def wait(self, seconds: float) -> bool:
        if time.monotonic() >= self.deadline:
            self.event.set()
        return self.event.wait(max(0.0, min(seconds, self.deadline - time.monotonic())))


def run_ros(view: View, args: argparse.Namespace) -> dict:
    """Subscribe (and for --bag start the replay), draw at --rate until stopped."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from dia10_avoidance.nodes._fastdds import large_data_env

    from ..sim.scenario import load_scenario
    from ._ros_domain import claim_domain
    from ._view_ros import ViewNode
    from ._view_sources import BagReplay, bag_scenario_start

    stop = _Stop(args.exit_after)
    replay = lock = None
    env = os.environ
    if args.bag:
        domain = args.domain
        if domain is None:
            domain, lock = claim_domain()
        env['ROS_DOMAIN_ID'] = str(domain)
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    large_data_env(env)
    people = args.people
    if people is None and args.bag == DEFAULT_BAG:  # the shipped bag's scripted person
        people = SHIPPED_PEOPLE
    crowd = load_scenario(people).people if people else None
    ctrl = _section(view.profile, 'controller')
    rclpy.init(args=['dia10-view'])
    node = ViewNode(_topics(view.profile), view.model.joint_names,
                    np.asarray(ctrl.goal_position, dtype=float), crowd,
                    joint_states=not args.bag)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    print(f'dia10-view: {view.url}  (ROS_DOMAIN_ID {env.get("ROS_DOMAIN_ID", "0")})',
          flush=True)
    if args.bag:
        node.scenario_start = bag_scenario_start(args.bag)
        workdir = args.workdir or Path(tempfile.mkdtemp(prefix='dia10-view-'))
        replay = BagReplay(view.profile_path, args.bag, workdir, dict(env))
        print(f'dia10-view: replaying {args.bag}; node output in {replay.log_path}',
              flush=True)
        _join_replay(node, view, stop)
    drawn = skipped = 0
    last_t = None
    period = 1.0 / args.rate
    next_tick = time.monotonic()
    frames_info = False
    try:
        while not stop.wait(next_tick - time.monotonic()):
            if not frames_info and node.camera_info() is not None:
                frames_info = _update_cameras(view, node.camera_info())
            frame = node.frame()
            if frame is not None and frame.t != last_t:
                view.app.push(frame)
                last_t = frame.t
                drawn += 1
            now = time.monotonic()
            missed = int((now - next_tick) / period)
            skipped += max(0, missed)
            next_tick += period * (1 + max(0, missed))
    finally:
        code = replay.stop() if replay is not None else None
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown()
        view.server.stop()
        if lock is not None:
            lock.close()
    return {'ok': code in (None, 0), 'url': view.url, 'frames_drawn': drawn,
            'ticks_skipped': skipped, 'messages_dropped': node.dropped,
            'status_messages': node.status_count, 'last_status': node.status,
            'bag_exit_code': code}


def _join_replay(node, view: View, stop: _Stop, timeout: float = 120.0) -> None:
    """Subscribe to the joint states once the replay's own consumers have. bag_player starts
    when every topic it plays has two subscribers (_view_sources.BagReplay): the camera
    topics have depth_ingest and the view, the joint states cloud_filter and the controller
    (which may still be loading its kernels); the view joins them after that."""
    from .bringup import bringup_section

    nodes = {n.executable for n in bringup_section(view.profile_path).launches()}
    want = len(nodes & {'cloud_filter', 'controller'})
    if not node.wait_for_subscribers(node.topics.joint_states, want, timeout):
        print(f'dia10-view: fewer than {want} joint-state subscribers after {timeout:g} s; '
              'subscribing anyway', flush=True)
    node.subscribe_joint_states()


def _update_cameras(view: View, info) -> bool:
    """Frusta with the intrinsics of the camera's CameraInfo (K: fx = K[0], fy = K[4])."""
    try:
        fov, aspect = geo.pinhole_frustum(info.k[0], info.k[4], info.width, info.height)
    except ValueError:
        return True  # a camera without K: keep the default frustum
    for cam in view.scene.cameras:
        view.scene.set_camera(CameraView(cam.name, cam.position, cam.rotation, fov, aspect))
    return True


def run_scenario_view(scenario, series, args: argparse.Namespace) -> dict:
    """Run the scenario if ``series`` is None; then play its frames in real time, again and
    again, until stopped (the slider spans the whole run)."""
    from ..sim.runner import run_scenario
    from ._view_sources import run_frames

    if series is None:
        print(f'dia10-view: running {scenario.name} in simulated time', flush=True)
        series = run_scenario(scenario).series
    view = make_view(scenario.profile, args, f'scenario {scenario.name}', scenario)
    frames = run_frames(scenario, series, view.model, args.rate)
    stop = _Stop(args.exit_after)
    print(f'dia10-view: {view.url}  ({len(frames)} frames of {scenario.name})', flush=True)
    view.app.load(frames)
    try:
        while frames and not stop.event.is_set():  # play the run over and over
            for frame in frames:
                while view.app.paused and not stop.wait(0.1):
                    pass
                if stop.wait(1.0 / args.rate):
                    break
                view.app.play(frame)
    finally:
        view.server.stop()
    return {'ok': True, 'url': view.url, 'frames': len(frames), 'scenario': scenario.name}
