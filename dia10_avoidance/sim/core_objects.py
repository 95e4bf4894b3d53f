"""The core objects of a scenario run, built from its profile sections as the nodes build them.

The scenario runner (:mod:`.runner`), the evaluation and the live comparison use these so
that a simulated run and a live one are configured alike: the robot model of the /** robot
section, the controller of nodes/controller.py, the body filter of nodes/cloud_filter.py,
one depth projector per camera as nodes/depth_ingest.py and the drive of nodes/mock_robot.py.
"""

from __future__ import annotations

import numpy as np

from dia10_avoidance.core.config.ranges import check_ranges, monitor_input
from dia10_avoidance.core.control.controller import ReactiveController
from dia10_avoidance.core.model.joint_integrator import DriveLimits, JointIntegrator
from dia10_avoidance.core.model.kinematics import RobotModel
from dia10_avoidance.core.model.loading import load_robot
from dia10_avoidance.core.perception.body_filter import BodyFilter
from dia10_avoidance.core.perception.depth_projection import DepthProjector
from dia10_avoidance.core.perception.monitor_cloud import MonitorCloud

from .scenario import Scenario
from .scenario_cameras import CameraSpec


def robot_model(scenario: Scenario) -> RobotModel:
    """The RobotModel every node builds from the /** robot section."""
    r = scenario.profile.robot
    return load_robot(r)


def start_configuration(scenario: Scenario, model: RobotModel) -> np.ndarray:
    """The full configuration q (URDF order) at the start: robot.start_configuration, or
    mock_robot.initial_positions when set (as mock_robot does)."""
    r = scenario.profile.robot
    mock = scenario.section('mock_robot')
    q = model.neutral()
    q[model.joint_index(r.joints)] = mock.initial_positions or r.start_configuration
    return q


def build_controller(scenario: Scenario, model: RobotModel) -> ReactiveController:
    """As nodes/controller.py: the controller section, q_template from the start pose."""
    r = scenario.profile.robot
    q_template = model.neutral()
    q_template[model.joint_index(r.joints)] = r.start_configuration
    cfg = scenario.section('controller')
    check_ranges(cfg, scenario.section('cloud_filter'))  # as the nodes at start-up
    return ReactiveController(model, cfg, r.sphere_spacing, q_template,
                              monitor_input=monitor_input(cfg))


def build_body_filter(scenario: Scenario, model: RobotModel) -> BodyFilter:
    """As nodes/cloud_filter.py: the cloud_filter section."""
    cf = scenario.section('cloud_filter')
    return BodyFilter(model, cf.method, scenario.profile.robot.sphere_spacing, cf.padding,
                      cf.influence_range, cf.voxel_size, cf.max_points)


def build_monitor(scenario: Scenario, model: RobotModel) -> MonitorCloud | None:
    """As nodes/cloud_filter.py: the monitor's output, None with monitor_range 0."""
    cf = scenario.section('cloud_filter')
    if cf.monitor_range <= 0.0:
        return None
    return MonitorCloud(model, cf.method, scenario.profile.robot.sphere_spacing, cf.padding,
                        cf.monitor_range, cf.monitor_voxel_size, cf.monitor_max_points)


def build_projector(scenario: Scenario, camera: CameraSpec) -> DepthProjector:
    """As nodes/depth_ingest.py (one per camera): the depth_ingest section's range gate,
    workspace and decimation; the camera's intrinsics (its CameraInfo K) and its pose (the
    extrinsics a calibrated depth_ingest is given)."""
    di = scenario.section('depth_ingest')
    workspace = (np.array(di.workspace_min), np.array(di.workspace_max))
    return DepthProjector(camera.model, camera.extrinsics, di.min_range, di.max_range,
                          workspace, di.decimation)


def build_drive(scenario: Scenario, model: RobotModel, q0: np.ndarray) -> JointIntegrator:
    """As nodes/mock_robot.py: URDF limits, the mock_robot watchdog."""
    mock = scenario.section('mock_robot')
    ctrl_q = model.ctrl_q
    dt = 1.0 / mock.rate_hz
    limits = DriveLimits(lower=model.lower_limits[ctrl_q], upper=model.upper_limits[ctrl_q],
                         max_velocity=model.velocity_limits[ctrl_q],
                         max_deceleration=mock.max_deceleration,
                         watchdog_timeout=mock.watchdog_cycles * dt + 0.5 * dt)
    return JointIntegrator(q0[ctrl_q], limits)
