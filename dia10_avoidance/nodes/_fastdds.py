"""The Fast DDS profile for large messages (config/fastdds_large_data.xml), set by the package.

Fast DDS reads ``FASTRTPS_DEFAULT_PROFILES_FILE`` when a process creates its first
participant (rclpy.init + the first node), so :func:`large_data_env` must run before that:
the perception nodes call it in ``main()``, dia10-bringup and the test harness for every
process they start, dia10-bench for itself and the nodes it starts.

Left alone: a profile the user chose (``FASTRTPS_DEFAULT_PROFILES_FILE`` or
``FASTDDS_DEFAULT_PROFILES_FILE`` already set), another RMW (``RMW_IMPLEMENTATION`` not
Fast DDS), and ``DIA10_FASTDDS_PROFILE=none`` (the middleware's defaults).
``DIA10_FASTDDS_PROFILE=<path>`` selects another file.
"""

from __future__ import annotations

from collections.abc import MutableMapping

from ..core.resources import resolve

PROFILE = 'package://dia10_avoidance/config/fastdds_large_data.xml'
PROFILE_VARIABLES = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')
SWITCH = 'DIA10_FASTDDS_PROFILE'


def large_data_env(env: MutableMapping[str, str]) -> str | None:
    """Point ``env`` (e.g. ``os.environ``) at the package's profile when nothing else is
    chosen; returns the profile file in effect for Fast DDS, or None."""
    for name in PROFILE_VARIABLES:
        if env.get(name):
            return env[name]
    if env.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp') not in ('rmw_fastrtps_cpp',
                                                                  'rmw_fastrtps_dynamic_cpp'):
        return None
    choice = env.get(SWITCH, '')
    if choice.lower() == 'none':
        return None
    path = str(resolve(choice or PROFILE))
    env[PROFILE_VARIABLES[0]] = path
    return path
