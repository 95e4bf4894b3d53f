"""The package is a proper ament_python package: metadata, layout and a real colcon build."""

from __future__ import annotations

import os
from pathlib import Path
import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = 'dia10_avoidance'


def _executables() -> list[str]:
    names = []
    main = re.compile(r'^def main\(', re.MULTILINE)
    for folder, prefix in (('nodes', ''), ('tools', 'dia10-')):
        for path in sorted((ROOT / PKG / folder).glob('*.py')):
            if path.name.startswith('_') or not main.search(path.read_text()):
                continue
            names.append(prefix + (path.stem.replace('_', '-') if prefix else path.stem))
    return names


def test_package_xml_is_format_3_and_declares_what_the_code_imports():
    root = ET.parse(ROOT / 'package.xml').getroot()
    assert root.get('format') == '3'
    assert root.findtext('name') == PKG
    assert root.find('export/build_type').text == 'ament_python'
    deps = {e.text for e in root if e.tag.endswith('depend')}
    imported = set()
    for path in (ROOT / PKG).rglob('*.py'):
        for match in re.finditer(r'^\s*(?:from|import) (\w+)', path.read_text(), re.MULTILINE):
            imported.add(match.group(1))
    ros_msgs = {m for m in imported if m.endswith(('_msgs', '_srvs', '_interfaces'))}
    assert ros_msgs <= deps, ros_msgs - deps
    for module, key in (('rclpy', 'rclpy'), ('numpy', 'python3-numpy'), ('scipy', 'python3-scipy'),
                        ('pinocchio', 'pinocchio'), ('yaml', 'python3-yaml'),
                        ('cv2', 'python3-opencv'), ('matplotlib', 'python3-matplotlib')):
        if module in imported:
            assert key in deps, key


def test_core_never_imports_ros_or_reads_a_clock():
    pattern = re.compile(r'^\s*(?:from|import) (rclpy|std_msgs|sensor_msgs|geometry_msgs)|'
                         r'time\.(time|monotonic|perf_counter|sleep)\(', re.MULTILINE)
    for path in (ROOT / PKG / 'core').rglob('*.py'):
        assert not pattern.search(path.read_text()), path


def test_layout_of_the_design():
    for rel in ('package.xml', 'setup.py', 'setup.cfg', f'resource/{PKG}', f'{PKG}/core',
                f'{PKG}/nodes', f'{PKG}/sim', f'{PKG}/tools', 'config', 'urdf/dia10.urdf',
                'test', 'bags', 'docs', 'README.md'):
        assert (ROOT / rel).exists(), rel
    cfg = (ROOT / 'setup.cfg').read_text()
    assert f'script_dir=$base/lib/{PKG}' in cfg
    assert f'install_scripts=$base/lib/{PKG}' in cfg


@pytest.mark.slow
def test_colcon_build_installs_every_executable_where_ros2_run_looks(tmp_path):
    colcon = shutil.which('colcon', path=str(Path(sys.executable).parent))
    if colcon is None:
        pytest.fail('colcon is not installed (colcon-common-extensions is a test requirement)')
    ws = tmp_path / 'ws'
    src = ws / 'src' / PKG
    src.parent.mkdir(parents=True)
    ignore = shutil.ignore_patterns('.venv', '.git', 'build', 'install', 'log', '__pycache__',
                                    '*.egg-info', '.pytest_cache', '.ruff_cache', 'out')
    shutil.copytree(ROOT, src, ignore=ignore)
    env = dict(os.environ)
    env['PATH'] = f'{Path(sys.executable).parent}{os.pathsep}{env.get("PATH", "")}'
    result = subprocess.run(
        [colcon, 'build', '--packages-select', PKG, '--event-handlers', 'console_direct+'],
        cwd=ws, env=env, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-4000:]
    install = ws / 'install' / PKG
    lib = install / 'lib' / PKG
    for exe in _executables():
        assert (lib / exe).is_file(), f'{exe} missing from {lib}'
        assert os.access(lib / exe, os.X_OK)
    share = install / 'share'
    assert (share / 'ament_index' / 'resource_index' / 'packages' / PKG).is_file()
    assert (share / PKG / 'package.xml').is_file()
    assert (share / PKG / 'urdf' / 'dia10.urdf').is_file()
    for profile in (ROOT / 'config').glob('*.yaml'):
        assert (share / PKG / 'config' / profile.name).is_file()
    for bag in (ROOT / 'bags').rglob('*'):
        if bag.is_file():
            assert (share / PKG / bag.relative_to(ROOT)).is_file()


def test_every_executable_prints_help():
    for exe in _executables():
        module = exe.removeprefix('dia10-').replace('-', '_')
        folder = 'tools' if exe.startswith('dia10-') else 'nodes'
        result = subprocess.run([sys.executable, '-m', f'{PKG}.{folder}.{module}', '--help'],
                                capture_output=True, text=True, timeout=120, cwd=ROOT)
        assert result.returncode == 0, (exe, result.stderr[-2000:])
        assert result.stdout.strip(), exe
