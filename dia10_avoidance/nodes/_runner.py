"""The Jazzy ``main()`` idiom shared by every node executable.

``rclpy.init``, build the node, spin until Ctrl-C (SIGINT) or SIGTERM, then destroy the node
and ``rclpy.try_shutdown()``. A configuration error stops the node at start-up with exit
code 2 and a message naming the parameter and what is allowed. A node that sets an
``exit_code`` attribute (e.g. 1 after a failure found while running) exits with it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import os
import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node

from dia10_avoidance.core.config.schema import ConfigError

from ._fastdds import large_data_env, remove_stale_shm, udp_buffer_shortfall
from ._liveness import InputWatch

EXIT_CONFIG = 2
SHUTDOWN_WAIT = 1.0  # s, how long an exception may precede the context's shutdown


def _shut_down(node: Node, wait: float) -> bool:
    """True when ``node``'s context is shut down now or within ``wait`` seconds."""
    deadline = time.monotonic() + wait
    while node.context.ok():
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.01)
    return True


def executable(factory: Callable[[], Node]) -> str:
    """The node executable ``factory`` belongs to (``cloud_filter`` for
    dia10_avoidance.nodes.cloud_filter), also when its module runs as ``__main__``
    (``python -m dia10_avoidance.nodes.cloud_filter``)."""
    module = factory.__module__
    if module == '__main__':
        spec = getattr(sys.modules.get('__main__'), '__spec__', None)
        module = spec.name if spec is not None else os.path.splitext(
            os.path.basename(sys.argv[0]))[0]
    return module.rsplit('.', 1)[-1]


def run(factory: Callable[[], Node], args: Sequence[str] | None = None,
        threads: int = 1) -> int:
    """Run the node built by ``factory`` until shutdown; returns the process exit code."""
    argv = list(sys.argv if args is None else args)
    if any(a in ('-h', '--help') for a in argv[1:]) and '--ros-args' not in argv:
        doc = (sys.modules[factory.__module__].__doc__ or '').strip()
        print(doc or 'A dia10_avoidance node.')
        print('\nusage: <node> [--ros-args --params-file config/dia10.yaml '
              '[-p name:=value] [-r from:=to]]')
        return 0
    if os.environ.get('DIA10_SHM_CLEAN', '1') != '0':
        removed = remove_stale_shm()  # data segments of killed processes (nodes/_fastdds.py)
        if removed:
            print(f'[INFO] removed {len(removed)} shared-memory file(s) that dead processes '
                  f'left in /dev/shm: {", ".join(p.name for p in removed)}', flush=True)
    # This node's Fast DDS profile (shared memory only for the nodes of large messages),
    # unless the user chose one; Fast DDS reads it when the first participant is made.
    profile = large_data_env(os.environ, executable(factory))
    print(f'[INFO] Fast DDS profile: {profile or "the middleware defaults"}', flush=True)
    shortfall = udp_buffer_shortfall(profile, executable(factory))
    if shortfall:
        print(f'[WARN] {shortfall}', flush=True)
    rclpy.init(args=argv)
    node = None
    watch = None
    code = 0
    try:
        node = factory()
        watch = InputWatch(node)  # every input counted; silent ones on /diagnostics
        if threads > 1:
            executor = MultiThreadedExecutor(num_threads=threads)
            executor.add_node(node)
            executor.spin()
        else:
            rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ConfigError as exc:
        print(f'[FATAL] configuration error: {exc}', file=sys.stderr, flush=True)
        code = EXIT_CONFIG
    except Exception:
        # rclpy can raise from a take in flight while Ctrl-C / SIGTERM shuts the context
        # down (seen: RuntimeError 'Unable to convert call argument'); that is a clean stop.
        # The signal handler shuts the context down from its own thread, so the exception
        # can arrive just before the context says so: wait for it briefly.
        if node is None or not _shut_down(node, SHUTDOWN_WAIT):
            raise
    finally:
        if watch is not None:
            watch.close()
        if node is not None:
            close = getattr(node, 'close', None)
            if close is not None:
                close()
            if code == 0:  # a node may report a failure found after start-up
                code = int(getattr(node, 'exit_code', 0) or 0)
            node.destroy_node()
        rclpy.try_shutdown()
    return code
