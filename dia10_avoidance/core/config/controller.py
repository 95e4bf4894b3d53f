"""Parameters of the reactive controller (section ``controller`` of a profile).

Defaults are the paper's figures (section VI): Kp = 70 I s^-1, Ko = 70 I rad s^-1,
alpha = -1e-2, k_LO = 5, eta_lim = 0.6 m, v_max = 0.35 m/s, rho = 0.6 m, b = 9. What the
paper leaves open (damping near singularities, joint velocity and acceleration limits, the
position-limit guard, stale-data behaviour, the reference generator) is grouped below with
the values docs/controller.md explains.
"""

from __future__ import annotations

from dataclasses import dataclass

from dia10_avoidance.core.config.safety import EscapeConfig, SsmConfig, TrackerConfig
from dia10_avoidance.core.config.schema import ConfigError, param, section

# Experiment 2: a 0.2 m x 0.2 m rectangle in the plane x = 0.816 m around p0, R = I.
RECTANGLE = (
    0.816, 0.556, 1.237,
    0.816, 0.756, 1.237,
    0.816, 0.756, 1.437,
    0.816, 0.556, 1.437,
)


@dataclass(frozen=True)
class LimitsConfig:
    """Joint and tool limits applied to every command (docs/controller.md, 'Limits')."""

    velocity_scale: float = param(
        1.0, 'fraction of the URDF joint velocity limits the controller may command',
        low=0.0, low_open=True, high=1.0)
    max_acceleration: tuple[float, ...] = param(
        (10.0,), 'joint acceleration limit: one value for every controlled joint or one per '
        'joint (URDF has none)', min_length=1, low=0.0, low_open=True, high=1000.0,
        unit='rad/s^2')
    position_margin: float = param(
        0.02, 'the command never takes a joint closer than this to its URDF position limit',
        low=0.0, high=0.5, unit='rad')
    max_tool_speed: float = param(0.5, 'largest commanded tool linear speed ||v_p||',
                                  low=0.0, low_open=True, high=5.0, unit='m/s')
    max_tool_angular_speed: float = param(
        1.0, 'largest commanded tool angular speed ||v_o||', low=0.0, low_open=True,
        high=10.0, unit='rad/s')
    weight_max: float = param(
        1e4, 'cap of the joint-limit weight W_ii of eq. (8), which is infinite at a limit',
        low=1.0, low_open=True, high=1e9)


@dataclass(frozen=True)
class SingularityConfig:
    """Damped weighted pseudo-inverse near singular configurations."""

    threshold: float = param(
        0.05, 'smallest singular value of J W^-1/2 below which damping starts', low=0.0,
        low_open=True, high=2.0)
    damping: float = param(
        0.05, 'damping factor lambda_max reached at a singular configuration (sigma = 0)',
        low=0.0, low_open=True, high=2.0)


@dataclass(frozen=True)
class SafetyConfig:
    """What the controller does when its inputs go missing or stale."""

    joint_state_timeout_cycles: int = param(
        5, 'joint state older than this many control cycles gives a zero command',
        low=1, high=1000)
    obstacle_timeout: float = param(
        0.15, "obstacle data whose capture (header.stamp, the depth image's) is older than "
        'this, or none yet, is stale', low=0.0, low_open=True, high=10.0, unit='s')
    stamp_future_tolerance: float = param(
        0.02, "an obstacle cloud stamped more than this ahead of the node's clock is "
        'rejected (clocks out of step)', low=0.0, high=1.0, unit='s')
    max_stamp_age: float = param(
        2.0, "an obstacle cloud stamped more than this before the node's clock is rejected "
        '(a wrong clock, or a bag replayed without use_sim_time); between obstacle_timeout '
        'and this it is taken and stale', low=0.0, low_open=True, high=3600.0, unit='s')
    stale_obstacle_action: str = param(
        'slow', 'with stale obstacle data: slow to reduced_tool_speed, or stop',
        choices=('slow', 'stop'))
    reduced_tool_speed: float = param(
        0.25, 'tool speed limit with stale obstacle data (every limit and the reference '
        'scale by reduced_tool_speed / limits.max_tool_speed)', low=0.0, low_open=True,
        high=5.0, unit='m/s')


@dataclass(frozen=True)
class ObstacleConfig:
    """How obstacle points group into the obstacles O_k of eq. (16) and (20)."""

    cluster_tolerance: float = param(
        0.1, 'points in neighbouring voxels of this size form one obstacle', low=0.01,
        high=2.0, unit='m')
    max_obstacles: int = param(
        16, 'largest number of obstacles; the smallest clusters beyond it merge into one',
        low=1, high=256)
    min_distance: float = param(
        0.01, 'eta of eq. (16-17) is floored here so the fields stay finite inside a sphere',
        low=0.001, low_open=False, high=0.5, unit='m')
    min_points: int = param(
        1, 'obstacles of fewer points are sensor noise and left out of the fields (1: every '
        'point acts, as in the paper; the yielding reference would follow flying pixels)',
        low=1, high=1000)


@dataclass(frozen=True)
class ReferenceConfig:
    """The desired pose p_d(t), R_d(t): regulation or way-points, smooth quintic segments."""

    mode: str = param('regulation', 'regulation: hold goal_position / goal_orientation '
                      '(Experiment 1); waypoints: visit reference.waypoints (Experiment 2)',
                      choices=('regulation', 'waypoints'))
    waypoints: tuple[float, ...] = param(
        RECTANGLE, 'way-point positions x, y, z, ... (orientation: goal_orientation)',
        min_length=3, low=-5.0, high=5.0, unit='m')
    dwell: float = param(0.5, 'rest at each way-point', low=0.0, high=60.0, unit='s')
    loop: bool = param(True, 'after the last way-point start again from the first')
    speed: float = param(0.15, 'peak tool speed of a planned segment', low=0.0,
                         low_open=True, high=2.0, unit='m/s')
    acceleration: float = param(0.5, 'peak tool acceleration of a planned segment',
                                low=0.0, low_open=True, high=20.0, unit='m/s^2')
    angular_speed: float = param(0.5, 'peak tool angular speed of a planned segment',
                                 low=0.0, low_open=True, high=10.0, unit='rad/s')
    angular_acceleration: float = param(1.0, 'peak tool angular acceleration of a segment',
                                        low=0.0, low_open=True, high=50.0, unit='rad/s^2')
    replan_error: float = param(
        0.01, 'a new goal starts from the measured tool pose, not from the reference, when '
        'the tracking error is larger than this', low=0.0, high=1.0, unit='m')
    return_speed: float = param(
        0.4, 'peak tool speed of the return to the task after a stop (the larger of this and '
        'speed; the monitor still scales it)', low=0.0, low_open=True, high=2.0, unit='m/s')
    return_acceleration: float = param(
        1.0, 'peak tool acceleration of the return to the task after a stop (the larger of '
        'this and acceleration)', low=0.0, low_open=True, high=20.0, unit='m/s^2')

    def validate(self) -> None:
        if len(self.waypoints) % 3:
            raise ConfigError('waypoints', list(self.waypoints),
                              'x, y, z triples (a multiple of 3 values)')


@dataclass(frozen=True)
class TopicsConfig:
    """Topic names (relative: they follow the node namespace)."""

    command: str = param('forward_velocity_controller/commands',
                         'joint velocity command out (std_msgs/Float64MultiArray, rad/s, '
                         'robot.controlled_joints order)')
    joint_states: str = param('joint_states', 'sensor_msgs/JointState in')
    obstacles: str = param('obstacles/points', 'sensor_msgs/PointCloud2 in (base frame)')
    monitor: str = param(
        'obstacles/monitor', 'sensor_msgs/PointCloud2 in (base frame): the speed and '
        "separation monitor's and the tracker's input out to cloud_filter.monitor_range "
        '(empty: they use the obstacles topic)')
    goal: str = param('goal_pose', 'geometry_msgs/PoseStamped in (base frame): a new goal')


@dataclass(frozen=True)
class YieldConfig:
    """The yielding reference (core/control/yielding.py, beyond eq. 22).

    Off reproduces the paper.
    """

    enabled: bool = param(False, 'let the reference position give way to the end-effector '
                          'repulsion: o_dot = f_r - return_rate o (off: eq. 22 as in the '
                          'paper, the tool gives way by at most ee_v_max / kp)')
    return_rate: float = param(2.0, 'k_y: rate at which the offset returns to the task',
                               low=0.05, high=50.0, unit='1/s')
    max_offset: float = param(0.1, 'largest offset of the reference from the task (larger '
                              'offsets can drive the local law into a joint limit it cannot '
                              'leave: 0.15-0.3 m stalled Experiment 2)', low=0.0,
                              low_open=True, high=1.0, unit='m')
    links: bool = param(False, 'let the reference also give way to the link fields (Y3): '
                        'the tool moves with the joint motion that backs every threatened '
                        'link away (off: the links move only in the null space, eq. 14-15)')
    link_speed: float = param(0.35, 'V of (Y3): speed at which a threatened link backs away '
                              '(eq. 19 profile over link_eta_lim)', low=0.0, low_open=True,
                              high=2.0, unit='m/s')
    proportional: bool = param(False, 'scale the push by the threat (core/control/reaction.py, '
                               'T1-T3): none for a still person beyond threat_far')
    threat_near: float = param(0.15, 'd_near of (T1): the whole reaction at this gap or less',
                               low=0.0, high=1.0, unit='m')
    threat_far: float = param(0.25, 'd_far of (T1): no reaction to a still obstacle this far',
                              low=0.0, low_open=True, high=2.0, unit='m')
    dead_speed: float = param(0.05, 'v_dead of (T2): closing speeds up to this count as still',
                              low=0.0, high=2.0, unit='m/s')
    full_speed: float = param(0.15, 'v_full of (T2): the whole reaction at this closing speed',
                              low=0.0, low_open=True, high=5.0, unit='m/s')

    def validate(self) -> None:
        if self.threat_near >= self.threat_far:
            raise ConfigError('threat_near', self.threat_near,
                              f'less than threat_far ({self.threat_far} m)')
        if self.dead_speed >= self.full_speed:
            raise ConfigError('dead_speed', self.dead_speed,
                              f'less than full_speed ({self.full_speed} m/s)')


@dataclass(frozen=True)
class PostureConfig:
    """The null-space posture objective (core/control/posture.py, P1-P6). Off reproduces the
    paper (nothing brings the redundant joints back after an evasion)."""

    enabled: bool = param(False, 'pull the arm in the null space toward a preferred '
                          'configuration and away from the joint limits, faded out while an '
                          "obstacle is within the fields' range")
    configuration: tuple[float, ...] = param(
        (), 'the preferred configuration q0, one value per controlled joint (empty: the '
        'first measured one)', low=-10.0, high=10.0, unit='rad')
    weights: tuple[float, ...] = param(
        (), 'w_i of (P1), one per controlled joint (empty: all 1; 0 leaves a joint free)',
        low=0.0, high=10.0)
    gain: float = param(0.5, 'k_q of (P1): rate toward q0', low=0.0, high=20.0, unit='1/s')
    limit_gain: float = param(5.0, 'k_l of (P2): gain of the barrier off a limit (it pushes '
                              'k_l (m_0 - m) m_0 / m at a margin m inside limit_margin)',
                              low=0.0, high=50.0, unit='1/s')
    limit_margin: float = param(0.3, 'm_0 of (P2): the margin to a limit below which it acts',
                                low=0.0, high=2.0, unit='rad')
    max_speed: float = param(0.3, 'v_P of (P3): largest joint speed of the posture motion',
                             low=0.0, low_open=True, high=5.0, unit='rad/s')
    fade_time: float = param(0.5, 'T_f of (P4): time to fade out near an obstacle and back in',
                             low=0.0, high=10.0, unit='s')


@dataclass(frozen=True)
class UnseenConfig:
    """Keeping the yield and the escape out of space no camera sees
    (core/control/unseen_space.py; the cameras as depth_ingest has them)."""

    enabled: bool = param(False, "the yielding offset and the escape's turn of f_r move no "
                          "control point out of the cameras' seen volume")
    camera_positions: tuple[float, ...] = param(
        (), "x y z of each camera's optical frame in the base frame, 3 values per camera "
        '(as depth_ingest.camera_position)', low=-100.0, high=100.0, unit='m')
    camera_rpys: tuple[float, ...] = param(
        (), "roll pitch yaw of each camera's optical frame, 3 values per camera (as "
        'depth_ingest.camera_rpy)', low=-7.0, high=7.0, unit='rad')
    camera_intrinsics: tuple[float, ...] = param(
        (), 'width height fx fy cx cy of each camera, 6 values per camera (as its '
        'camera_info)', low=0.0, high=1e5, unit='px')
    min_range: float = param(0.8, "the cameras' least depth", low=0.0, high=20.0, unit='m')
    max_range: float = param(4.0, "the cameras' greatest depth", low=0.1, high=50.0, unit='m')
    margin: float = param(0.15, "control points closer than this to the seen volume's "
                          'boundary are guarded', low=0.0, low_open=True, high=2.0, unit='m')
    horizon: float = param(0.5, 'a guarded point may approach the boundary at most at its '
                           'distance over this time', low=0.01, high=10.0, unit='s')
    occlusion: bool = param(False, 'the space behind obstacles, as the cameras see them, is '
                            'unseen too (shadow cones of the obstacle points; use with the '
                            'occlusion shadows of cloud_filter)')
    occluder_cell: float = param(0.1, 'the obstacle points are merged into cells of this side '
                                 'for the shadows, each a ball around its centre that covers '
                                 'it', low=0.02, high=0.5, unit='m')
    occluder_min_distance: float = param(
        1.0, 'only obstacle points at least this far from every control point cast shadows '
        "here: nearer ones are the fields' and the monitor's (and, with cloud_filter's "
        'occlusion shadows, so is the space just behind them); a shadow of such a point '
        'held the yield against the person it was moving away from', low=0.0, high=10.0,
        unit='m')

    def validate(self) -> None:
        n = len(self.camera_positions) // 3
        if len(self.camera_positions) % 3:
            raise ConfigError('camera_positions', list(self.camera_positions),
                              'x, y, z triples (a multiple of 3 values)')
        if len(self.camera_rpys) != 3 * n:
            raise ConfigError('camera_rpys', list(self.camera_rpys),
                              f'3 values per camera ({3 * n} for {n} cameras)')
        if len(self.camera_intrinsics) != 6 * n:
            raise ConfigError('camera_intrinsics', list(self.camera_intrinsics),
                              f'width height fx fy cx cy per camera ({6 * n} values)')
        if self.min_range >= self.max_range:
            raise ConfigError('min_range', self.min_range,
                              f'less than max_range ({self.max_range} m)')


@dataclass(frozen=True)
class ControllerEscapeConfig(EscapeConfig):
    """The escape law of docs/escape_and_ssm.md inside the controller: off reproduces the
    paper (eq. 21 acts unchanged)."""

    enabled: bool = param(False, 'turn the end-effector reaction of eq. (21) away from the path '
                          'of a fast obstacle (E1-E8); needs the obstacle tracker')


@dataclass(frozen=True)
class ControllerSsmConfig(SsmConfig):
    """Speed and separation monitoring (ISO/TS 15066) inside the controller: off by default
    in the paper's profile; on in the cell profiles."""

    enabled: bool = param(False, 'scale the command down as the separation approaches S_p '
                          'and stop below it (S1-S8); needs the obstacle tracker')
    evade_in_stop: bool = param(
        False, 'beyond ISO/TS 15066 (status EVADING): below S_p the task stops and every '
        'point near an obstacle backs away from it (evade_range, evade_speed), no control '
        'sphere moving toward an obstacle point or its predicted position faster than '
        'evade_toward_speed; false (the standard): PROTECTIVE_STOP, the whole command to '
        'rest within stop_time')
    evade_range: float = param(
        1.0, 'in an evasive stop every monitored point closer than this to an obstacle moves '
        'away from it (eq. 19 profile over this range)', low=0.05, high=5.0, unit='m')
    evade_speed: float = param(
        0.8, 'in an evasive stop, the speed of a point at the obstacle (eq. 19 v_max)',
        low=0.0, high=2.0, unit='m/s')
    evade_toward_speed: float = param(
        0.02, 'while evading no control sphere and not the tool moves toward its nearest '
        'obstacle point, or where its track takes it over stop_time, faster than this',
        low=0.0, high=0.5, unit='m/s')
    min_points: int = param(
        5, 'obstacles (point groups, controller.obstacles) of fewer points are sensor noise '
        "for the monitor (a depth camera's flying pixels); the fields still see them",
        low=1, high=1000)
    monitor_range: float = param(
        3.0, 'obstacle points up to this far from the robot count for the separation; '
        'farther away the separation reads as clear (keep it above S_p + slow_margin at '
        'the unknown person speed)', low=0.1, high=20.0, unit='m')
    reach_over: bool = param(
        False, "where a person leaves the cameras' view through its top or a side, an arm "
        'may go on unseen: the separation of each robot point is at most the larger of its '
        'distance to such a cut point less reach_over_distance and its depth inside the '
        'view (docs/escape_and_ssm.md R1-R2; needs the cameras of controller.unseen)')
    reach_over_distance: float = param(
        0.85, 'how far an arm reaches beyond the point where its body leaves the view '
        "(850 mm: ISO 13855's intrusion distance C for an arm)", low=0.0, high=3.0, unit='m')
    reach_over_margin: float = param(
        0.1, "obstacle points closer than this to the view's boundary are where a body "
        'leaves it', low=0.0, low_open=True, high=1.0, unit='m')


@dataclass(frozen=True)
class ControllerConfig:
    """The control law (eq. 7-22) and the real-time loop."""

    rate_hz: float = param(500.0, 'control loop rate', low=10.0, high=2000.0, unit='Hz')
    kp: float = param(70.0, 'position gain K_p of eq. (11)', low=0.0, low_open=True,
                      high=1000.0, unit='1/s')
    ko: float = param(70.0, 'orientation gain K_o of eq. (13)', low=0.0, low_open=True,
                      high=1000.0, unit='rad/s')
    alpha: float = param(-0.01, 'null-space gain alpha of eq. (15); negative: the null-space '
                         'motion descends the repulsive potential U of eq. (16)',
                         low=-10.0, high=0.0, high_open=True)
    link_gain: float = param(5.0, 'k_LO of eq. (16-17)', low=0.0, low_open=True, high=1e3)
    link_eta_lim: float = param(0.6, 'eta_lim of eq. (16-17): range of influence for links',
                                low=0.0, low_open=True, high=5.0, unit='m')
    ee_v_max: float = param(0.35, 'v_max of eq. (19)', low=0.0, low_open=True, high=2.0,
                            unit='m/s')
    ee_rho: float = param(0.6, 'rho of eq. (19): range of influence for the end effector',
                          low=0.0, low_open=True, high=5.0, unit='m')
    ee_b: float = param(9.0, 'b of eq. (19): slope of the sigmoid', low=0.0, low_open=True,
                        high=100.0)
    goal_position: tuple[float, ...] = param(
        (0.816, 0.656, 1.337), 'p0 of Experiment 1: regulated tool position', length=3,
        low=-5.0, high=5.0, unit='m')
    goal_orientation: tuple[float, ...] = param(
        (0.0, 0.0, 0.0, 1.0), 'R0 of Experiment 1 as a quaternion [x, y, z, w]', length=4,
        low=-1.0, high=1.0)
    link_avoidance: bool = param(True, 'null-space link repulsion of eq. (14-17)')
    ee_avoidance: bool = param(True, 'end-effector repulsion of eq. (18-22)')
    realtime_priority: int = param(
        0, 'SCHED_FIFO priority of the control thread (0: normal scheduling); when the '
        'system refuses it the node says so once and runs on', low=0, high=99)
    marker_rate_hz: float = param(10.0, 'RViz marker rate (0: none)', low=0.0, high=100.0,
                                  unit='Hz')
    diagnostics_rate_hz: float = param(1.0, 'diagnostics rate', low=0.1, high=100.0,
                                       unit='Hz')
    status_rate_hz: float = param(10.0, 'status is published on every change and at this '
                                  'rate', low=0.1, high=1000.0, unit='Hz')
    stats_window: int = param(15000, 'control cycles kept for the loop statistics',
                              low=100, high=1000000)
    # section() is a dataclasses.field(default_factory=...), hence the noqa.
    limits: LimitsConfig = section(LimitsConfig, 'limits')  # noqa: RUF009
    singularity: SingularityConfig = section(SingularityConfig, 'damping')  # noqa: RUF009
    safety: SafetyConfig = section(SafetyConfig, 'stale inputs')  # noqa: RUF009
    obstacles: ObstacleConfig = section(ObstacleConfig, 'obstacles')  # noqa: RUF009
    reference: ReferenceConfig = section(ReferenceConfig, 'the desired pose')  # noqa: RUF009
    topics: TopicsConfig = section(TopicsConfig, 'topic names')  # noqa: RUF009
    ee_yield: YieldConfig = section(YieldConfig, 'yielding reference')  # noqa: RUF009
    posture: PostureConfig = section(PostureConfig, 'null-space posture')  # noqa: RUF009
    unseen: UnseenConfig = section(UnseenConfig, 'unseen space')  # noqa: RUF009
    tracking: TrackerConfig = section(TrackerConfig, 'obstacle velocities')  # noqa: RUF009
    escape: ControllerEscapeConfig = section(  # noqa: RUF009
        ControllerEscapeConfig, 'escape from fast obstacles')
    ssm: ControllerSsmConfig = section(  # noqa: RUF009
        ControllerSsmConfig, 'speed and separation monitoring')

    def validate(self) -> None:
        norm = sum(c * c for c in self.goal_orientation) ** 0.5
        if abs(norm - 1.0) > 1e-3:
            raise ConfigError('goal_orientation', list(self.goal_orientation),
                              f'a unit quaternion [x, y, z, w] (norm is {norm:.6f})')
