"""Parameters of the reactive controller (section ``controller`` of a profile).

Defaults are the paper's figures (section VI): Kp = 70 I s^-1, Ko = 70 I rad s^-1,
alpha = -1e-2, k_LO = 5, eta_lim = 0.6 m, v_max = 0.35 m/s, rho = 0.6 m, b = 9.
"""

from __future__ import annotations

from dataclasses import dataclass

from .params import param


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
