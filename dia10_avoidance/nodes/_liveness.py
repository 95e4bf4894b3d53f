"""Inputs that stop arriving: a subscription with matched publishers that delivers nothing.

A node restarted after a crash can come up *deaf*: discovery (UDP) matches its subscriptions
with their publishers, but a transport that failed to open (a Fast DDS shared-memory port,
for example) never delivers the data. :class:`InputWatch`, attached to every node by
``nodes/_runner.py``, counts what each subscription delivers and publishes one
DiagnosticStatus ``<node>: inputs`` on /diagnostics, in each of the node's own diagnostics
arrays (after the node's statuses), or each ``inputs.period`` seconds for a node that
publishes none:

- level ERROR ("silent: <topic> ...") when a streaming input has at least one matched
  publisher and has delivered nothing for ``inputs.silent_timeout`` seconds, counted from the
  later of its last message and the moment a publisher was first seen;
- per topic: matched publishers, messages received, seconds since the last one; and the
  process id, which tells one start of a node from the next.

A node that dia10-bringup started again after a death (``DIA10_RESTARTED`` set in its
environment) and whose streaming input has had a matched publisher for
``inputs.exit_when_deaf`` seconds without ever delivering a message came up deaf: it logs
why, naming the nodes that publish that input, and exits with code 3 (:data:`EXIT_DEAF`);
bringup starts it once more, and restarts those publishers too when it comes up deaf to
them twice in a row (the file ``DIA10_DEAF_REPORT`` names, set by bringup). Fast DDS
sometimes matches a restarted participant and never delivers to it, over shared memory and
over UDP alike (docs/transport.md); a new process is heard.

Event inputs (a goal pose, published only now and then) are listed but never called silent:
a node names them in its ``event_inputs`` attribute (resolved topic names). Subscriptions
that no executor spins (the controller and sim_camera take their joint states in their own
threads) count through :func:`note`, called after each successful take.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
import json
import os
from pathlib import Path
import threading
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

from dia10_avoidance.core.config.inputs import InputsConfig
from dia10_avoidance.core.config.schema import leaves


@dataclass
class InputCount:
    """What one subscription has delivered (monotonic seconds)."""

    topic: str
    event: bool = False
    taken: bool = False  # taken by the node's own thread, not delivered by the executor
    received: int = 0
    last: float | None = None  # last message
    last_empty: float | None = None  # last take that found nothing (taken inputs)
    first_publisher: float | None = None  # first time a matched publisher was seen


EXIT_DEAF = 3  # exit code of a restarted node that came up deaf
DEAF_REPORT = 'DIA10_DEAF_REPORT'  # a file for the deaf input's topic and its writers


def deaf_writers(node: Node, topic: str) -> list[str]:
    """The fully qualified names of the nodes that publish ``topic`` (from discovery)."""
    try:
        infos = node.get_publishers_info_by_topic(topic)
    except Exception:
        return []
    names = set()
    for info in infos:  # a node whose graph information has not arrived is named
        ns = info.node_namespace.rstrip('/')  # _NODE_NAMESPACE_UNKNOWN_/_NODE_NAME_UNKNOWN_
        names.add(f'{ns}/{info.node_name}')
    return sorted(names)
RESTARTED = 'DIA10_RESTARTED'  # set by dia10-bringup in the environment of a restarted node


@dataclass(frozen=True)
class InputState:
    """The verdict on one input at one instant."""

    topic: str
    publishers: int
    received: int
    age: float | None  # s since the last message, None before the first
    silent: bool


def judge(count: InputCount, publishers: int, now: float, timeout: float) -> InputState:
    """Silent: a streaming input with a matched publisher and nothing for ``timeout`` s.

    The silence is counted from the later of the last message and the first sight of a
    publisher, so a node that starts before its publishers is not called deaf. An input the
    node takes in its own thread is silent only when a take found nothing more than
    ``timeout`` after the last message: a thread that comes late (a starved machine) is not
    a deaf transport, and takes the newest message when it comes. ``count`` is
    updated: ``first_publisher`` is set at the first call that sees one, and cleared when no
    publisher is matched (a publisher that comes back starts the count again).
    """
    if publishers <= 0:
        count.first_publisher = None
    elif count.first_publisher is None:
        count.first_publisher = now
    age = None if count.last is None else now - count.last
    silent = False
    if not count.event and publishers > 0 and count.first_publisher is not None:
        since = max(count.first_publisher, count.last or count.first_publisher)
        silent = now - since > timeout
        if count.taken:
            silent = silent and count.last_empty is not None and \
                count.last_empty - since > timeout
    return InputState(count.topic, publishers, count.received, age, silent)


def deaf_since_start(count: InputCount, publishers: int, now: float, after: float) -> bool:
    """A streaming input that has had a matched publisher for more than ``after`` s (since
    ``count.first_publisher``) and has never delivered a message; ``after`` 0: never."""
    return (after > 0 and not count.event and count.received == 0 and publishers > 0
            and count.first_publisher is not None and now - count.first_publisher > after)


_lock = threading.Lock()
_counts: dict[int, InputCount] = {}  # id(subscription) -> its count


def note(subscription: Any, got: bool = True) -> None:
    """Count one take from ``subscription`` outside the executor: a message, or nothing."""
    count = _counts.get(id(subscription))
    if count is not None:
        with _lock:
            if got:
                count.received += 1
                count.last = time.monotonic()
            else:
                count.last_empty = time.monotonic()


def _setting(node: Node, name: str) -> float:
    """``inputs.<name>``: declared and checked with the node's schema (nodes/_params.py), or
    declared here at its default for a node without one."""
    full = f'inputs.{name}'
    if not node.has_parameter(full):
        leaf = next(leaf for leaf in leaves(InputsConfig) if leaf.name == name)
        node.declare_parameter(full, leaf.default, ParameterDescriptor(
            description=leaf.spec.description, read_only=True))
    return float(node.get_parameter(full).value)


class InputWatch:
    """Counts every subscription of a node and reports silent ones on /diagnostics."""

    def __init__(self, node: Node) -> None:
        self.node = node
        self.timeout = _setting(node, 'silent_timeout')
        period = _setting(node, 'period')
        deaf_after = _setting(node, 'exit_when_deaf')
        self.deaf_after = deaf_after if os.environ.get(RESTARTED) else 0.0
        events = set(getattr(node, 'event_inputs', ()))
        self._subs: list[tuple[Any, InputCount]] = []
        taken = tuple(getattr(node, 'taken_subscriptions', ()))
        for sub in [*node.subscriptions, *taken]:
            count = InputCount(sub.topic_name, event=sub.topic_name in events,
                               taken=any(sub is t for t in taken))
            _counts[id(sub)] = count
            self._subs.append((sub, count))
            if not count.taken:
                sub.callback = self._counting(sub.callback, count)
        self._silent: set[str] = set()
        # The status rides in the node's own /diagnostics arrays, after its statuses; a
        # node without any gets a publisher of its own.
        own = [p for p in node.publishers if p.topic_name == '/diagnostics']
        for pub in own:
            pub.publish = self._appending(pub.publish)
        if not own:
            self._pub = node.create_publisher(DiagnosticArray, '/diagnostics', 10)
            self._timer = node.create_timer(period, self.publish)

    def _appending(self, publish):
        def with_inputs(msg):
            if isinstance(msg, DiagnosticArray):
                msg.status.append(self.status())
            return publish(msg)
        return with_inputs

    @staticmethod
    def _counting(callback, count: InputCount):
        def counted(*args):
            with _lock:
                count.received += 1
                count.last = time.monotonic()
            return callback(*args)
        return counted

    def states(self, now: float | None = None) -> list[InputState]:
        now = time.monotonic() if now is None else now
        with _lock:
            states = []
            for sub, count in self._subs:
                publishers = sub.get_publisher_count()
                states.append(judge(count, publishers, now, self.timeout))
                if deaf_since_start(count, publishers, now, self.deaf_after):
                    self._exit_deaf(count.topic, publishers)
            return states

    def _exit_deaf(self, topic: str, publishers: int) -> None:
        """End this restarted process, which came up deaf, so that bringup starts it again;
        the publishing nodes are named in the log and in the file ``DIA10_DEAF_REPORT``
        names (set by bringup), which restarts them too when this happens again."""
        if getattr(self.node, 'exit_code', 0) == EXIT_DEAF:
            return
        writers = deaf_writers(self.node, topic)
        report = os.environ.get(DEAF_REPORT)
        if report:
            with contextlib.suppress(OSError):
                Path(report).write_text(json.dumps({'topic': topic, 'writers': writers}))
        self.node.get_logger().fatal(
            f'input {topic} has had {publishers} matched publisher(s) '
            f'({", ".join(writers) or "unnamed"}) for more than '
            f'{self.deaf_after:g} s and has delivered nothing since this restart: this '
            f'process came up deaf; exiting with code {EXIT_DEAF} to be started again')
        self.node.exit_code = EXIT_DEAF
        self.node.context.try_shutdown()

    def publish(self) -> None:
        """The inputs status alone, for a node that publishes no diagnostics itself."""
        msg = DiagnosticArray(status=[self.status()])
        msg.header.stamp = self.node.get_clock().now().to_msg()
        self._pub.publish(msg)

    def status(self) -> DiagnosticStatus:
        """The ``<node>: inputs`` status now; logs an input that falls silent or comes
        back."""
        states = self.states()
        silent = [s for s in states if s.silent]
        values = [KeyValue(key='pid', value=str(os.getpid()))]  # which start of the node
        for s in states:
            values += [KeyValue(key=f'{s.topic} publishers', value=str(s.publishers)),
                       KeyValue(key=f'{s.topic} received', value=str(s.received)),
                       KeyValue(key=f'{s.topic} age_s',
                                value='never' if s.age is None else f'{s.age:.3f}')]
        if silent:
            level = DiagnosticStatus.ERROR
            message = 'silent: ' + ', '.join(
                f'{s.topic} ({s.publishers} publisher(s), nothing for more than '
                f'{self.timeout:g} s)' for s in silent)
        else:
            level, message = DiagnosticStatus.OK, f'{len(states)} input(s) arriving'
        for s in silent:
            if s.topic not in self._silent:
                self.node.get_logger().error(
                    f'input {s.topic} is silent: {s.publishers} matched publisher(s), '
                    f'nothing received for more than {self.timeout:g} s (a transport that '
                    'failed to open?); treating it as missing')
        for topic in self._silent - {s.topic for s in silent}:
            self.node.get_logger().info(f'input {topic} arrives again')
        self._silent = {s.topic for s in silent}
        return DiagnosticStatus(level=level, name=f'{self.node.get_name()}: inputs',
                                hardware_id=self.node.get_fully_qualified_name(),
                                message=message, values=values)

    def close(self) -> None:
        for sub, _count in self._subs:
            _counts.pop(id(sub), None)
