"""Parameters of depth_ingest and cloud_filter (sections of a profile).

Defaults: the paper's Kinect, 320 x 240 at 30 Hz, range [0.8, 4.0] m, mounted in front of
the robot facing it, about 2.25 m away and 0.96 m high (section VI).
"""

from __future__ import annotations

from dataclasses import dataclass

from dia10_avoidance.core.config import camera
from dia10_avoidance.core.config.schema import ConfigError, param


@dataclass(frozen=True)
class DepthIngestConfig:
    """Pinhole deprojection (eq. 23), base-frame transform (eq. 24), range gate."""

    image_topic: str = param('camera/depth/image_raw',
                             'depth image input (sensor_msgs/Image, 16UC1 mm or 32FC1 m)')
    camera_info_topic: str = param('camera/depth/camera_info',
                                   'intrinsics input (sensor_msgs/CameraInfo, K of eq. 23)')
    cloud_topic: str = param('obstacles/cloud_raw',
                             'output cloud (sensor_msgs/PointCloud2 x y z float32, base frame)')
    min_range: float = camera.min_range()
    max_range: float = camera.max_range()
    camera_position: tuple[float, ...] = camera.camera_position()
    camera_rpy: tuple[float, ...] = camera.camera_rpy(
        'R_rd of eq. (24) as roll, pitch, yaw (R = Rz Ry Rx) of the REP-103 optical frame '
        '(z forward, x right, y down) in the base frame; the default faces the robot '
        '(optical z = -x, x = +y, y = -z of base_link)')
    camera_quaternion: tuple[float, ...] = camera.camera_quaternion(
        'R_rd of eq. (24) as a quaternion [x, y, z, w] of the optical frame in the base '
        'frame; when given it replaces camera_rpy (empty: use camera_rpy)')
    intrinsics: tuple[float, ...] = param(
        (), '[fx, fy, cx, cy] replacing K of the CameraInfo (for cameras that publish '
        'K[0] = 0); empty: use K', low=-1e5, high=1e5, unit='px')
    workspace_min: tuple[float, ...] = param(
        (-2.2, -2.2, 0.1), 'lower corner of the workspace crop box in the base frame (the '
        'default: the arm reach, 1.45 m from the torso axis, plus 0.6 m range of influence; '
        'z above the floor)', length=3, low=-50.0, high=50.0, unit='m')
    workspace_max: tuple[float, ...] = param(
        (2.2, 2.2, 3.3), 'upper corner of the workspace crop box in the base frame',
        length=3, low=-50.0, high=50.0, unit='m')
    decimation: int = param(1, 'keep every n-th pixel of every n-th row (1: all)', low=1,
                            high=16)
    diagnostics_period: float = param(1.0, 'period of the /diagnostics status', low=0.1,
                                      high=60.0, unit='s')

    def validate(self) -> None:
        camera.check_camera(self.min_range, self.max_range, self.camera_quaternion)
        if self.intrinsics:
            if len(self.intrinsics) != 4:
                raise ConfigError('intrinsics', list(self.intrinsics),
                                  'empty or exactly 4 elements [fx, fy, cx, cy]')
            if self.intrinsics[0] <= 0 or self.intrinsics[1] <= 0:
                raise ConfigError('intrinsics', list(self.intrinsics),
                                  'focal lengths fx and fy must be > 0')
        for axis, (lo, hi) in enumerate(zip(self.workspace_min, self.workspace_max,
                                            strict=True)):
            if lo >= hi:
                raise ConfigError('workspace_min', list(self.workspace_min),
                                  f'every element below workspace_max (axis {axis}: '
                                  f'{lo} >= {hi})')


@dataclass(frozen=True)
class CloudFilterConfig:
    """Body removal (Steps 1-6 of section V-B) and the range-of-influence crop."""

    cloud_topics: tuple[str, ...] = param(
        ('obstacles/cloud_raw',), 'raw clouds in (one per camera, fused; base frame)',
        min_length=1)
    joint_states_topic: str = param('joint_states',
                                    'joint states of the whole robot (every robot.joints)')
    points_topic: str = param('obstacles/points',
                              'output obstacle points (PointCloud2 x y z float32, base frame)')
    markers_topic: str = param('obstacles/body_markers',
                               'RViz markers of the padded spheres or capsules (MarkerArray)')
    markers_rate: float = param(5.0, 'marker publication rate (0: never)', low=0.0,
                                high=100.0, unit='Hz')
    method: str = param('spheres', 'body shape used for removal', choices=('spheres',
                                                                            'capsules'))
    padding: float = param(0.03, 'added to every sphere or capsule radius', low=0.0,
                           high=0.5, unit='m')
    influence_range: float = param(
        0.6, 'points farther than this from the (padded) robot body are dropped', low=0.0,
        low_open=True, high=5.0, unit='m')
    voxel_size: float = param(0.02, 'voxel-grid cell side for downsampling (0: off)',
                              low=0.0, high=0.5, unit='m')
    max_points: int = param(4000, 'cap on the output count; the points nearest to the body '
                            'are kept', low=1, high=1_000_000)
    monitor_topic: str = param(
        'obstacles/monitor', "the speed and separation monitor's input out (PointCloud2 x y "
        'z float32, base frame, coarse: core/perception/monitor_cloud.py)')
    monitor_range: float = param(
        3.0, "the monitor's output keeps points up to this far from the (padded) body "
        "(0: no monitor output); at least the controller's ssm.monitor_range",
        low=0.0, high=10.0, unit='m')
    monitor_voxel_size: float = param(
        0.05, "voxel-grid cell side of the monitor's output", low=0.01, high=0.5, unit='m')
    monitor_max_points: int = param(
        2000, "cap on the monitor's output count; the points nearest to the body are kept",
        low=1, high=100_000)
    joint_state_tolerance: float = param(
        0.05, 'a joint state is used for a cloud only within this time of its stamp '
        '(interpolated between samples on both sides, else the nearest held); a cloud '
        'with none is dropped', low=0.0, high=1.0, unit='s')
    joint_buffer_duration: float = param(2.0, 'how long joint states are kept', low=0.1,
                                         high=60.0, unit='s')
    occlusion_depth: float = param(
        0.0, 'the space behind every obstacle point, seen from its camera, counts as '
        'occupied to this depth (shadow points, core/perception/occlusion.py; 0: off, the paper)',
        low=0.0, high=2.0, unit='m')
    occlusion_step: float = param(0.04, 'spacing of the shadow points along the ray',
                                  low=0.005, high=0.5, unit='m')
    viewpoints: tuple[float, ...] = param(
        (), 'optical centre of the camera of each cloud_topics entry, x y z each (base '
        'frame; as its depth_ingest camera_position); needed when occlusion_depth > 0',
        low=-50.0, high=50.0, unit='m')
    fusion_max_age: float = param(
        0.1, 'with several cloud_topics, the newest cloud of every other input is fused in '
        'when at most this much older', low=0.0, high=5.0, unit='s')
    diagnostics_period: float = param(1.0, 'period of the /diagnostics status', low=0.1,
                                      high=60.0, unit='s')

    def validate(self) -> None:
        if self.occlusion_depth > 0.0 and len(self.cloud_topics) > 1:
            raise ConfigError('occlusion_depth', self.occlusion_depth,
                              '0 with several cloud_topics: occlusion shadows are for a '
                              'single camera (each camera would shadow what the others see '
                              'free; core/perception/occlusion.py)')
        # empty is allowed here: the scenario runner takes its cameras' poses; the
        # cloud_filter node refuses to start with occlusion_depth > 0 and no viewpoints
        if self.viewpoints and len(self.viewpoints) != 3 * len(self.cloud_topics):
            raise ConfigError('viewpoints', list(self.viewpoints),
                              f'x y z of the optical centre of each of the '
                              f'{len(self.cloud_topics)} cloud_topics cameras '
                              f'({3 * len(self.cloud_topics)} numbers, base frame, m)')
