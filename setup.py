"""ament_python set-up for dia10_avoidance.

Console scripts are discovered from the source tree so that an executable exists exactly
when its module does: every ``dia10_avoidance/nodes/<name>.py`` with a ``main()`` becomes the
node executable ``<name>`` and every ``dia10_avoidance/tools/<name>.py`` with a ``main()``
becomes ``dia10-<name>`` (underscores turned into dashes). Modules whose name starts with an
underscore are helpers, not executables.
"""

from pathlib import Path
import re

from setuptools import find_packages, setup

PACKAGE = 'dia10_avoidance'
HERE = Path(__file__).resolve().parent
_MAIN = re.compile(r'^def main\(', re.MULTILINE)


def _scripts(folder: str, prefix: str) -> list[str]:
    scripts = []
    for path in sorted((HERE / PACKAGE / folder).glob('*.py')):
        if path.name.startswith('_') or not _MAIN.search(path.read_text(encoding='utf-8')):
            continue
        name = prefix + (path.stem.replace('_', '-') if prefix else path.stem)
        scripts.append(f'{name} = {PACKAGE}.{folder}.{path.stem}:main')
    return scripts


def _data_files() -> list[tuple[str, list[str]]]:
    files = [
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
    ]
    for folder in ('config', 'urdf', 'bags', 'scenarios'):
        for path in sorted((HERE / folder).rglob('*')):
            if path.is_file():
                rel = path.relative_to(HERE)
                files.append((f'share/{PACKAGE}/{rel.parent}', [str(rel)]))
    return files


setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=_data_files(),
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='dia10_avoidance developers',
    maintainer_email='dia10-avoidance@example.com',
    description='Reactive obstacle avoidance for a redundant arm beside people (ROS 2 Jazzy).',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': _scripts('nodes', '') + _scripts('tools', 'dia10-'),
    },
)
