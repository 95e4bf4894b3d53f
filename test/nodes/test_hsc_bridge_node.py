"""hsc_bridge and mock_nx100 as real processes over UDP on 127.0.0.1 and Fast DDS: velocity
tracking, the watchdogs, faults, forged packets, robot restarts, hold and clamping."""

from __future__ import annotations

from collections.abc import Callable
import contextlib
import math
import signal
import socket
import subprocess
import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import numpy as np
import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import SetBool

from dia10_avoidance.core.config.robot import DIA10_JOINTS, DIA10_START
from dia10_avoidance.core.hsc.keys import new_nonce
from dia10_avoidance.core.hsc.protocol import HEADER, MAGIC, HscCodec, StatePacket
from dia10_avoidance.nodes._io_support import free_udp_ports

pytestmark = pytest.mark.ros
CMD = 'forward_velocity_controller/commands'
N = 8
KEY = 'bridge-test-shared-key-0123456789'
BRIDGE, ROBOT = 'hsc_bridge: link', 'mock_nx100: robot'
# The torso's URDF velocity limit, 133 deg/s.
TORSO_VMAX = math.radians(133)


def link_profile(ros, bridge: dict | None = None, nx: dict | None = None) -> tuple:
    host_port, robot_port = free_udp_ports(2)
    path = ros.profile({
        'hsc_bridge': {'local_port': host_port, 'robot_port': robot_port,
                       'diagnostics_period': 0.2, **(bridge or {})},
        'mock_nx100': {'bind_port': robot_port, 'peer_port': host_port,
                       'diagnostics_period': 0.2, **(nx or {})}})
    return path, host_port, robot_port


def values(status: DiagnosticStatus) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


def find(msg: DiagnosticArray, name: str) -> dict[str, str] | None:
    for status in msg.status:
        if status.name == name:
            out = values(status)
            out['_stamp'] = str(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)
            return out
    return None


def wait_diag(diag, name: str, predicate: Callable[[dict], bool] = lambda v: True,
              timeout: float = 20.0, what: str = '') -> dict[str, str]:
    try:
        msg = diag.wait(lambda m: (v := find(m, name)) is not None and predicate(v), timeout,
                        what or f'{name} diagnostics')
    except TimeoutError as exc:  # say what the node last reported
        last = next((v for m in reversed(diag.messages) if (v := find(m, name))), None)
        raise TimeoutError(f'{exc}; the last {name} status: {last}') from None
    return find(msg, name)


class Streamer(threading.Thread):
    """Publishes ``fn(t)`` (t from the start, monotonic) at ``rate`` Hz on absolute
    deadlines, recording what it sent and when."""

    def __init__(self, pub, fn: Callable[[float], np.ndarray], rate: float = 500.0,
                 duration: float = math.inf) -> None:
        super().__init__(daemon=True)
        self.pub, self.fn, self.period, self.duration = pub, fn, 1.0 / rate, duration
        self.sent: list[tuple[float, np.ndarray]] = []
        self.stop_event = threading.Event()
        self.t0 = 0.0

    def run(self) -> None:
        self.t0 = time.monotonic()
        k = 0
        while not self.stop_event.is_set():
            t = time.monotonic() - self.t0
            if t > self.duration:
                return
            u = np.asarray(self.fn(t), dtype=float)
            self.pub.publish(Float64MultiArray(data=u.tolist()))
            self.sent.append((t, u))
            k = max(k + 1, int(t / self.period) + 1)
            delay = self.t0 + k * self.period - time.monotonic()
            if delay > 0:
                time.sleep(delay)

    def stop(self) -> None:
        self.stop_event.set()
        self.join(timeout=5.0)


def start_link(ros, profile, extra_env=None):
    states = ros.subscribe(JointState, 'joint_states')
    nx = ros.start('mock_nx100', params_file=profile, extra_env=extra_env)
    bridge = ros.start('hsc_bridge', params_file=profile, extra_env=extra_env)
    states.wait(timeout=30.0, what='joint_states from the bridge')
    return states, nx, bridge


def _bump(t: float, duration: float) -> float:
    return 0.5 * (1 - math.cos(2 * math.pi * t / duration)) if 0 <= t <= duration else 0.0


def _bump_integral(t: float, duration: float) -> float:
    t = min(max(t, 0.0), duration)
    return 0.5 * (t - duration / (2 * math.pi) * math.sin(2 * math.pi * t / duration))


@pytest.mark.flaky(reruns=2)
def test_command_stream_to_joint_states_tracks_a_velocity_profile_within_one_cycle(ros):
    # Generous watchdogs (both are tested on their own below): on a loaded machine the test
    # process or the bridge may stall for 100 ms and more (seen in CI: the robot side's
    # watchdog ramp then bends the profile), and a watchdog stop is not what this test
    # measures. The bridge then holds the last value, as the integral below does.
    # The freshness windows likewise (test_hsc_replay.py checks them at their defaults).
    profile, _, _ = link_profile(ros, bridge={'command_timeout': 0.5, 'hello_after': 0.5,
                                              'echo_window': 250},
                                 nx={'watchdog_cycles': 250, 'echo_window': 250})
    states, _, _ = start_link(ros, profile)
    pub = ros.publisher(Float64MultiArray, CMD)
    ros.wait_for_subscribers(pub)
    p0 = np.array(states.last.position)
    assert tuple(states.last.name) == DIA10_JOINTS
    peak = np.zeros(N)
    peak[0], peak[2], peak[6] = 0.4, -0.3, 0.25
    duration = 2.0
    clock_offset = time.time() - time.monotonic()
    streamer = Streamer(pub, lambda t: peak * _bump(t, duration), duration=duration + 0.3)
    states.clear()
    streamer.start()
    streamer.join(timeout=30.0)
    # The robot sees zero velocity commands for the last 0.3 s, then the bridge's zeros.
    done = streamer.t0 + clock_offset + duration + 0.3
    final = states.wait(lambda m: m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 > done
                        + 0.1, timeout=10.0, what='joint_states after the profile')
    sent_t = np.array([t for t, _ in streamer.sent] + [duration + 0.3])
    sent_u = np.array([u for _, u in streamer.sent])
    commanded = (sent_u * np.diff(sent_t)[:, None]).sum(axis=0)  # what was held, when
    one_cycle = np.abs(peak) / 500.0
    # The pipeline's delay, sample by sample: each joint_states velocity is one commanded
    # value (all joints from the same command), whose publication time the profile tells.
    delays = []
    for msg in states.messages:
        t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9 - clock_offset - streamer.t0
        r = np.array(msg.velocity[:N])[peak != 0] / peak[peak != 0]
        np.testing.assert_allclose(r, r[0], rtol=1e-9, atol=1e-12)
        if 0.001 < r[0] < 0.999 and 0.0 < t < duration + 0.1:
            rise = duration / (2 * math.pi) * math.acos(1 - 2 * r[0])
            t_pub = min((rise, duration - rise), key=lambda c: abs(t - c))
            delays.append(t - t_pub)
    delays = np.array(delays)
    assert len(delays) > 500
    spread = delays.max() - delays.min()
    # Causal and bounded: every value executed within 0..250 ms of its publication (tens of
    # ms are seen when the two cores of this machine are busy with other work).
    assert delays.min() >= 0.0 and delays.max() < 0.25, (delays.min(), delays.max())
    # Tracking within one cycle's motion. A delay that differs between the speeding-up and
    # the slowing-down half shifts the integral by up to |peak| * spread: on a quiet machine
    # the spread is about a millisecond; it is measured here, not assumed.
    moved = np.array(final.position) - p0
    assert (np.abs(moved[:N] - commanded) <= one_cycle + np.abs(peak) * spread).all(), (
        moved[:N] - commanded, one_cycle, spread)
    np.testing.assert_allclose(final.position[N:], DIA10_START[N:], atol=1e-12)


COMMANDER = r"""
import sys, time
import rclpy
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray
rclpy.init()
node = Node('test_commander')
pub = node.create_publisher(Float64MultiArray, sys.argv[1], 10)
u = [float(v) for v in sys.argv[2:]]
t0, k = time.monotonic(), 0
while True:
    pub.publish(Float64MultiArray(data=u))
    k += 1
    delay = t0 + k * 0.002 - time.monotonic()
    if delay > 0:
        time.sleep(delay)
"""


# Retried once: its deadlines (a 100 ms robot timeout, start-up waits, a stream's
# rate) can be missed when the 2-core machine stalls a process; the failures seen
# passed when run again.
@pytest.mark.flaky(reruns=1)
def test_killing_the_commanding_process_stops_the_robot_and_the_bridge_reports_it(ros):
    # command_timeout 10 ms, max_acceleration 20 rad/s^2; wide freshness windows, so that a
    # stall of this loaded machine is not a refused command (test_hsc_replay.py has them at
    # their defaults)
    profile, _, _ = link_profile(ros, bridge={'hello_after': 0.2, 'echo_window': 100},
                                 nx={'echo_window': 50})
    states, _, bridge = start_link(ros, profile)
    status = ros.subscribe(DiagnosticStatus, 'hsc/status')
    diag = ros.subscribe(DiagnosticArray, '/diagnostics')
    u = [0.5] + [0.0] * (N - 1)
    commander = subprocess.Popen([sys.executable, '-c', COMMANDER, CMD, *map(str, u)],
                                 env=ros.env, stdout=subprocess.DEVNULL,
                                 stderr=subprocess.DEVNULL)
    try:
        states.wait(lambda m: abs(m.velocity[0] - 0.5) < 1e-9, timeout=30.0,
                    what='torso at 0.5 rad/s')
        status.wait(lambda m: m.message == 'streaming', timeout=10.0, what='streaming')
        status.clear()
        diag.clear()
        commander.send_signal(signal.SIGKILL)
        commander.wait(timeout=10.0)
    finally:
        if commander.poll() is None:
            commander.kill()
    report = status.wait(lambda m: m.message.startswith('controller silent'), timeout=10.0,
                         what='controller silent on hsc/status')
    assert report.level == DiagnosticStatus.WARN
    stop = wait_diag(diag, ROBOT, lambda v: v.get('stop.cause') == 'host_zero', timeout=10.0)
    link = wait_diag(diag, BRIDGE, lambda v: int(v['controller_timeouts']) >= 1)
    # On mock_nx100's clock, from the controller's last message: the bridge's 10 ms, then the
    # slowing at the drive's 20 rad/s^2 (25 ms from 0.5 rad/s). Each loop may notice one
    # period late, and the slowing may end one period late: those periods are measured
    # (the longest cycle of each loop), since this machine is shared.
    robot_p = max(float(stop['loop.period_max_ms']), 2.5)
    bridge_p = max(float(link['loop.period_max_ms']), 2.5)
    elapsed, slowing = float(stop['stop.since_source_ms']), float(stop['stop.slowing_ms'])
    decel_ms = float(stop['stop.slowing_speed']) / 20.0 * 1e3
    began = float(stop['stop.slowed_after_source_ms'])
    assert 10.0 - 0.5 <= began <= 10.0 + bridge_p + robot_p + 1.0, stop  # the bridge's limit
    assert decel_ms - 0.5 <= slowing <= decel_ms + robot_p, stop  # the drive's limit
    assert elapsed <= 10.0 + decel_ms + bridge_p + 2 * robot_p + 1.0, stop
    assert 0.0 < float(stop['stop.slowing_speed']) <= 0.5 + 1e-9
    states.clear()
    rest = states.wait(timeout=5.0)
    assert rest.velocity[0] == 0.0
    assert 'commanding zero velocity' in bridge.output()  # and logged


def test_loss_reordering_and_duplicates_are_survived_and_accounted_exactly(ros):
    faults = {'loss': 0.05, 'reorder': 0.05, 'duplicate': 0.05}
    # Generous watchdogs: on this shared machine the commander or the bridge may stall for
    # tens of ms, and a watchdog stop is not what this test is about (see the kill tests).
    profile, _, _ = link_profile(
        ros, bridge={'command_timeout': 0.2, 'hello_after': 1.0, 'echo_window': 1000},
        nx={'watchdog_cycles': 25, 'echo_window': 1000,
            **{f'command_faults.{k}': v for k, v in faults.items()},
            **{f'state_faults.{k}': v for k, v in faults.items()}, 'state_faults.seed': 2})
    states, _, _ = start_link(ros, profile)
    diag = ros.subscribe(DiagnosticArray, '/diagnostics')
    u = [0.2] + [0.0] * (N - 1)
    commander = subprocess.Popen([sys.executable, '-c', COMMANDER, CMD, *map(str, u)],
                                 env=ros.env, stdout=subprocess.DEVNULL,
                                 stderr=subprocess.DEVNULL)
    try:
        first = states.wait(lambda m: abs(m.velocity[0] - 0.2) < 1e-9, timeout=30.0,
                            what='torso moving')
        diag.clear()
        # Commands: counted in the same mock_nx100 snapshot as the injection.
        a = wait_diag(diag, ROBOT, lambda v: int(v['command_faults.reordered']) >= 20
                      and int(v['state_faults.reordered']) >= 20, timeout=60.0)
        # (half a second for the packets sent before snapshot a to be processed, under load)
        b = wait_diag(diag, BRIDGE, lambda v: float(v['_stamp']) > float(a['_stamp']) + 0.5)
        c = wait_diag(diag, ROBOT, lambda v: float(v['_stamp']) > float(b['_stamp']))
        t_first = first.header.stamp.sec + first.header.stamp.nanosec * 1e-9
        last = states.wait(lambda m: m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
                           > t_first + 1.5, timeout=10.0, what='1.5 s of motion')
    finally:
        commander.kill()
        commander.wait(timeout=10.0)

    def injected(v, side):
        g = {k: int(v[f'{side}.{k}']) for k in ('dropped', 'reordered', 'duplicated',
                                                  'pending', 'leading', 'corrupted')}
        return {'lost': g['dropped'] + g['reordered'] - g['pending'] - g['leading'],
                'stale': g['reordered'], 'duplicate': g['duplicated']}

    for snap in (a, c):
        got = {k: int(snap[f'commands.{k}']) for k in ('lost', 'stale', 'duplicate')}
        assert got == injected(snap, 'command_faults')
        assert int(snap['commands.rejected']) == 0
    # States: the bridge's counts lie between two mock_nx100 snapshots taken around them.
    low, high = injected(a, 'state_faults'), injected(c, 'state_faults')
    for k in ('lost', 'stale', 'duplicate'):
        assert low[k] <= int(b[f'rx.{k}']) <= high[k], (k, low, b[f'rx.{k}'], high)
    assert int(b['rx.echo_regressions']) == 0  # never an older command executed
    assert int(b['rx.rejected']) == 0
    # Motion continued at the commanded speed (stalls of this loaded machine aside).
    dt = (last.header.stamp.sec - first.header.stamp.sec
          + (last.header.stamp.nanosec - first.header.stamp.nanosec) * 1e-9)
    # (the states' stamps are taken when each is sent, not when its position was
    # integrated: 0.01 rad allows 50 ms of such jitter on a loaded machine)
    assert 0.5 * 0.2 * dt < last.position[0] - first.position[0] <= 0.2 * dt + 0.01
    window = states.messages[states.messages.index(first):states.messages.index(last)]
    assert np.mean([abs(m.velocity[0] - 0.2) < 1e-9 for m in window]) > 0.8


def newest_host_packet(sock: socket.socket) -> tuple[int, int]:
    """(host nonce, newest sequence number) of the bridge's packets, from one that arrives
    after the call (blocks up to 0.5 s for it). What was queued before is dropped: a socket
    that overflowed while the test waited holds only packets older than the bridge's echo
    window (the kernel drops the newer ones)."""
    sock.settimeout(0.0)
    with contextlib.suppress(BlockingIOError):
        while True:
            sock.recvfrom(2048)
    sock.settimeout(0.5)
    newest = None
    while True:
        try:
            data, _ = sock.recvfrom(2048)
        except (TimeoutError, BlockingIOError):
            assert newest is not None, 'no packet from the bridge'
            return newest
        magic, _, _, _, _, nonce, seq, _, _ = HEADER.unpack_from(data, 0)
        assert magic == MAGIC
        newest = (nonce, seq)
        sock.settimeout(0.0)


# Retried once: its start-up waits can be missed when the 2-core machine stalls a
# process. Its robot timeout is 1 s, not 0.1 s: the exact counts below hold only while
# the link stays up, and a stall of this test's own process of more than 0.1 s between two
# states once dropped it (the counts never matched, twice, on a slow host).
@pytest.mark.flaky(reruns=1)
def test_forged_state_packets_are_rejected_and_robot_silence_is_a_fault(ros):
    host_port, robot_port, foreign_port = free_udp_ports(3)
    profile = ros.profile({'hsc_bridge': {
        'local_port': host_port, 'robot_port': robot_port, 'key_env': 'DIA10_TEST_KEY',
        'diagnostics_period': 0.2, 'robot_timeout': 1.0, 'echo_window': 1000,
        'hello_after': 2.0}})
    status = ros.subscribe(DiagnosticStatus, 'hsc/status')
    diag = ros.subscribe(DiagnosticArray, '/diagnostics')
    states = ros.subscribe(JointState, 'joint_states')
    robot = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    robot.bind(('127.0.0.1', robot_port))
    robot.settimeout(0.5)
    socks = []
    try:
        ros.start('hsc_bridge', params_file=profile, extra_env={'DIA10_TEST_KEY': KEY})
        waiting = status.wait(lambda m: m.level == DiagnosticStatus.ERROR, timeout=30.0,
                              what='no robot: ERROR')
        assert waiting.message == 'waiting for the robot'
        data, host = robot.recvfrom(2048)
        assert host == ('127.0.0.1', host_port) and len(data) == 48  # an HMAC-tagged hello
        keyed = HscCodec(N, KEY.encode())
        nonce = new_nonce(b'\x05\x06\x07\x08\x09\x0a\x0b\x0c')
        bogus = np.full(N, 9.0)

        def state(seq, h, echo, codec=keyed, positions=None):
            p = bogus if positions is None else positions
            return codec.pack_state(StatePacket(nonce, seq, seq, h, echo, p, np.zeros(N)))

        other_port = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        other_port.bind(('127.0.0.1', foreign_port))
        other_addr = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        other_addr.bind(('127.0.0.2', robot_port))  # the robot's port, another address
        socks = [other_port, other_addr]
        good = np.array(DIA10_START[:N])
        for k in range(100):
            h, echo = newest_host_packet(robot)
            flipped = bytearray(state(1, h, echo))
            flipped[70] ^= 0x01
            forged = [(other_port, state(1, h, echo)), (other_addr, state(2, h, echo)),
                      (robot, state(3, h, echo, HscCodec(N))),  # no HMAC while a key is set
                      (robot, state(4, h, echo,
                                    HscCodec(N, b'some-other-key-of-enough-length'))),
                      (robot, bytes(flipped))]
            for sock, data in forged:
                sock.sendto(data, ('127.0.0.1', host_port))
            robot.sendto(state(100 + k, h, echo, positions=good), ('127.0.0.1', host_port))
        link = wait_diag(diag, BRIDGE, lambda v: int(v['rx.states']) == 100
                         and int(v['rx.rejected']) == 500, timeout=20.0)
        assert (int(link['rejected.peer']), int(link['rejected.unauthenticated']),
                int(link['rejected.auth'])) == (200, 100, 200)
        assert all(abs(m.position[0] - good[0]) < 1e-12 for m in states.messages)
        assert len(states.messages) >= 1
        # The robot falls silent: a fault on the status topic and in /diagnostics.
        status.clear()
        silent = status.wait(lambda m: m.message == 'robot silent', timeout=10.0,
                             what='robot silent')
        assert silent.level == DiagnosticStatus.ERROR
        wait_diag(diag, BRIDGE, lambda v: int(v['robot_timeouts']) == 1)
    finally:
        robot.close()
        for s in socks:
            s.close()


def test_a_robot_restart_goes_through_a_hello_and_is_reported(ros):
    profile, _, _ = link_profile(ros, nx={'restart_after': 1.0, 'restart_downtime': 0.3})
    status = ros.subscribe(DiagnosticStatus, 'hsc/status')
    states, nx, bridge = start_link(ros, profile)
    # The counters persist, so this holds however late this subscription was matched.
    back = status.wait(lambda m: int(values(m)['robot_restarts']) >= 1, timeout=30.0,
                       what='a robot restart on hsc/status')
    v = values(back)
    assert int(v['robot_restarts']) == 1 and int(v['robot_timeouts']) >= 1
    assert 'robot restarted (nonce' in v['last_event'] and 'new session' in v['last_event']
    assert back.level != DiagnosticStatus.ERROR  # WARN: no controller commands in this test
    states.clear()
    again = states.wait_count(50, timeout=10.0)  # joint_states flow again
    assert again[-1].position[0] == pytest.approx(DIA10_START[0], abs=1e-9)
    out = bridge.output()
    assert 'robot silent for' in out and 'robot restarted (nonce' in out
    assert out.index('robot silent for') < out.index('robot restarted (nonce')
    assert 'simulated controller restart' in nx.output()


def test_hold_service_clamping_and_refused_commands(ros):
    profile, _, _ = link_profile(ros)
    states, _, bridge = start_link(ros, profile)
    diag = ros.subscribe(DiagnosticArray, '/diagnostics')
    status = ros.subscribe(DiagnosticStatus, 'hsc/status')
    pub = ros.publisher(Float64MultiArray, CMD)
    ros.wait_for_subscribers(pub)
    command = np.zeros(N)
    command[0] = 1000.0  # far above the torso's 133 deg/s
    streamer = Streamer(pub, lambda t: command, rate=250.0)
    streamer.start()
    try:
        states.wait(lambda m: abs(m.velocity[0] - TORSO_VMAX) < 1e-6, timeout=30.0,
                    what='torso at its URDF velocity limit')
        assert all(m.velocity[0] <= TORSO_VMAX + 1e-9 for m in states.messages)
        command[0] = -0.3
        states.wait(lambda m: abs(m.velocity[0] + 0.3) < 1e-9, timeout=10.0, what='-0.3')
        resp = ros.call(SetBool, 'hsc/hold', SetBool.Request(data=True))
        assert resp.success
        states.clear()
        states.wait(lambda m: m.velocity[0] == 0.0, timeout=10.0, what='held at rest')
        status.wait(lambda m: m.message.startswith('holding'), timeout=10.0, what='holding')
        ros.call(SetBool, 'hsc/hold', SetBool.Request(data=False))
        states.wait(lambda m: abs(m.velocity[0] + 0.3) < 1e-9, timeout=10.0,
                    what='moving again after release')
    finally:
        streamer.stop()
    for data in ([1.0] * 3, [float('nan')] * N, [0.0] * (N - 1) + [float('inf')]):
        pub.publish(Float64MultiArray(data=data))
    link = wait_diag(diag, BRIDGE, lambda v: int(v['commands.refused']) == 3, timeout=10.0)
    assert int(link['commands.clamped']) > 0
    assert 'refused a command' in bridge.output()
    assert bridge.alive()


def test_a_key_variable_that_is_not_set_stops_the_bridge_with_a_message(ros):
    profile = ros.profile({'hsc_bridge': {'key_env': 'DIA10_NO_SUCH_KEY_VARIABLE'}})
    proc = ros.start('hsc_bridge', params_file=profile)
    assert proc.wait(timeout=30.0) == 2
    assert "'hsc_bridge.key_env' = 'DIA10_NO_SUCH_KEY_VARIABLE'" in proc.output()
    proc = ros.start('hsc_bridge', params_file=ros.profile(
        {'hsc_bridge': {'robot_address': '192.168.1.300'}}))
    assert proc.wait(timeout=30.0) == 2
    assert 'IPv4 address' in proc.output()
