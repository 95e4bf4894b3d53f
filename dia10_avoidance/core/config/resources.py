"""Locating data files (URDF, meshes, config, bags) without ROS.

``package://<pkg>/<path>`` is searched, in this order, in:

1. this package (``dia10_avoidance``): the source tree, or its installed share directory;
2. the directories given by the caller (a profile's ``robot.package_dirs``);
3. every entry of ``ROS_PACKAGE_PATH`` (ROS 1 style, ``:``-separated);
4. the ament index: ``<prefix>/share/<pkg>`` for every prefix of ``AMENT_PREFIX_PATH``;
5. the folder of the file that names the URI (a URDF's own folder) and its parents.

Relative ``package_dirs`` are taken from the current folder, then from this package's
root. In the places 2, 3 and 5 a directory ``D`` matches when ``D/<pkg>/<path>`` exists, or when
``D`` itself is named ``<pkg>`` and ``D/<path>`` exists. A URI that nothing matches raises
FileNotFoundError naming every place that was searched. Plain relative paths are taken
relative to the current directory first, then to the given folder, then to the package root.
"""

from __future__ import annotations

from collections.abc import Sequence
import os
from pathlib import Path

PACKAGE = 'dia10_avoidance'
SOURCE_ROOT = Path(__file__).resolve().parents[3]


def share_dir() -> Path:
    """The directory holding config/, urdf/ and bags/ (installed share or source tree)."""
    if (SOURCE_ROOT / 'package.xml').is_file() and (SOURCE_ROOT / 'urdf').is_dir():
        return SOURCE_ROOT
    for prefix in _env_list('AMENT_PREFIX_PATH'):
        candidate = Path(prefix) / 'share' / PACKAGE
        if candidate.is_dir():
            return candidate
    return SOURCE_ROOT


def _env_list(name: str) -> list[str]:
    return [p for p in os.environ.get(name, '').split(os.pathsep) if p]


def package_roots(pkg: str, package_dirs: Sequence[str | Path] = (),
                  near: str | Path | None = None) -> list[tuple[str, Path]]:
    """Candidate roots of package ``pkg``, in search order, each with where it came from."""
    roots: list[tuple[str, Path]] = []
    if pkg == PACKAGE:
        roots.append(('this package', share_dir()))

    def add(origin: str, folder: Path) -> None:
        roots.append((origin, folder / pkg))
        if folder.name == pkg:
            roots.append((origin, folder))

    for d in package_dirs:
        folder = Path(d).expanduser()
        add('robot.package_dirs', folder)
        if not folder.is_absolute():  # relative: to the current folder, then this package
            add('robot.package_dirs', share_dir() / folder)
    for d in _env_list('ROS_PACKAGE_PATH'):
        add('ROS_PACKAGE_PATH', Path(d))
    for prefix in _env_list('AMENT_PREFIX_PATH'):
        roots.append(('ament index', Path(prefix) / 'share' / pkg))
    if near is not None:
        folder = Path(near).expanduser().resolve()
        folder = folder if folder.is_dir() else folder.parent
        for parent in (folder, *folder.parents):
            add('the URDF folder', parent)
    return roots


def resolve(path: str | Path, package_dirs: Sequence[str | Path] = (),
            near: str | Path | None = None) -> Path:
    """Resolve a ``package://`` URI, a ``file://`` URI or a file path to an existing path.

    ``package_dirs`` are extra package directories; ``near`` is the file (or folder) whose
    folder relative paths and URIs are also searched from (see the module docstring).
    Raises FileNotFoundError naming every place that was tried.
    """
    text = str(path)
    if text.startswith('package://'):
        pkg, _, rel = text[len('package://'):].partition('/')
        tried = []
        for origin, root in package_roots(pkg, package_dirs, near):
            candidate = root / rel
            if candidate.exists():
                return candidate
            tried.append(f'{candidate} ({origin})')
        if not os.environ.get('AMENT_PREFIX_PATH'):
            tried.append('the ament index (AMENT_PREFIX_PATH is not set)')
        raise FileNotFoundError(
            f'cannot resolve {text!r}: package {pkg!r} not found; searched: '
            + '; '.join(tried) + '. Add its parent folder to robot.package_dirs or '
            'ROS_PACKAGE_PATH')
    if text.startswith('file://'):
        text = text[len('file://'):]
    tried_paths: list[Path] = []
    candidate = Path(text).expanduser()
    tried_paths.append(candidate)
    if candidate.exists():
        return candidate
    if not candidate.is_absolute():
        if near is not None:
            folder = Path(near).expanduser()
            folder = folder if folder.is_dir() else folder.parent
            tried_paths.append(folder / candidate)
            if tried_paths[-1].exists():
                return tried_paths[-1]
        tried_paths.append(share_dir() / candidate)
        if tried_paths[-1].exists():
            return tried_paths[-1]
    raise FileNotFoundError(f'{text!r} not found (tried: {", ".join(map(str, tried_paths))})')
