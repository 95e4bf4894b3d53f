"""Speed and separation monitoring after ISO/TS 15066 (clause 5.5.4), stepped each cycle.

Protective separation distance (ISO/TS 15066 eq. 1, with constant speeds over the
interval, as its eq. 2-5 allow):

    S_p = S_h + S_r + S_s + C + Z_d + Z_r                                        (S1)
    S_h = v_h (T_r + T_s)      person's motion while the robot reacts and stops   (S2)
    S_r = v_r T_r              robot's motion during its reaction time            (S3)
    S_s = max(S_s0, v_r^2 / (2 a)),  T_s = max(T_s0, v_r / a)  (a > 0; else S_s0, T_s0)
                                robot's stopping distance and time                 (S4)
    T_r = T_reaction + T_latency                                                   (S5)

v_h (m/s) is the person's speed toward the robot: measured (floored by
``min_person_speed``) or, when unknown (None), the standard's 1.6 m/s; v_r (m/s) is the
robot's speed toward the person (negative values count as 0). C is the intrusion distance,
Z_d and Z_r the position uncertainties of person and robot (m). A tracked speed is the
speed of a whole cluster (a person), which misses a hand reaching out of a body at rest,
so the monitor also filters the rate at which the separation d shrinks,

    c_k = min(c_max, c_{k-1} + dt / (tau + dt) ((d_{k-1} - d_k) / dt - c_{k-1}))     (S8)

(reset when d is not finite; c_max = ``max_closing_speed``, 2.0 m/s, the hand speed of
ISO 13855: a faster drop is a new nearest point, not motion). The raw difference of a
separation that changes with each depth frame is a train of spikes; the filter integrates
them into the mean rate, as :class:`.escape.RepulsionRateFilter` does for f_r. The monitor
uses v_h' = max(v_h, c - v_r) in (S2): the separation closes at v_h + v_r, so c - v_r is
the person's part of it (``use_closing_rate``).

The monitor compares the measured separation d (m, robot surface to nearest person point)
with S_p each cycle and scales the robot command by s in [0, 1]:

    target(d) = 0 for d <= S_p, 1 for d >= S_p + M, else smoothstep((d - S_p) / M)  (S6)
    s_k = min(target, s_{k-1} + dt / T_resume)    (falls at once, rises at 1/T_resume)  (S7)

with the states (their values are the status codes):

    CLEAR            s = 1, d >= S_p + M.
    SLOWING          S_p < d, s < 1 (the target, or the rate limit of (S7) catching up).
    PROTECTIVE_STOP  entered whenever d <= S_p; s = 0 until d > S_p + H has held
                     continuously for T_hold.
    RESUMING         after a protective stop: s ramps up by (S7); when it reaches the
                     target it becomes CLEAR (target 1) or SLOWING.

A separation that is not a number (the distance could not be computed) counts as 0: stop.
+inf means nobody is there. Time is an argument (s); nothing here reads a clock.
"""

from __future__ import annotations

from dataclasses import dataclass
import enum
import math

from dia10_avoidance.core.config.safety import SsmConfig


class SsmState(enum.IntEnum):
    """Monitor states; the values are the status codes published in diagnostics."""

    CLEAR = 0
    SLOWING = 1
    PROTECTIVE_STOP = 2
    RESUMING = 3


# diagnostic_msgs/DiagnosticStatus levels (OK = 0, WARN = 1, ERROR = 2) for each state
DIAGNOSTIC_LEVEL = {
    SsmState.CLEAR: 0,
    SsmState.SLOWING: 0,
    SsmState.PROTECTIVE_STOP: 1,
    SsmState.RESUMING: 0,
}

STATE_MESSAGE = {
    SsmState.CLEAR: 'clear: full speed',
    SsmState.SLOWING: 'slowing: separation approaching the protective distance',
    SsmState.PROTECTIVE_STOP: 'protective stop: separation below the protective distance',
    SsmState.RESUMING: 'resuming after a protective stop',
}


@dataclass(frozen=True)
class Separation:
    """The terms of (S1-S5), m and s."""

    person_speed: float  # v_h used, m/s
    person_speed_known: bool  # a measured speed was given
    closing_speed: float  # c of (S8) given, m/s (0: none)
    robot_speed: float  # v_r used (>= 0), m/s
    reaction_time: float  # T_r incl. latency, s
    stopping_time: float  # T_s, s
    s_h: float
    s_r: float
    s_s: float
    c: float
    z_d: float
    z_r: float

    @property
    def total(self) -> float:
        """S_p of (S1), m."""
        return self.s_h + self.s_r + self.s_s + self.c + self.z_d + self.z_r


def protective_separation(person_speed: float | None, robot_speed: float,
                          config: SsmConfig, closing_speed: float = 0.0) -> Separation:
    """(S1-S5) for a person speed (m/s, None: unknown) and a robot speed toward them (m/s).

    ``closing_speed`` (m/s): the rate at which the separation shrinks, c of (S8); v_h is
    at least c - v_r.
    """
    known = person_speed is not None and math.isfinite(person_speed)
    if known:
        v_h = max(float(person_speed), 0.0, config.min_person_speed)
    else:
        v_h = config.unknown_person_speed
    v_r = float(robot_speed)
    if not math.isfinite(v_r):
        raise ValueError(f'robot speed must be finite, got {robot_speed}')
    v_r = max(v_r, 0.0)
    c = float(closing_speed) if math.isfinite(closing_speed) else 0.0
    v_h = max(v_h, c - v_r)
    t_r = config.reaction_time + config.sensor_latency
    t_s, s_s = config.stop_time, config.stop_distance
    a = config.stop_deceleration
    if a > 0.0:
        t_s = max(t_s, v_r / a)
        s_s = max(s_s, v_r * v_r / (2.0 * a))
    return Separation(
        person_speed=v_h, person_speed_known=known, closing_speed=c, robot_speed=v_r,
        reaction_time=t_r,
        stopping_time=t_s, s_h=v_h * (t_r + t_s), s_r=v_r * t_r, s_s=s_s,
        c=config.intrusion_distance, z_d=config.person_uncertainty,
        z_r=config.robot_uncertainty)


def slow_down_target(separation: float, s_p: float, margin: float) -> float:
    """(S6): the speed scale the separation allows, in [0, 1]."""
    if not separation > s_p:
        return 0.0
    x = (separation - s_p) / margin
    if x >= 1.0:
        return 1.0
    return x * x * (3.0 - 2.0 * x)


@dataclass(frozen=True)
class SsmOutput:
    """What the monitor decided in one cycle."""

    state: SsmState
    scale: float  # multiply the robot command by this, in [0, 1]
    separation: float  # d used, m (NaN input -> 0)
    protective_distance: float  # S_p, m
    terms: Separation
    target: float  # scale (S6) allows before the rate limit
    stopped_for: float  # s since the current protective stop began (0 if not stopped)
    clear_for: float  # s the separation has been above S_p + H during a stop
    stops: int  # protective stops since the monitor was made

    @property
    def code(self) -> int:
        return int(self.state)

    @property
    def message(self) -> str:
        return STATE_MESSAGE[self.state]

    @property
    def level(self) -> int:
        return DIAGNOSTIC_LEVEL[self.state]


class SsmMonitor:
    """The state machine of the module docstring; call :meth:`step` once per cycle."""

    def __init__(self, config: SsmConfig | None = None) -> None:
        self.config = config or SsmConfig()
        self.state = SsmState.CLEAR
        self.scale = 1.0
        self.stops = 0
        self._t: float | None = None
        self._stop_since = 0.0
        self._clear_since: float | None = None
        self._last_d: float | None = None  # previous finite separation, for (S8)
        self._last_capture: float | None = None  # its obstacle data's capture time, s
        self.closing_speed = 0.0

    def step(self, t: float, separation: float, person_speed: float | None,
             robot_speed: float, capture_time: float | None = None) -> SsmOutput:
        """One cycle at time ``t`` (s) with the separation (m), v_h (m/s or None), v_r (m/s).

        ``capture_time``: when the obstacle data behind the separation was captured (s, the
        clock of ``t``). Given, (S8) is stepped once per new capture over the capture
        times, so the rate follows the camera, not when each frame happened to arrive (a
        backlog delivering two frames at once would read as twice the speed); None: once
        per call over ``t``.

        Raises ValueError when ``t`` goes back in time (equal stamps are a zero step).
        """
        t = float(t)
        if not math.isfinite(t):
            raise ValueError(f'time must be finite, got {t}')
        if self._t is not None and t < self._t:
            raise ValueError(f'time {t} is before the previous step {self._t}')
        dt = 0.0 if self._t is None else t - self._t
        self._t = t
        cfg = self.config
        d = float(separation)
        self._closing(d, dt if capture_time is None else self._capture_step(capture_time))
        if math.isnan(d):
            d = 0.0
        closing = self.closing_speed if cfg.use_closing_rate else 0.0
        terms = protective_separation(person_speed, robot_speed, cfg, closing)
        s_p = terms.total
        if not cfg.enabled:
            self.state, self.scale = SsmState.CLEAR, 1.0
            return self._output(d, terms, 1.0, t)
        target = slow_down_target(d, s_p, cfg.slow_margin)
        if d <= s_p:
            if self.state is not SsmState.PROTECTIVE_STOP:
                self.stops += 1
                self._stop_since = t
            self.state = SsmState.PROTECTIVE_STOP
            self._clear_since = None
            self.scale = 0.0
            return self._output(d, terms, target, t)
        if self.state is SsmState.PROTECTIVE_STOP:
            if d > s_p + cfg.resume_hysteresis:
                if self._clear_since is None:
                    self._clear_since = t
                if t - self._clear_since >= cfg.resume_hold_time:
                    self.state = SsmState.RESUMING
                    self._clear_since = None
                    dt = 0.0  # the ramp starts now, from 0
            else:
                self._clear_since = None
            if self.state is SsmState.PROTECTIVE_STOP:
                self.scale = 0.0
                return self._output(d, terms, target, t)
        self.scale = min(target, self.scale + dt / cfg.resume_time)
        if self.state is SsmState.RESUMING and self.scale < target:
            pass  # still ramping
        elif self.scale >= 1.0:
            self.state = SsmState.CLEAR
        else:
            self.state = SsmState.SLOWING
        return self._output(d, terms, target, t)

    def _capture_step(self, capture: float) -> float:
        """The time step of (S8) over capture times: 0 for the same frame again (no new
        measurement), NaN when the capture goes back (a restart)."""
        last, self._last_capture = self._last_capture, float(capture)
        if last is None:
            return 0.0
        step = float(capture) - last
        return step if step >= 0.0 else math.nan

    def _closing(self, d: float, dt: float) -> None:
        """(S8)."""
        if not math.isfinite(d) or math.isnan(dt):
            self._last_d, self.closing_speed = (d if math.isfinite(d) else None), 0.0
            return
        if self._last_d is None:
            self._last_d, self.closing_speed = d, 0.0
            return
        if dt > 0.0:
            raw = (self._last_d - d) / dt
            tau = self.config.closing_time_constant
            c = self.closing_speed + dt / (tau + dt) * (raw - self.closing_speed)
            self.closing_speed = min(self.config.max_closing_speed, c)
            self._last_d = d

    def _output(self, d: float, terms: Separation, target: float, t: float) -> SsmOutput:
        stopped = self.state is SsmState.PROTECTIVE_STOP
        return SsmOutput(
            state=self.state, scale=self.scale, separation=d,
            protective_distance=terms.total, terms=terms, target=target,
            stopped_for=(t - self._stop_since) if stopped else 0.0,
            clear_for=(t - self._clear_since) if stopped and self._clear_since is not None
            else 0.0,
            stops=self.stops)
