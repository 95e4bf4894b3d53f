"""The controller node's messages built from a cycle's output: diagnostics and RViz markers
(pure functions of core objects; the node publishes them)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point
import numpy as np
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from dia10_avoidance.core.control.controller import ControlOutput
from dia10_avoidance.core.control.loop_timing import loop_timing
from dia10_avoidance.core.control.obstacles import ObstacleSet
from dia10_avoidance.core.control.status import ControllerStatus, flag_names

LEVEL = {
    ControllerStatus.NORMAL: DiagnosticStatus.OK,
    ControllerStatus.AVOIDING: DiagnosticStatus.OK,
    ControllerStatus.DECELERATING_SINGULARITY: DiagnosticStatus.WARN,
    ControllerStatus.JOINT_LIMIT: DiagnosticStatus.WARN,
    ControllerStatus.OBSTACLE_STALE: DiagnosticStatus.WARN,
    ControllerStatus.JOINT_STATE_STALE: DiagnosticStatus.ERROR,
    ControllerStatus.PAUSED: DiagnosticStatus.WARN,
    ControllerStatus.HALTED: DiagnosticStatus.WARN,
    ControllerStatus.PROTECTIVE_STOP: DiagnosticStatus.WARN,
    ControllerStatus.SPEED_REDUCED: DiagnosticStatus.OK,
    ControllerStatus.ESCAPING: DiagnosticStatus.OK,
    ControllerStatus.EVADING: DiagnosticStatus.WARN,
}



def goal_pose(msg, base_frame: str) -> tuple[np.ndarray, np.ndarray, str | None]:
    """Position, quaternion [x, y, z, w] and what is wrong with a goal PoseStamped (None:
    usable): another frame, not finite, or a quaternion norm off 1 by more than 0.01."""
    p, o = msg.pose.position, msg.pose.orientation
    position = np.array([p.x, p.y, p.z])
    quat = np.array([o.x, o.y, o.z, o.w])
    norm = float(np.linalg.norm(quat))
    problem = None
    if msg.header.frame_id not in ('', base_frame):
        problem = f'frame {msg.header.frame_id!r} is not {base_frame!r}'
    elif not (np.isfinite(position).all() and np.isfinite(quat).all()):
        problem = 'not finite'
    elif abs(norm - 1.0) > 0.01:
        problem = f'quaternion norm {norm:.4f} is not 1'
    return position, quat, problem


def obstacle_values(handover_ms: list[float], capture_ms: list[float],
                    obstacles: ObstacleSet | None, monitor: ObstacleSet | None,
                    now: float) -> dict[str, object]:
    """The obstacle inputs' figures: hand-over time, capture (the depth image's stamp) to
    the first command that used each cloud (p50, p99), counts and ages of the newest sets."""
    values: dict[str, object] = {}
    if handover_ms:
        values['obstacles.handover_max_ms'] = max(handover_ms)
    if capture_ms:
        p50, p99 = np.percentile(np.array(capture_ms), [50.0, 99.0])
        values['obstacles.capture_to_command_p50_ms'] = float(p50)
        values['obstacles.capture_to_command_p99_ms'] = float(p99)
    for name, s in (('obstacles', obstacles), ('monitor', monitor)):
        if s is not None:
            values[f'{name}.count'] = len(s)
            values[f'{name}.points'] = s.count
            values[f'{name}.age_s'] = s.age(now)
    return values


def cycle_values(out: ControlOutput | None, values: dict[str, object]) -> tuple[int, str]:
    """The level and message of the control loop's status; the cycle's figures added to
    ``values``."""
    level = DiagnosticStatus.STALE
    message = 'no cycle yet'
    if out is not None:
        level = LEVEL[out.status]
        message = out.status.name + (f': {out.reason}' if out.reason else '')
        values['status.code'] = int(out.status)
        values['status.name'] = out.status.name
        values['status.flags'] = ' '.join(flag_names(out.flags))
        values['speed_scale'] = out.speed_scale
        if out.frame is not None:
            values['error.position_m'] = float(np.linalg.norm(out.position_error))
            values['error.orientation'] = float(np.linalg.norm(out.orientation_error))
            values['sigma_min'] = out.sigma_min
            values['command.max_rad_s'] = float(np.abs(out.u).max())
        if out.links is not None:
            values['clearance.links_m'] = float(out.links.clearance.min())
        if out.ee is not None:
            values['clearance.tool_m'] = out.ee.clearance
    return level, message


def control_markers(out: ControlOutput, radii: np.ndarray, base_frame: str, stamp: Time,
                    pause: Callable[[], None],
                    seen_edges: np.ndarray | None = None) -> MarkerArray:
    """Control spheres, nearest-obstacle vectors, the repulsive velocity and the reference
    point of one cycle, and the edges (k x 2 x 3, :func:`seen_volume_edges`) of the
    cameras' seen volume that the yield and the escape keep the arm in (with
    ``unseen.enabled``); ``pause`` is called between the pieces of the work."""
    markers = MarkerArray()
    if seen_edges is not None:
        frusta = Marker(ns='seen_volume', id=0, type=Marker.LINE_LIST, action=Marker.ADD)
        frusta.scale.x = 0.004
        frusta.color = ColorRGBA(r=0.6, g=0.6, b=0.6, a=0.8)
        frusta.points = [to_point(p) for p in seen_edges.reshape(-1, 3)]
        markers.markers.append(frusta)
    # One SPHERE_LIST per sphere radius (a list has one scale).
    for marker_id, r in enumerate(np.unique(radii)):
        m = Marker(ns='control_spheres', id=marker_id, type=Marker.SPHERE_LIST,
                   action=Marker.ADD)
        m.scale.x = m.scale.y = m.scale.z = float(2 * r)
        m.color = ColorRGBA(r=0.2, g=0.6, b=1.0, a=0.35)
        m.points = [to_point(c) for c in out.frame.centres[radii == r]]
        markers.markers.append(m)
    lines = Marker(ns='nearest_obstacles', id=0, type=Marker.LINE_LIST, action=Marker.ADD)
    lines.scale.x = 0.005
    lines.color = ColorRGBA(r=1.0, g=0.5, b=0.0, a=1.0)
    if out.links is not None:
        for sphere, point in zip(out.links.spheres, out.links.points, strict=True):
            lines.points += [to_point(out.frame.centres[sphere]), to_point(point)]
    if out.ee is not None:
        for point in out.ee.points:
            lines.points += [to_point(out.frame.tool_position), to_point(point)]
    markers.markers.append(lines)
    pause()
    arrow = Marker(ns='repulsion', id=0, type=Marker.ARROW, action=Marker.ADD)
    arrow.scale.x, arrow.scale.y, arrow.scale.z = 0.01, 0.02, 0.03
    arrow.color = ColorRGBA(r=1.0, g=0.0, b=0.0, a=1.0)
    f_r = np.zeros(3) if out.ee is None else out.ee.f_r
    if out.escape is not None:  # the reaction as turned by the escape law
        f_r = out.escape.velocity
    tip = out.frame.tool_position + f_r  # 1 m per m/s
    arrow.points = [to_point(out.frame.tool_position), to_point(tip)]
    if not np.any(f_r):
        arrow.action = Marker.DELETE
    markers.markers.append(arrow)
    ref = Marker(ns='reference', id=0, type=Marker.SPHERE, action=Marker.ADD)
    ref.scale.x = ref.scale.y = ref.scale.z = 0.02
    ref.color = ColorRGBA(r=0.1, g=0.9, b=0.1, a=0.8)
    if out.reference is not None:
        ref.pose.position = to_point(out.reference.position)
    ref.pose.orientation.w = 1.0
    markers.markers.append(ref)
    for m in markers.markers:
        m.header.frame_id = base_frame
        m.header.stamp = stamp
        if m.type != Marker.SPHERE:
            m.pose.orientation.w = 1.0
    return markers


def to_point(p: np.ndarray) -> Point:
    return Point(x=float(p[0]), y=float(p[1]), z=float(p[2]))


def text(value: object) -> str:
    if isinstance(value, float):
        return f'{value:.6g}'
    return str(value)


def ssm_status(out: ControlOutput | None) -> DiagnosticStatus:
    """Speed and separation monitoring (S1-S8): its state, S_p and the terms behind it."""
    status = DiagnosticStatus(name='controller: speed and separation monitoring',
                              hardware_id='controller')
    ssm = None if out is None else out.ssm
    if ssm is None:
        status.level = DiagnosticStatus.STALE
        status.message = 'no monitored cycle yet'
        return status
    status.level = ssm.level
    status.message = f'{ssm.state.name}: {ssm.message}'
    t = ssm.terms
    values = {'state': ssm.state.name, 'state.code': ssm.code, 'scale': ssm.scale,
              'separation_m': ssm.separation, 'protective_distance_m': ssm.protective_distance,
              'person_speed_m_s': t.person_speed, 'person_speed_known': t.person_speed_known,
              'closing_speed_m_s': t.closing_speed, 'robot_speed_m_s': t.robot_speed,
              'S_h_m': t.s_h, 'S_r_m': t.s_r, 'S_s_m': t.s_s, 'C_m': t.c, 'Z_d_m': t.z_d,
              'Z_r_m': t.z_r, 'stopped_for_s': ssm.stopped_for, 'protective_stops': ssm.stops}
    status.values = [KeyValue(key=k, value=text(v)) for k, v in values.items()]
    return status


def tracking_status(out: ControlOutput | None, obstacles: ObstacleSet) -> DiagnosticStatus:
    """Obstacle tracking and the escape law: tracks, their speeds, the escape rotation."""
    motion = obstacles.motion
    status = DiagnosticStatus(name='controller: obstacle tracking and escape',
                              hardware_id='controller', level=DiagnosticStatus.OK)
    values: dict[str, object] = {}
    if motion is None:
        status.message = 'no tracked obstacle set yet'
    else:
        confirmed = int(motion.confirmed.sum())
        status.message = f'{confirmed} confirmed tracks of {len(motion.ids)}'
        values.update({'tracks': len(motion.ids), 'tracks.confirmed': confirmed,
                       'tracks.max_speed_m_s': motion.max_confirmed_speed,
                       'tracks.tentative_in_view': motion.tentative_in_view})
    esc = None if out is None else out.escape
    if esc is not None:
        values.update({'escape.weight': esc.weight,
                       'escape.target_angle_deg': np.degrees(esc.target_angle),
                       'escape.rotation_deg': np.degrees(esc.rotation)})
    status.values = [KeyValue(key=k, value=text(v)) for k, v in values.items()]
    return status


def loop_values(loop: Any, period_ms: float, callbacks_realtime: str | None,
                pause: Callable[[], None]) -> dict[str, object]:
    """The control loop's diagnostic values (its timing, errors and scheduling); ``pause``
    lets the 500 Hz loop run between the pieces."""
    stats = loop.stats
    pause()
    values: dict[str, object] = {f'loop.{k}': v for k, v in stats.summary().items()}
    pause()
    periods, _, lateness = stats.samples()
    values.update({f'loop.{k}': v for k, v in loop_timing(periods, lateness,
                                                            period_ms).items()})
    pause()
    values['loop.errors'] = loop.errors
    values['loop.realtime'] = (loop.realtime_error or
                               ('SCHED_FIFO' if loop.realtime_active else 'off'))
    values['callbacks.realtime'] = callbacks_realtime or 'off'
    return values


def diagnostics_array(level: int, message: str, values: dict[str, object],
                      out: ControlOutput | None, ssm: bool, tracked: ObstacleSet | None,
                      stamp: Time) -> DiagnosticArray:
    """The controller's /diagnostics: the loop status, with SSM the monitor's, with the
    tracker (``tracked``: the set it ran on) the tracking's."""
    status = DiagnosticStatus(level=level, name='controller: control loop',
                              hardware_id='controller', message=message,
                              values=[KeyValue(key=k, value=text(v)) for k, v in values.items()])
    msg = DiagnosticArray(status=[status])
    if ssm:
        msg.status.append(ssm_status(out))
    if tracked is not None:
        msg.status.append(tracking_status(out, tracked))
    msg.header.stamp = stamp
    return msg
