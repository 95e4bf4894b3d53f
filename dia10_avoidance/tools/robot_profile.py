"""dia10-robot-profile: a starter profile for another arm, written from its URDF.

  dia10-robot-profile URDF --tool FRAME [--base FRAME] [--joints J ...] [--controlled J ...]
                      [--package-dir DIR ...] --output profile.yaml [--png spheres.png]

The profile holds the robot section (the joints, their limits as comments, a start
configuration in the middle of every controlled joint's range, at least 15 % of the range
from either limit, every other joint locked at 0 or its nearest limit), the controller's
goal at the start pose, and camera placeholders (a Kinect 2 m in front of the tool, looking
at it) for
depth_ingest and sim_camera. It prints, and writes as comments, the body as the filter and
the controller see it: per link the capsules fitted to its meshes and boxes, the spheres
they become, the vertices' margin inside them and their volume over the convex hull. The
PNG shows the spheres at the start configuration. Edit the profile before use: the camera
pose, the controlled chain and the start configuration are guesses.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import replace
import math
from pathlib import Path
import sys

import numpy as np
import yaml

from dia10_avoidance.core.config.robot import RobotConfig
from dia10_avoidance.core.model.body import sphere_layout
from dia10_avoidance.core.model.kinematics import matrix_to_quaternion
from dia10_avoidance.core.model.loading import load_robot, resolve_meshes, urdf_source
from dia10_avoidance.core.model.shape_fit import hull_volume, union_volume

MARGIN = 0.15  # share of a joint's range kept between the start configuration and a limit


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='dia10-robot-profile', description=__doc__.split('\n\n')[0],
                                epilog=__doc__.split('\n\n', 1)[1],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('urdf', help='URDF file or package:// URI')
    p.add_argument('--tool', required=True, help='tool frame (a link or frame of the URDF)')
    p.add_argument('--base', default='', help='base frame (default: the URDF root link)')
    p.add_argument('--joints', nargs='+', default=None,
                   help='joints published in joint_states (default: the chain base -> tool)')
    p.add_argument('--controlled', nargs='+', default=None,
                   help='controlled joints (default: --joints)')
    p.add_argument('--package-dir', action='append', default=[],
                   help='folder searched for package:// URIs (repeatable)')
    p.add_argument('--spacing', type=float, default=0.1, help='sphere spacing (m)')
    p.add_argument('--output', required=True, help='profile YAML to write')
    p.add_argument('--png', default='', help='picture of the body spheres to write')
    return p


def _chain(model, tool: str) -> list[str]:
    """The movable joints from the root to the tool frame."""
    joint = model.frames[model.getFrameId(tool)].parentJoint
    return [model.names[j] for j in model.supports[joint] if j > 0]


def start_configuration(lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """The middle of every range (0 for an unbounded joint), kept MARGIN from the limits."""
    finite = np.isfinite(lower) & np.isfinite(upper)
    mid = np.where(finite, 0.5 * (lower + upper), 0.0)
    span = np.where(finite, upper - lower, 0.0)
    return np.clip(mid, lower + MARGIN * span, upper - MARGIN * span)


def body_report(robot, cfg: RobotConfig, spacing: float) -> list[dict]:
    """Per link: shapes, spheres, the worst vertex margin and the volume over its hull."""
    import pinocchio as pin

    xml, path = urdf_source(cfg)
    xml = resolve_meshes(xml, cfg.package_dirs, path.parent if path else None)
    full = pin.buildModelFromXML(xml)
    geom = pin.buildGeomFromUrdfString(full, xml, pin.GeometryType.COLLISION)
    from dia10_avoidance.core.model.collision_shapes import mesh_arrays
    from dia10_avoidance.core.model.shape_fit import coverage

    rows = []
    links = sorted({s.link for s in robot.shapes})
    for link in links:
        shapes = [s for s in robot.shapes if s.link == link]
        layout = sphere_layout(shapes, spacing)
        points = []
        for g in geom.geometryObjects:
            frame = full.frames[g.parentFrame]
            if frame.name != link or type(g.geometry).__name__ in ('Cylinder', 'Capsule',
                                                                    'Sphere'):
                continue
            reduced = robot.model.frames[robot.model.getFrameId(link)]
            vertices, _ = mesh_arrays(g.geometry)
            points += [reduced.placement.act(frame.placement.actInv(g.placement.act(v)))
                       for v in vertices]
        row = {'link': link, 'shapes': len(shapes), 'spheres': len(layout)}
        if points:
            pts = np.array(points)
            row['margin_m'] = round(-coverage(pts, layout.local, layout.local,
                                              layout.radii), 4)
            hull = hull_volume(pts)
            if hull > 0:
                volume = union_volume(layout.local, layout.local, layout.radii)
                row['volume_over_hull'] = round(volume / hull, 2)
        rows.append(row)
    return rows


def profile_document(cfg: RobotConfig, robot, goal: tuple, camera: list) -> dict:
    robot_section = {'urdf_file': cfg.urdf_file, 'package_dirs': list(cfg.package_dirs),
                     'base_frame': cfg.base_frame, 'tool_frame': cfg.tool_frame,
                     'joints': list(cfg.joints), 'controlled_joints': list(cfg.controlled_joints),
                     'start_configuration': [round(float(v), 6)
                                             for v in cfg.start_configuration],
                     'sphere_spacing': cfg.sphere_spacing}
    if cfg.locked_joints:
        robot_section['locked_joints'] = list(cfg.locked_joints)
        robot_section['locked_positions'] = [round(float(v), 6) for v in cfg.locked_positions]
    rpy = [-math.pi / 2, 0.0, math.pi / 2]  # optical z along -x: looking back at the robot

    def cam() -> dict:
        return {'camera_position': list(camera), 'camera_rpy': list(rpy)}

    return {
        '/**': {'ros__parameters': {'robot': robot_section}},
        'controller': {'ros__parameters': {'goal_position': list(goal[0]),
                                           'goal_orientation': list(goal[1])}},
        'depth_ingest': {'ros__parameters': cam()},
        'sim_camera': {'ros__parameters': cam()},
    }


def build(args: argparse.Namespace) -> tuple[str, dict]:
    """The profile text and a summary."""
    import pinocchio as pin

    base = RobotConfig(urdf_file=args.urdf, package_dirs=tuple(args.package_dir))
    xml, _ = urdf_source(base)
    full = pin.buildModelFromXML(xml)
    if not full.existFrame(args.tool):
        raise ValueError(f'--tool {args.tool!r} is not a frame of the URDF')
    root = args.base or full.frames[1].name  # frames[0] is Pinocchio's universe
    joints = tuple(args.joints or _chain(full, args.tool))
    controlled = tuple(args.controlled or joints)
    ids = [full.getJointId(j) for j in joints]
    lower = np.array([full.lowerPositionLimit[full.joints[i].idx_q] for i in ids])
    upper = np.array([full.upperPositionLimit[full.joints[i].idx_q] for i in ids])
    start = start_configuration(lower, upper)
    locked = [j for j in range(1, full.njoints) if full.names[j] not in joints]
    locked_values = [float(np.clip(0.0, full.lowerPositionLimit[full.joints[j].idx_q],
                                   full.upperPositionLimit[full.joints[j].idx_q]))
                     if full.joints[j].nq == 1 else 0.0 for j in locked]
    cfg = replace(base, base_frame=root, tool_frame=args.tool, joints=joints,
                  controlled_joints=controlled, start_configuration=tuple(start),
                  sphere_spacing=args.spacing,
                  locked_joints=tuple(full.names[j] for j in locked),
                  locked_positions=tuple(locked_values))
    robot = load_robot(cfg)
    q = robot.neutral()
    q[robot.joint_index(joints)] = start
    state = robot.compute(q)
    goal = (tuple(round(float(v), 6) for v in state.tool_position),
            tuple(round(float(v), 6) for v in matrix_to_quaternion(state.tool_rotation)))
    camera = [round(float(state.tool_position[0]) + 2.0, 3),
              round(float(state.tool_position[1]), 3), round(float(state.tool_position[2]), 3)]
    report = body_report(robot, cfg, args.spacing)
    sigma = np.linalg.svd(state.jacobian, compute_uv=False)
    header = [f'# Starter profile of {args.urdf} (dia10-robot-profile): edit before use.',
              '# joint limits (rad or m): ' + ', '.join(
                  f'{j} [{lo:.3f}, {hi:.3f}]' for j, lo, hi in zip(joints, lower, upper,
                                                                  strict=True)),
              f'# start: {MARGIN:.0%} of each range or more from the limits; smallest '
              f'singular value of J there: {sigma.min():.3f}',
              '# camera_position / camera_rpy: placeholders (2 m in front of the tool)',
              '# body (link: shapes, spheres, vertex margin m, volume over convex hull):']
    header += [f'#   {r["link"]}: {r["shapes"]}, {r["spheres"]}, {r.get("margin_m", "-")}, '
               f'{r.get("volume_over_hull", "-")}' for r in report]
    text = '\n'.join(header) + '\n' + yaml.safe_dump(
        profile_document(cfg, robot, goal, camera), sort_keys=False, default_flow_style=None)
    if args.png:
        draw(robot, q, args.spacing, Path(args.png))
    return text, {'joints': list(joints), 'links': report, 'output': args.output,
                  'spheres': sum(r['spheres'] for r in report)}


def draw(robot, q: np.ndarray, spacing: float, path: Path) -> None:
    """The body spheres at ``q``, seen from two sides."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    layout = sphere_layout(robot.shapes, spacing)
    centres = layout.centres(robot.compute(q, jacobians=False))
    # each sphere as its three great circles, all in one polyline (NaN-separated)
    t = np.append(np.linspace(0.0, 2.0 * np.pi, 25), np.nan)
    c, s = np.cos(t), np.sin(t)
    rings = np.concatenate([np.stack(ring, axis=1) for ring in
                            ((c, s, 0 * t), (c, 0 * t, s), (0 * t, c, s))])  # (78, 3)
    lines = (centres[:, None, :] + layout.radii[:, None, None] * rings[None]).reshape(-1, 3)
    fig = plt.figure(figsize=(10, 5))
    for k, (elev, azim) in enumerate(((20, -60), (20, 30))):
        ax = fig.add_subplot(1, 2, k + 1, projection='3d')
        ax.plot(lines[:, 0], lines[:, 1], lines[:, 2], linewidth=0.5, color='tab:blue')
        lo, hi = centres.min(axis=0) - 0.2, centres.max(axis=0) + 0.2
        half = float((hi - lo).max()) / 2
        mid = (lo + hi) / 2
        ax.set(xlim=(mid[0] - half, mid[0] + half), ylim=(mid[1] - half, mid[1] + half),
               zlim=(mid[2] - half, mid[2] + half), xlabel='x (m)', ylabel='y (m)',
               zlabel='z (m)')
        ax.view_init(elev, azim)
    fig.suptitle(f'{len(layout)} body spheres at the start configuration')
    fig.savefig(path, dpi=80)
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        text, summary = build(args)
    except (FileNotFoundError, ValueError) as exc:
        print(f'dia10-robot-profile: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    Path(args.output).write_text(text, encoding='utf-8')
    print(text)
    import json

    print(json.dumps(summary))
    return 0


if __name__ == '__main__':
    sys.exit(main())
