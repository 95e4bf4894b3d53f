"""The Fast DDS profiles of the package, one per kind of node, set by the package.

The nodes that move images and clouds (:data:`LARGE_DATA_NODES`) get
config/fastdds_large_data.xml (shared memory with a 64 MB segment, and UDPv4); every other
node gets config/fastdds_small_data.xml (UDPv4 only), so that no 500 Hz writer uses the
shared-memory ports, which a process killed at the wrong moment leaves locked
(docs/transport.md). Tools, which may subscribe to anything, get the large-data profile.

Fast DDS reads ``FASTRTPS_DEFAULT_PROFILES_FILE`` when a process creates its first
participant (rclpy.init + the first node), so :func:`large_data_env` must run before that:
every node's ``main()`` calls it (nodes/_runner.py), dia10-bringup and the test harness for
every process they start, dia10-bench for itself and the nodes it starts.

Discovery held to this host (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, as the tests, the
demo and the benches run) is carried by the profile itself: under LOCALHOST rmw_fastrtps_cpp
(Jazzy) appends its own shared-memory transport and a second UDPv4 transport to the
profile's, which would put every node, the 500 Hz ones too, on shared memory. So for
LOCALHOST the package gives the ``*_localhost.xml`` twin of the node's profile (the same
transports, with rmw's LOCALHOST discovery written out and the sockets on 127.0.0.1) and
asks rmw for SYSTEM_DEFAULT, under which rmw leaves the profile alone
(:func:`hold_to_localhost`). ``DIA10_FASTDDS_LOCALHOST=rmw`` leaves LOCALHOST to rmw, as
before the twins (for comparison).

Left alone: a profile the user chose (``FASTRTPS_DEFAULT_PROFILES_FILE`` or
``FASTDDS_DEFAULT_PROFILES_FILE`` set to a file that is not one of the package's), another
RMW (``RMW_IMPLEMENTATION`` not Fast DDS), and ``DIA10_FASTDDS_PROFILE=none`` (the
middleware's defaults). ``DIA10_FASTDDS_PROFILE=shm`` gives every node the large-data
profile (shared memory everywhere, as before the split), ``DIA10_FASTDDS_PROFILE=udp`` the
small-data one (UDP everywhere, no file in /dev/shm); ``DIA10_FASTDDS_PROFILE=<path>``
gives every node that file.

:func:`keep_large_buffers` is the other half of moving multi-megabyte messages quickly: a
raw 640 x 480 cloud is 2.5-3.7 MB, and every take (the middleware's buffers, then the
Python message) and publish allocates buffers of that size. glibc serves an allocation
this large with a fresh ``mmap`` and unmaps it on free (its threshold starts at 128 kB),
so each message pays a page fault per 4 kB page touched, about 600 per cloud: measured
here, a take of a 2.5 MB cloud took 2.7 ms of CPU, 0.9 ms with the buffers kept.
"""

from __future__ import annotations

from collections.abc import MutableMapping
import contextlib
import ctypes
import ctypes.util
import fcntl
import os
from pathlib import Path
import re
import sys

from dia10_avoidance.core.config.resources import resolve

PROFILE = 'package://dia10_avoidance/config/fastdds_large_data.xml'
SMALL_PROFILE = 'package://dia10_avoidance/config/fastdds_small_data.xml'
LOCAL_PROFILE = 'package://dia10_avoidance/config/fastdds_large_data_localhost.xml'
LOCAL_SMALL_PROFILE = 'package://dia10_avoidance/config/fastdds_small_data_localhost.xml'
PROFILE_VARIABLES = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')
SWITCH = 'DIA10_FASTDDS_PROFILE'
RANGE = 'ROS_AUTOMATIC_DISCOVERY_RANGE'
LOCALHOST_SWITCH = 'DIA10_FASTDDS_LOCALHOST'
# The node executables that publish or subscribe to depth images or raw clouds.
LARGE_DATA_NODES = frozenset({'sim_camera', 'depth_ingest', 'cloud_filter', 'bag_player'})


def profile_for(node: str | None, localhost: bool = False) -> str:
    """The package's profile (a package:// URI) for the node executable ``node``; None (a
    tool, or a process that is not a node) gets the large-data one. ``localhost``: the twin
    that holds discovery to this host."""
    small = node is not None and node not in LARGE_DATA_NODES
    if localhost:
        return LOCAL_SMALL_PROFILE if small else LOCAL_PROFILE
    return SMALL_PROFILE if small else PROFILE


def _files(*uris: str) -> set[str]:
    return {str(resolve(uri)) for uri in uris}


def wants_localhost(env: MutableMapping[str, str]) -> bool:
    """Whether ``env`` asks for discovery on this host only, in a form the package's
    profiles carry: ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (or the older
    ``ROS_LOCALHOST_ONLY=1``), or SYSTEM_DEFAULT with one of the package's localhost
    profiles already set (by :func:`hold_to_localhost` in a parent process). Not with
    ``ROS_STATIC_PEERS`` (other hosts are asked for then, which rmw adds itself), nor with
    ``DIA10_FASTDDS_LOCALHOST=rmw`` (rmw's own LOCALHOST set-up, for comparison)."""
    if env.get('ROS_STATIC_PEERS') or env.get(LOCALHOST_SWITCH, '').lower() == 'rmw':
        return False
    if env.get(RANGE) == 'LOCALHOST' or env.get('ROS_LOCALHOST_ONLY') == '1':
        return True
    return (env.get(RANGE) == 'SYSTEM_DEFAULT'
            and env.get(PROFILE_VARIABLES[0]) in _files(LOCAL_PROFILE, LOCAL_SMALL_PROFILE))


def hold_to_localhost(env: MutableMapping[str, str]) -> None:
    """Ask rmw for SYSTEM_DEFAULT discovery, so that it adds no transport of its own to the
    profile; for a profile that holds discovery to this host itself (``*_localhost.xml``)."""
    env[RANGE] = 'SYSTEM_DEFAULT'
    env.pop('ROS_LOCALHOST_ONLY', None)


def large_data_env(env: MutableMapping[str, str], node: str | None = None) -> str | None:
    """Point ``env`` (e.g. ``os.environ``) at the package's profile for ``node`` (its
    executable's name; None: a tool) when nothing else is chosen; returns the profile file
    in effect for Fast DDS, or None. A variable that holds one of the package's own
    profiles (set by a parent process for itself) is replaced by the one for ``node``.
    Under LOCALHOST discovery the profile is the node's ``*_localhost.xml`` twin and rmw is
    asked for SYSTEM_DEFAULT (:func:`hold_to_localhost`); a file of the user's own is given
    the range as it is."""
    ours = _files(PROFILE, SMALL_PROFILE, LOCAL_PROFILE, LOCAL_SMALL_PROFILE)
    for name in PROFILE_VARIABLES:
        if env.get(name) and env[name] not in ours:
            return env[name]
    if env.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp') not in ('rmw_fastrtps_cpp',
                                                                  'rmw_fastrtps_dynamic_cpp'):
        return None
    choice = env.get(SWITCH, '')
    if choice.lower() == 'none':
        return None
    localhost = wants_localhost(env)
    if choice.lower() == 'shm':
        choice = profile_for(None, localhost)
    elif choice.lower() == 'udp':
        choice = profile_for('controller', localhost)
    path = str(resolve(choice or profile_for(node, localhost)))
    for name in PROFILE_VARIABLES[1:]:
        env.pop(name, None)
    env[PROFILE_VARIABLES[0]] = path
    if path in _files(LOCAL_PROFILE, LOCAL_SMALL_PROFILE):
        hold_to_localhost(env)
    return path


_NS = '{http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles}'
_BUFFERS = (('sendBufferSize', 'wmem_max'), ('receiveBufferSize', 'rmem_max'))


def _kernel_limits() -> dict[str, int]:
    limits = {}
    for _, key in _BUFFERS:
        with contextlib.suppress(OSError, ValueError):
            limits[key] = int(Path(f'/proc/sys/net/core/{key}').read_text())
    return limits


def udp_buffer_shortfall(profile: str | None, node: str | None,
                         limits: dict[str, int] | None = None) -> str | None:
    """A warning for a node of images or clouds (or a tool) whose profile carries them over
    UDP only, with socket buffers the kernel caps below what the profile asks
    (``net.core.rmem_max`` / ``wmem_max``, read from /proc unless ``limits`` is given): a
    640 x 480 image or cloud then overflows the receive buffer and is mostly lost (measured:
    285-293 of 300 frames with the kernel's 208 kB). None when there is nothing to warn of
    (a 500 Hz node, shared memory in the profile, a file that cannot be read)."""
    if profile is None or (node is not None and node not in LARGE_DATA_NODES):
        return None
    try:
        import xml.etree.ElementTree as ET

        root = ET.parse(profile).getroot()
    except (OSError, ET.ParseError):
        return None
    descriptors = {t.findtext(f'{_NS}transport_id'): t
                   for t in root.iter(f'{_NS}transport_descriptor')}
    participant = next((p for p in root.iter(f'{_NS}participant')
                        if p.get('is_default_profile') == 'true'), None)
    if participant is None:
        return None
    used = [descriptors.get(e.text) for e in participant.iter(f'{_NS}transport_id')]
    if not used or any(t is None or t.findtext(f'{_NS}type') != 'UDPv4' for t in used):
        return None  # shared memory (or a transport not described here) carries them
    limits = _kernel_limits() if limits is None else limits
    short = []
    for t in used:
        for field, key in _BUFFERS:
            if key not in limits:
                continue
            asked = int(t.findtext(f'{_NS}{field}') or 0)
            if asked == 0:
                short.append(f'{field} not set: the kernel default')
            elif asked > limits[key]:
                short.append(f'{field} {asked} > net.core.{key} {limits[key]}')
    if not short:
        return None
    return (f'the Fast DDS profile {profile} carries depth images and clouds over UDP only, '
            f'and the socket buffers are too small for them ({"; ".join(sorted(set(short)))})'
            ': most 640 x 480 frames will be lost. Raise the limits (sysctl -w '
            "net.core.rmem_max=4194304 net.core.wmem_max=4194304) or use the package's "
            'shared-memory profile (unset DIA10_FASTDDS_PROFILE)')


# mallopt(3) parameters (glibc malloc.h)
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
MMAP_THRESHOLD = 32 << 20  # glibc's largest (DEFAULT_MMAP_THRESHOLD_MAX, 64-bit)
TRIM_THRESHOLD = 64 << 20


def keep_large_buffers() -> bool:
    """Let glibc reuse freed multi-megabyte buffers instead of unmapping them.

    Raises the mmap threshold to 32 MB (allocations below it come from the heap, so a
    freed message buffer is reused by the next one) and the trim threshold to 64 MB (the
    heap keeps up to that much free memory instead of returning it to the kernel). The
    process's resident size then settles at its peak working set, a few buffers of the
    largest message, instead of faulting every page of every message in again. Returns
    False (and changes nothing) where this is not glibc.
    """
    if not sys.platform.startswith('linux'):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library('c') or 'libc.so.6')
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(
        mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD))


def prepare_for_large_data() -> None:
    """What a perception node's ``main()`` does before rclpy.init: no page faults on every
    message buffer (:func:`keep_large_buffers`); its profile is set by nodes/_runner.py."""
    keep_large_buffers()
# Fast DDS 2.x shared-memory files (Jazzy: Fast DDS 2.14): a data segment
# ``fastrtps_<16 hex>`` of each participant (the 64 MB of the profile above) with its lock
# ``..._el``; a port ``fastrtps_port<N>`` with its lock ``..._el`` (one listener) or
# ``..._sl`` (shared) and its mutex ``sem.fastrtps_port<N>_mutex``. A live process holds the
# lock file with flock(2) while it uses the segment or listens on the port; the kernel
# releases the lock when the process dies, however it dies, so a lock nobody holds marks a
# file left by a dead process (docs/transport.md).
SHM_DIR = Path('/dev/shm')
_SHM_LOCK = re.compile(r'^fastrtps_(port\d{1,5}|[0-9a-f]{16})_(el|sl)$')


def _held(lock: Path) -> bool:
    """True when some process holds ``lock`` (flock); False when nobody does."""
    try:
        fd = os.open(lock, os.O_RDONLY)
    except FileNotFoundError:
        return True  # gone already: nothing to clean
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)  # releases the test lock before anything is removed
    return False


def stale_shm_files(shm_dir: Path = SHM_DIR, ports: bool = True) -> list[Path]:
    """The Fast DDS shared-memory files left by processes that died: each lock file that no
    process holds, with the data segment or the port (and its mutex) it guards. ``ports``
    False: data segments only."""
    stale: list[Path] = []
    try:
        names = sorted(os.listdir(shm_dir))
    except OSError:
        return stale
    for name in names:
        match = _SHM_LOCK.match(name)
        if match is None:
            continue
        port = match.group(1).startswith('port')
        if (port and not ports) or _held(shm_dir / name):
            continue
        base = f'fastrtps_{match.group(1)}'
        stale += [shm_dir / name, shm_dir / base]
        if port:
            stale.append(shm_dir / f'sem.{base}_mutex')
    return [p for p in stale if p.exists()]


def remove_stale_shm(shm_dir: Path = SHM_DIR, ports: bool = False) -> list[Path]:
    """Remove what :func:`stale_shm_files` finds; returns what was removed.

    Every node removes the dead data segments before its participant starts (``ports``
    False): a segment's name is never used again, so removing a dead one's name touches
    nothing a live process relies on, and each one left would hold up to 64 MB of /dev/shm.
    A dead process's *ports* are left to Fast DDS while the chain runs: a restarted
    participant takes over its predecessor's port and handles that zombie itself, and the
    live writers follow it there; a port file removed under them would strand them writing
    into a segment nobody reads (measured: a restarted cloud_filter the controller never
    heard again). dia10-bringup removes the dead ports too (``ports`` True) once its own
    nodes have stopped. A file in use is never touched: its lock is held.
    """
    removed = []
    for path in stale_shm_files(shm_dir, ports):
        try:
            path.unlink()
            removed.append(path)
        except OSError:
            pass
    return removed
