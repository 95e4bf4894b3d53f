"""pipeline: the whole live set, each node's rate and CPU share, capture to command.

Starts every node of a profile (default config/sim_cell.yaml: mock_robot, sim_camera,
depth_ingest, cloud_filter, controller; ``--udp``: config/sim_cell_udp.yaml, with mock_nx100
and hsc_bridge in place of mock_robot) as processes with dia10-bringup's process handling,
on a private ROS_DOMAIN_ID with LOCALHOST discovery. sim_camera renders the profile's scene
(the demo's person, Kinect noise) at its rate as in the demo, at its full cost, but publishes
on ``bench/sim_camera/*``: the frames depth_ingest works on come from the bench, which knows
what is in them (the controller's yielding reference and escape off: the bench's frames show
the robot at q0, and an arm that gave way by centimetres would see its q0 image as an
obstacle). It publishes ray-cast 16UC1 depth frames (the robot at q0 and the room, no
noise) with their CameraInfo at ``--rate``, each stamped with its publication time, and at
each of ``--onsets`` onsets a sphere appears 0.3 m in front of the tool. The first control
cycle that uses that frame is the first with an obstacle in range, and the controller
publishes its status change (AVOIDING, std_msgs/Int8 on ~/status, from the control thread
right after the command of that cycle; ESCAPING instead where the escape sees the sphere's
sudden appearance as a fast approach, or SSM's statuses). So

    capture-to-command = receipt of that status - stamp of the first frame with the sphere

covers depth_ingest, cloud_filter, the controller's obstacle indexing, the wait for the next
500 Hz cycle, the cycle itself and one DDS hop back to the bench (~0.1-0.5 ms on loopback,
not subtracted). ``clear_ms`` is the same for the sphere leaving (status back to NORMAL),
``cloud_ms`` the stamp to the arrival of the filtered cloud here. The status is the most
severe condition of the cycle, so a cycle that is also stale shows AVOIDING only later: such
onsets are the long tail of ``latency_samples_ms``.

Also reported: each node's rate while measuring (joint_states and the commands counted here,
the perception nodes' frame counters, the controller's loop cycles), each process's CPU share
and real-time scheduling (tools/_live_report.py), the loop's verdict as in dia10-demo, and
first, before any node starts, the simulated camera's cost per frame before and after its
compiled ray caster: ``--camera-pairs`` frames of the demo scene, each rendered by the numpy
reference and by the kernel in turn (alternating which goes first), the images compared.
Targets on a quiet 2-core machine: capture-to-command p50 <= 15 ms, p99 <= 30 ms.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
import signal
import tempfile
import threading
import time
from typing import Any

import numpy as np
import yaml

from ._bench_probe import NS
from ._bench_probe import Probe as _Probe

BENCH_CAMERA = 'bench/sim_camera'
# The controller's reaction to an obstacle in range: AVOIDING, or ESCAPING when it turns away
# from a fast obstacle (the sphere appears at once), or speed and separation monitoring's.
REACTIONS = {1, 10, 8, 9, 11}  # AVOIDING, ESCAPING, PROTECTIVE_STOP, SPEED_REDUCED, EVADING
LATENCY_TARGETS_MS = {'p50': 15.0, 'p99': 30.0}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('--onsets', type=int, default=30, help='obstacle appearances measured')
    p.add_argument('--profile', default='', help='profile of the nodes (default sim_cell, '
                   'with --udp sim_cell_udp)')
    p.add_argument('--udp', action='store_true',
                   help='the arm over the HSC UDP link (mock_nx100 + hsc_bridge)')
    p.add_argument('--no-sim-camera', action='store_true',
                   help="leave the profile's sim_camera out (the bench's frames only)")
    p.add_argument('--camera-pairs', type=int, default=30,
                   help='frames rendered by each ray caster for the camera cost (0: skip)')
    p.add_argument('--rate', type=float, default=30.0, help='depth frame rate (Hz)')
    p.add_argument('--width', type=int, default=320, choices=(320, 640), help='image width')
    p.add_argument('--hold', type=float, default=0.4,
                   help='seconds the sphere stays, and stays away, after each change')
    p.add_argument('--startup-timeout', type=float, default=90.0,
                   help='longest wait for the nodes (s)')
    p.add_argument('--sched', action='append', default=[], metavar='NODE=PRIO[@CPUS]',
                   help='every thread of a node process (tool: the bench, the camera of the '
                   'pipeline) under SCHED_FIFO PRIO (0: unchanged) and, with @CPUS, on those '
                   'CPUs, over the default plan of dia10-demo; none: no plan (repeatable)')
    p.add_argument('--log', default='', help="file for the nodes' output (default: a "
                   'temporary file, named in the result)')


def _robot(profile):
    from dia10_avoidance.core.model.loading import load_robot

    robot = profile.robot
    model = load_robot(robot)
    q = model.neutral()
    q[model.joint_index(robot.joints)] = robot.start_configuration
    return model, q


def _frames(profile, width: int):
    """(camera, empty frame, frame with the sphere, sphere centre): 16UC1 arrays."""
    from ..sim.depth_render import DepthCamera, Sphere, robot_primitives, room, to_16uc1

    model, q = _robot(profile)
    ingest = profile.sections.get('depth_ingest')
    position = ingest.camera_position if ingest else (2.25, 0.0, 0.96)
    camera = DepthCamera.kinect(width, position)
    tool = model.compute(q, jacobians=False).tool_position
    centre = tool + np.array([0.3, -0.1, 0.0])  # in front of the tool, toward the camera
    scene = robot_primitives(model, q) + room()
    empty = to_16uc1(camera.render(scene), 0.8, 4.0)
    with_sphere = to_16uc1(camera.render([*scene, Sphere(tuple(centre), 0.1)]), 0.8, 4.0)
    assert np.count_nonzero(empty != with_sphere) > 100, 'the sphere is not in view'
    return camera, empty, with_sphere, centre


def camera_cost(profile, pairs: int) -> dict[str, Any]:
    """Per-frame cost (ms, CPU time of this thread and wall time) of the simulated camera's
    frame (scene, ray cast, noise, 16UC1) and of its ray cast alone (scene included), numpy
    reference vs compiled kernel, in alternating pairs over the scenario's time; whether
    every pair gave the same image. CPU time is what a frame costs the machine; wall time
    also counts the time other processes held the core."""
    from ..nodes.sim_camera import load_crowd
    from ..sim.camera_frame import CellCamera

    cfg = profile['sim_camera']
    model, q = _robot(profile)
    crowd = load_crowd(cfg.scenario_file)
    cell = CellCamera.from_config(cfg, model, crowd)
    cell.frame(q, 0.0)  # compile / load the kernel before timing
    span = max(crowd.end_time, 1.0)
    times: dict[str, list[float]] = {}
    equal = True
    for k in range(pairs):
        t = span * k / max(1, pairs)
        images = {}
        for reference in ((True, False) if k % 2 == 0 else (False, True)):
            name = 'numpy' if reference else 'kernel'
            for what, work in (
                    ('frame', lambda r=reference, t=t: cell.frame(q, t, reference=r)),
                    ('render', lambda r=reference, t=t: cell.camera.render(cell.scene(q, t),
                                                                           reference=r))):
                c0, w0 = time.thread_time(), time.perf_counter()
                got = work()
                times.setdefault(f'{what}_{name}_cpu', []).append(
                    1e3 * (time.thread_time() - c0))
                times.setdefault(f'{what}_{name}_wall', []).append(
                    1e3 * (time.perf_counter() - w0))
                if what == 'frame':
                    images[name] = got
        equal = equal and np.array_equal(images['numpy'], images['kernel'])
    out: dict[str, Any] = {k: _stats(np.array(v)) for k, v in times.items()}
    out.update(pairs=pairs, images_equal=bool(equal), resolution=cfg.resolution,
               people=len(crowd.people))
    return out


def _live_profile(args, work: Path) -> tuple[Path, list[str], Any]:
    """The profile the bench starts: sim_camera on the side topics (or left out)."""
    from dia10_avoidance.core.config.profile import load_profile

    from .bringup import profile_path

    base = profile_path(args.profile or ('sim_cell_udp' if args.udp else 'sim_cell'))
    doc = yaml.safe_load(base.read_text(encoding='utf-8'))
    nodes = list(doc['bringup']['ros__parameters']['nodes'])
    if args.no_sim_camera:
        nodes = [n for n in nodes if n.partition('=')[2 if '=' in n else 0] != 'sim_camera']
        doc.pop('sim_camera', None)
    else:
        sim = doc.setdefault('sim_camera', {}).setdefault('ros__parameters', {})
        sim.update(image_topic=f'{BENCH_CAMERA}/image_raw',
                   camera_info_topic=f'{BENCH_CAMERA}/camera_info')
    doc['bringup']['ros__parameters']['nodes'] = nodes
    # The bench's frames show the robot at q0: an arm that gives way by centimetres (the
    # yielding reference, the escape) would leave its q0 image behind as a phantom obstacle.
    # Without them it moves by at most v_max / K_p = 5 mm (eq. 22), inside the padding.
    ctrl = doc.setdefault('controller', {}).setdefault('ros__parameters', {})
    ctrl.setdefault('ee_yield', {})['enabled'] = False
    ctrl.setdefault('escape', {})['enabled'] = False
    path = work / 'profile.yaml'
    path.write_text(yaml.safe_dump(doc), encoding='utf-8')
    return path, nodes, load_profile(path)


def run(args: argparse.Namespace) -> dict[str, Any]:
    from .bringup import bringup_section, check_installed

    say = _say()
    work = Path(tempfile.mkdtemp(prefix='dia10_bench_pipeline_'))
    path, nodes, profile = _live_profile(args, work)
    config = bringup_section(path)
    check_installed(config.launches())
    out: dict[str, Any] = {}
    if args.camera_pairs > 0 and 'sim_camera' in profile.sections:
        out['camera_cost_ms'] = cost = camera_cost(profile, args.camera_pairs)
        say(_cost_line(cost))
    camera, empty, with_sphere, centre = _frames(profile, args.width)
    from ._live_run import private_domain

    domain, lock = private_domain()
    say(f'nodes {", ".join(nodes)} on ROS_DOMAIN_ID {domain}; {args.onsets} onsets of a '
        f'sphere at {np.round(centre, 3).tolist()} m, frames {camera.model.width} x '
        f'{camera.model.height} at {args.rate:g} Hz')
    try:
        result, code, probe, rec = _live(args, path, config, profile, domain,
                                         (camera, empty, with_sphere), say)
    finally:
        lock.close()
    out.update(_results(args, result, probe, rec, profile))
    out.update(nodes=nodes, nodes_exit_ok=code == 0, log=result['log'],
               resolution=f'{camera.model.width}x{camera.model.height}',
               frames_published=probe.published, rate_hz=args.rate,
               onsets_requested=args.onsets)
    for line in _report_lines(out):
        say(line)
    return out


def _live(args, path: Path, config, profile, domain: int, frames, say):
    """Run the nodes, the bench camera, the recorder and the CPU monitor; measure."""
    from ._demo_record import DdsRecorder
    from ._live_report import DEFAULT_PLAN, CpuMonitor, bringup_pids, parse_plan
    from ._live_run import run_logged
    from .bringup import Bringup

    probe = _Probe(domain, *frames, args.rate)
    ctrl = profile['controller']
    recorder = DdsRecorder(domain, profile.robot.joints, ctrl.topics.command)
    bringup = Bringup(path, config)
    nodes = bringup_pids(bringup)
    monitor = CpuMonitor(lambda: {**nodes(), 'tool': os.getpid()},
                         plan=parse_plan(args.sched, DEFAULT_PLAN))
    result: dict[str, Any] = {'onsets': [], 'monitor': monitor.start()}
    worker = threading.Thread(target=_measure, args=(probe, recorder.rec, bringup, args, say,
                                                     result), daemon=True)
    log_path = Path(args.log) if args.log else path.parent / 'nodes.log'
    result['log'] = str(log_path)
    code = run_logged(bringup, log_path, worker)
    worker.join(timeout=5.0)
    result.setdefault('cpu', monitor.stop())
    probe.close()
    recorder.close()
    return result, code, probe, recorder.rec


def _results(args, result: dict, probe, rec, profile) -> dict[str, Any]:
    from ._demo_summary import timing
    from ._live_report import verdict

    lat = np.array([o['latency_ms'] for o in result['onsets'] if o.get('latency_ms')])
    clear = np.array([o['clear_ms'] for o in result['onsets'] if o.get('clear_ms')])
    out: dict[str, Any] = {
        'latency_ms': _stats(lat), 'clear_ms': _stats(clear),
        'cloud_ms': _stats(np.array(probe.cloud_ms)), 'onsets_measured': int(lat.size),
        'latency_samples_ms': [round(float(v), 2) for v in lat], 'cpu': result['cpu']}
    if 'error' in result:
        out['error'] = result['error']
    span = result.get('span')
    if span is not None:
        cam = profile.sections.get('sim_camera')
        rec.start_ns = span[0]
        t = timing(rec, span[0], (span[1] - span[0]) / NS, cam.rate_hz if cam else None)
        out.update({k: t[k] for k in ('rates_hz', 'controller_loop', 'controller_status_share',
                                      'camera_share', 'perception', 'obstacle_age_ms')
                    if k in t})
        out['verdict'], out['realtime_ok'] = verdict(
            out['controller_loop'], out['controller_status_share'], out.get('camera_share'),
            result['cpu'].get('machine_busy'))
    return out


def _cost_line(c: dict[str, Any]) -> str:
    def ms(key: str) -> str:
        return f'{c[key]["p50"]:.2f}'
    return (f'camera cost per {c["resolution"]} frame, CPU ms p50 ({c["pairs"]} pairs, '
            f'{c["people"]} person(s)): numpy {ms("frame_numpy_cpu")} (ray cast '
            f'{ms("render_numpy_cpu")}), compiled {ms("frame_kernel_cpu")} (ray cast '
            f'{ms("render_kernel_cpu")}); wall ms p50 numpy {ms("frame_numpy_wall")}, '
            f'compiled {ms("frame_kernel_wall")}; images '
            f'{"identical" if c["images_equal"] else "DIFFERENT"}')


def _report_lines(out: dict[str, Any]) -> list[str]:
    from ._live_report import format_cpu

    lat = out['latency_ms']
    ok = lat['p50'] <= LATENCY_TARGETS_MS['p50'] and lat['p99'] <= LATENCY_TARGETS_MS['p99']
    lines = [f'capture -> first command (status AVOIDING): p50 {lat["p50"]:.1f} ms, p99 '
             f'{lat["p99"]:.1f} ms, max {lat["max"]:.1f} ms over {lat["n"]} onsets '
             f'({"ok" if ok else "MISS"}: targets p50 <= 15 ms, p99 <= 30 ms); obstacle '
             f'gone -> NORMAL p50 {out["clear_ms"]["p50"]:.1f} ms; capture -> filtered cloud '
             f'p50 {out["cloud_ms"]["p50"]:.1f} ms']
    age = out.get('obstacle_age_ms', {})
    if age.get('capture_to_command_p50') is not None:
        lines.append('every cloud, capture (its stamp) -> first command that used it, as the '
                     f'controller measures it: p50 {age["capture_to_command_p50"]:.1f} ms, '
                     f'p99 {age["capture_to_command_p99"]:.1f} ms')
    rates = {k: v for k, v in out.get('rates_hz', {}).items() if v is not None}
    if rates:
        lines.append('rates: ' + ', '.join(f'{k} {v:.1f} Hz' for k, v in rates.items()))
    lines += ['CPU share per process:', *format_cpu(out['cpu'])]
    lines += ['real time:', *out.get('verdict', [])]
    return lines


def _stats(a: np.ndarray) -> dict[str, float]:
    if a.size == 0:
        return {'p50': math.nan, 'p99': math.nan, 'max': math.nan, 'mean': math.nan, 'n': 0}
    return {'p50': float(np.percentile(a, 50)), 'p99': float(np.percentile(a, 99)),
            'max': float(a.max()), 'mean': float(a.mean()), 'n': int(a.size)}


def _say():
    import sys

    stream = sys.stdout

    def say(text: str) -> None:
        print(f'[bench pipeline] {text}', file=stream, flush=True)
    return say


def _measure(probe: _Probe, rec, bringup, args, say, result: dict) -> None:
    """The onsets; then, with the nodes still running, the last diagnostics and CPU sample;
    then stop bringup (SIGINT)."""
    from dia10_avoidance.core.control.status import ControllerStatus

    normal = int(ControllerStatus.NORMAL)
    try:
        if probe.wait_status(normal, 0, args.startup_timeout) is None:
            result['error'] = f'the controller did not report NORMAL within ' \
                              f'{args.startup_timeout:g} s'
            say(result['error'])
            return
        say('controller NORMAL with the empty scene; measuring')
        result['monitor'].mark()
        start = time.time_ns()
        for k in range(args.onsets):
            if bringup.stop_reason:
                return
            result['onsets'].append(_onset(probe, args.hold))
            if (k + 1) % 10 == 0:
                say(f'{k + 1} of {args.onsets} onsets')
        result['span'] = (start, time.time_ns())
        rec.wait_diagnostics(result['span'][1], 3.0, lambda: bool(bringup.stop_reason))
        result['cpu'] = result['monitor'].stop()
    finally:
        os.kill(os.getpid(), signal.SIGINT)


def _onset(probe: _Probe, hold: float) -> dict[str, Any]:
    """Show the sphere, time the AVOIDING status; hide it, time the NORMAL status."""
    from dia10_avoidance.core.control.status import ControllerStatus

    time.sleep(hold)
    probe.show = True
    onset = _wait_value(probe, True)
    seen = probe.wait_status(REACTIONS, onset, 3.0)
    entry: dict[str, Any] = {'latency_ms': None if seen is None else (seen - onset) / 1e6}
    time.sleep(hold)
    probe.show = False
    gone = _wait_value(probe, False)
    back = probe.wait_status(int(ControllerStatus.NORMAL), gone, 3.0)
    entry['clear_ms'] = None if back is None else (back - gone) / 1e6
    return entry


def _wait_value(probe: _Probe, show: bool) -> int:
    """Stamp (ns) of the first frame published with the sphere shown (or gone again)."""
    while True:
        with probe.cv:
            if show and probe.sphere_since is not None:
                return probe.sphere_since
            if not show and probe.sphere_since is None:
                return probe._last_clear
        time.sleep(0.001)
