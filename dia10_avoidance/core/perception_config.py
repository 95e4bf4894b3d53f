"""Parameters of depth_ingest and cloud_filter (sections of a profile).

Defaults: the paper's Kinect, 320 x 240 at 30 Hz, range [0.8, 4.0] m, mounted in front of
the robot facing it, about 2.25 m away and 0.96 m high (section VI).
"""

from __future__ import annotations

from dataclasses import dataclass

from .params import ConfigError, param


@dataclass(frozen=True)
class DepthIngestConfig:
    """Pinhole deprojection (eq. 23), base-frame transform (eq. 24), range gate."""

    min_range: float = param(0.8, 'nearest valid depth', low=0.0, high=20.0, unit='m')
    max_range: float = param(4.0, 'farthest valid depth', low=0.0, low_open=True, high=20.0,
                             unit='m')
    camera_position: tuple[float, ...] = param(
        (2.25, 0.0, 0.96), 'p_rd of eq. (24): camera optical centre in the base frame',
        length=3, low=-20.0, high=20.0, unit='m')
    camera_rpy: tuple[float, ...] = param(
        (-1.5707963267948966, 0.0, 1.5707963267948966),
        'R_rd of eq. (24) as roll, pitch, yaw (R = Rz Ry Rx) of the REP-103 optical frame '
        '(z forward, x right, y down) in the base frame; the default faces the robot '
        '(optical z = -x, x = +y, y = -z of base_link)',
        length=3, low=-6.2832, high=6.2832, unit='rad')

    def validate(self) -> None:
        if self.min_range >= self.max_range:
            raise ConfigError('min_range', self.min_range,
                              f'must be below max_range ({self.max_range})')


@dataclass(frozen=True)
class CloudFilterConfig:
    """Body removal (Steps 1-6 of section V-B) and the range-of-influence crop."""

    method: str = param('spheres', 'body shape used for removal', choices=('spheres',
                                                                            'capsules'))
    padding: float = param(0.03, 'added to every sphere or capsule radius', low=0.0,
                           high=0.5, unit='m')
    influence_range: float = param(
        0.6, 'points farther than this from the (padded) robot body are dropped', low=0.0,
        low_open=True, high=5.0, unit='m')
