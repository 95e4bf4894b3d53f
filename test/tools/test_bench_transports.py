"""dia10-bench perception's transports: each node run gets the Fast DDS profile it names
(tools/_perception_nodes.py), and the environment is restored after."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from dia10_avoidance.tools._perception_nodes import TRANSPORTS, _fastdds_environment


def _profile(transport: str, tmp_path: Path) -> tuple[str, str, str]:
    with _fastdds_environment(None, tmp_path, transport):
        path = os.environ.get('FASTRTPS_DEFAULT_PROFILES_FILE', '')
        return Path(path).read_text(), os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', ''), \
            os.environ.get('DIA10_FASTDDS_LOCALHOST', '')


@pytest.mark.parametrize('transport', TRANSPORTS)
def test_each_transport_gets_its_profile_and_the_environment_comes_back(transport, tmp_path,
                                                                        monkeypatch):
    for name in ('FASTRTPS_DEFAULT_PROFILES_FILE', 'DIA10_FASTDDS_PROFILE',
                 'DIA10_FASTDDS_LOCALHOST', 'ROS_AUTOMATIC_DISCOVERY_RANGE'):
        monkeypatch.delenv(name, raising=False)
    before = dict(os.environ)
    text, discovery, switch = _profile(transport, tmp_path)
    assert dict(os.environ) == before
    shm = '<type>SHM</type>' in text
    buffers = text.count('BufferSize>4194304<')
    if transport == 'package':
        assert shm and discovery == 'SYSTEM_DEFAULT' and '127.0.0.1' in text
    elif transport == 'udp':  # the kernel's own socket buffers
        assert not shm and buffers == 0 and 'BufferSize' not in text
        assert discovery == 'SYSTEM_DEFAULT' and '127.0.0.1' in text
    elif transport == 'udp-4mb':
        assert not shm and buffers == 2 and discovery == 'SYSTEM_DEFAULT'
    else:  # rmw-localhost: the package's profile without the twin, LOCALHOST left to rmw
        assert transport == 'rmw-localhost'
        assert shm and '127.0.0.1' not in text and discovery == 'LOCALHOST' and switch == 'rmw'
