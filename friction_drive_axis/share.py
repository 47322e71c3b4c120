"""
Locate the package's share directory and the files in its ``config/``.

An installed package (colcon's ``install/``, or the ``.venv`` with ``AMENT_PREFIX_PATH`` set) is
found through the ament index; a source checkout falls back to its own ``config/``.
"""

from pathlib import Path
from typing import Optional

from ament_index_python.packages import (get_package_prefix, get_package_share_directory,
                                         PackageNotFoundError)

PACKAGE_NAME = 'friction_drive_axis'
LOOPBACK_PROFILE = 'fastdds_loopback.xml'

_SOURCE_ROOT = Path(__file__).resolve().parent.parent


def share_dir() -> Path:
    """
    Return the package's share directory.

    :returns: ``<prefix>/share/friction_drive_axis`` from the ament index, or the root of the
        source checkout this module was imported from.
    :raises FileNotFoundError: when neither exists.
    """
    try:
        return Path(get_package_share_directory(PACKAGE_NAME))
    except (PackageNotFoundError, OSError):
        # OSError (EnvironmentError): AMENT_PREFIX_PATH is not set at all.
        pass
    if (_SOURCE_ROOT / 'package.xml').is_file() and (_SOURCE_ROOT / 'config').is_dir():
        return _SOURCE_ROOT
    raise FileNotFoundError(
        f'{PACKAGE_NAME} is neither in the ament index (AMENT_PREFIX_PATH) nor run from a source '
        'checkout.')


def config_path(name: str) -> Path:
    """
    Return the path of a file shipped in the package's ``config/`` directory.

    :param name: file name inside ``config/``, e.g. ``'fastdds_loopback.xml'``.
    :raises FileNotFoundError: when the file is not there.
    """
    path = share_dir() / 'config' / name
    if not path.is_file():
        raise FileNotFoundError(f'{PACKAGE_NAME} has no config file {name!r} (looked for {path}).')
    return path


def loopback_profile_path() -> Path:
    """Return the shipped Fast DDS profile that keeps DDS on 127.0.0.1."""
    return config_path(LOOPBACK_PROFILE)


def executables_dir() -> Optional[Path]:
    """
    Return where an ament install keeps the package's executables, ``<prefix>/lib/<package>``.

    That is where ``ros2 run`` looks (colcon's ``install/``); None when the package is not in
    the ament index or has no such directory (a venv keeps its scripts in ``bin/``).
    """
    try:
        path = Path(get_package_prefix(PACKAGE_NAME)) / 'lib' / PACKAGE_NAME
    except (PackageNotFoundError, OSError, ValueError):
        return None
    return path if path.is_dir() else None
