"""Parameters of the safety layer beyond the paper: obstacle tracking, escape, ISO/TS 15066 SSM.

Three frozen schemas, meant to be nested into the controller's section with
``params.section(...)`` (they are not node sections of their own):

- :class:`TrackerConfig` for :mod:`.obstacle_tracking` (clusters, gating, constant-velocity
  Kalman filter);
- :class:`EscapeConfig` for :mod:`.escape`, with the paper's Vdot_r_max = 1 and c = 9
  (section VI);
- :class:`SsmConfig` for :mod:`.ssm`, with the standard's 1.6 m/s walking speed for a person
  whose speed is not known (ISO/TS 15066 clause 5.5.4, after ISO 13855).

The laws and the reasons for the defaults are in docs/escape_and_ssm.md.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from dia10_avoidance.core.config.schema import ConfigError, param


@dataclass(frozen=True)
class TrackerConfig:
    """Obstacle velocity estimation from successive obstacle sets (base frame, ~30 Hz)."""

    voxel_size: float = param(
        0.05, 'edge of the voxel grid the points are reduced to before clustering; a cluster '
        'reference point is the mean of its voxel centres', low=0.005, high=0.5, unit='m')
    cluster_radius: float = param(
        0.1, 'voxel centres closer than this belong to the same cluster; two clusters are '
        'always farther apart', low=0.01, high=1.0, unit='m')
    min_cluster_points: int = param(
        10, 'clusters with fewer points are noise and are ignored', low=1, high=100000)
    measurement_sigma: float = param(
        0.02, 'standard deviation of a cluster reference point with a steady point set',
        low=0.0, low_open=True, high=1.0, unit='m')
    occlusion_gain: float = param(
        2.0, 'standard deviation of a jump of the reference point per unit relative change '
        'of the voxel count, times the cluster radius of gyration (a partial occlusion moves '
        'the reference point without motion)',
        low=0.0, high=10.0)
    accel_psd: float = param(
        2.0, 'power spectral density q of the white acceleration noise of the '
        'constant-velocity model (Q = q [[dt^3/3, dt^2/2], [dt^2/2, dt]] per axis)',
        low=0.0, low_open=True, high=1000.0, unit='m^2/s^3')
    init_speed_sigma: float = param(
        1.0, 'standard deviation of the velocity of a newly born track, per axis', low=0.0,
        low_open=True, high=10.0, unit='m/s')
    gate_chi2: float = param(
        16.27, 'association gate on the squared Mahalanobis distance of a cluster to a '
        'track (16.27 = 99.9 % of a chi-square with 3 degrees of freedom)', low=0.0,
        low_open=True, high=1000.0)
    gate_distance: float = param(
        0.5, 'a cluster farther than this from a track prediction is never associated to it',
        low=0.0, low_open=True, high=10.0, unit='m')
    confirm_hits: int = param(
        3, 'a track is confirmed (reports a velocity) after this many associated frames',
        low=1, high=100)
    max_misses: int = param(
        5, 'a confirmed track is deleted after this many consecutive frames without a '
        'cluster (a tentative one after the first miss)', low=0, high=1000)
    max_coast_time: float = param(
        0.5, 'a track without a cluster for longer than this is deleted, whatever the frame '
        'count', low=0.0, low_open=True, high=10.0, unit='s')
    split_share: float = param(
        0.5, 'a cluster no track claims, of whose voxels at least this share lie within '
        'cluster_radius of the voxels of one confirmed track in the previous frame, is a '
        'piece of that track (it split off): it starts confirmed, with the velocity of that '
        'track; 0 turns this off (every such cluster starts tentative, of unknown speed)',
        low=0.0, high=1.0)

    def validate(self) -> None:
        if self.voxel_size > self.cluster_radius:
            raise ConfigError('voxel_size', self.voxel_size,
                              f'must not exceed cluster_radius ({self.cluster_radius})')


@dataclass(frozen=True)
class EscapeConfig:
    """Escape of the end effector normal to a fast obstacle's velocity (after eq. 22)."""

    enabled: bool = param(True, 'when false, escape_velocity returns f_r of eq. (21) unchanged')
    rate_threshold: float = param(
        1.0, 'Vdot_r_max of section VI: growth rate d||f_r||/dt of the repulsive velocity at '
        'which the escape is half engaged (the paper prints the unit m/s; it is m/s^2)',
        low=0.0, low_open=True, high=100.0, unit='m/s^2')
    slope: float = param(
        9.0, 'c of section VI: slope of the sigmoid that engages the escape', low=0.0,
        low_open=True, high=100.0)
    retreat_speed: float = param(
        0.35, 'V: the speed at which the end effector can retreat (v_max of eq. 19); the '
        'escape angle from the obstacle velocity is arccos(V / |v_o|)', low=0.0,
        low_open=True, high=5.0, unit='m/s')
    rate_time_constant: float = param(
        0.05, 'time constant of the low-pass filter of d f_r / dt (the obstacle set is '
        'updated at ~30 Hz, the controller at 500 Hz)', low=0.0, high=5.0, unit='s')
    preferred_side: tuple[float, ...] = param(
        (0.0, 0.0, 1.0), 'a: side the end effector escapes to when an obstacle comes head-on '
        'horizontally (base frame, need not be unit; made normal to rare_direction)',
        length=3, low=-1e3, high=1e3)
    rare_direction: tuple[float, ...] = param(
        (1.0, 0.0, 0.0), 'N: direction of obstacle motion without a consistent head-on side '
        '(one must exist: the hairy ball theorem); default: moving away from the robot '
        'toward the camera', length=3, low=-1e3, high=1e3)
    head_on_bias: float = param(
        0.2, 'kappa: weight of the head-on side against the natural side sin(psi); approaches '
        'within about asin(kappa) of head-on escape to the head-on side', low=0.01,
        high=1.0)

    def validate(self) -> None:
        for name in ('preferred_side', 'rare_direction'):
            if math.hypot(*getattr(self, name)) < 1e-9:
                raise ConfigError(name, list(getattr(self, name)), 'must not be the zero vector')
        a, n = self.preferred_side, self.rare_direction
        cross = (a[1] * n[2] - a[2] * n[1], a[2] * n[0] - a[0] * n[2], a[0] * n[1] - a[1] * n[0])
        if math.hypot(*cross) < 0.1 * math.hypot(*a) * math.hypot(*n):
            raise ConfigError('preferred_side', list(a),
                              'must be at least 6 deg away from rare_direction')


@dataclass(frozen=True)
class SsmConfig:
    """Speed and separation monitoring after ISO/TS 15066 (S_p of its eq. 1)."""

    enabled: bool = param(True, 'when false, the monitor always reports CLEAR with scale 1')
    unknown_person_speed: float = param(
        1.6, 'v_h used when the person speed is not measured (ISO/TS 15066, ISO 13855)',
        low=0.0, low_open=True, high=10.0, unit='m/s')
    min_person_speed: float = param(
        0.0, 'floor on a measured person speed (a person at rest may start to move)',
        low=0.0, high=10.0, unit='m/s')
    use_closing_rate: bool = param(
        True, 'v_h is at least the rate at which the separation shrinks minus the robot '
        'speed: a hand reaching out of a body that stands still is not missed')
    closing_time_constant: float = param(
        0.1, 'time constant of the low-pass filter of that rate (the separation changes '
        'with each ~30 Hz depth frame)', low=0.0, low_open=True, high=5.0, unit='s')
    max_closing_speed: float = param(
        2.0, 'the filtered rate is clipped to this: a faster drop of the separation is a '
        'new nearest point, not motion (2.0 m/s: the hand approach speed of ISO 13855)',
        low=0.0, low_open=True, high=10.0, unit='m/s')
    reaction_time: float = param(
        0.1, 'T_r without the sensor: robot system reaction time to a stop request',
        low=0.0, high=5.0, unit='s')
    sensor_latency: float = param(
        0.1, 'sensing latency (exposure, transport, processing), added to T_r', low=0.0,
        high=5.0, unit='s')
    stop_time: float = param(
        0.3, 'T_s: robot stopping time (worst case from ISO 10218-1 annex B data)', low=0.0,
        high=10.0, unit='s')
    stop_distance: float = param(
        0.05, 'S_s: robot stopping distance (worst case)', low=0.0, high=5.0, unit='m')
    stop_deceleration: float = param(
        0.0, 'when positive, T_s = max(stop_time, v_r / a) and '
        'S_s = max(stop_distance, v_r^2 / (2 a)); 0 keeps the fixed figures', low=0.0,
        high=100.0, unit='m/s^2')
    intrusion_distance: float = param(
        0.1, 'C: intrusion distance (ISO 13855, from the detection capability of the sensor)',
        low=0.0, high=2.0, unit='m')
    person_uncertainty: float = param(
        0.05, 'Z_d: position uncertainty of the person (sensor measurement tolerance)',
        low=0.0, high=1.0, unit='m')
    robot_uncertainty: float = param(
        0.02, 'Z_r: position uncertainty of the robot', low=0.0, high=1.0, unit='m')
    slow_margin: float = param(
        0.3, 'the command is scaled down smoothly from 1 at S_p + margin to 0 at S_p',
        low=0.0, low_open=True, high=5.0, unit='m')
    resume_hysteresis: float = param(
        0.1, 'after a protective stop the separation must exceed S_p + hysteresis to resume',
        low=0.0, high=5.0, unit='m')
    resume_hold_time: float = param(
        0.5, 'the separation must stay above S_p + hysteresis this long before resuming',
        low=0.0, high=60.0, unit='s')
    resume_time: float = param(
        1.0, 'the scale rises at most 1 / resume_time per second (it falls without limit)',
        low=0.0, low_open=True, high=60.0, unit='s')
