"""
Message definitions for MCAP schemas, built as rosbag2_storage_mcap builds them.

A ``ros2msg`` schema is the type's ``.msg`` file followed by every type it depends on,
recursively, each after a line of 80 ``=`` and a line ``MSG: pkg/Type``. Dependencies are the
non-primitive field types of a definition, in sorted order, each written once (rosbag2's
``MessageDefinitionCache::get_full_text``). The ``.msg`` files are the installed ones under
``<prefix>/share/<pkg>/msg/`` of the prefixes on ``AMENT_PREFIX_PATH`` (this Python's prefix
last), so no ROS import is needed; the RIHS01 type hash comes from the ``.json`` file rosidl
installs beside each ``.msg``. Only :func:`message_class` imports a generated message module.
"""

import importlib
import json
import os
from pathlib import Path
import re
import sys
from typing import Any, Dict, List, Optional, Sequence, Set, Tuple

from friction_drive_axis.errors import AxisError

SEPARATOR = '=' * 80
PRIMITIVE_TYPES = frozenset((
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16', 'int32',
    'uint32', 'int64', 'uint64', 'string'))

# the two regular expressions of rosbag2_storage_mcap/src/message_definition_cache.cpp
_TYPE_NAME = re.compile(r'^([a-zA-Z][a-zA-Z0-9_]*)/((?:msg|srv)/)?([a-zA-Z][a-zA-Z0-9_]*)$')
_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')


class DefinitionNotFoundError(AxisError, LookupError):
    """A message type's ``.msg`` file is not installed under any ament prefix."""


def ament_prefixes(environ: Optional[Dict[str, str]] = None) -> List[Path]:
    """Return the install prefixes to search: ``AMENT_PREFIX_PATH``, then ``sys.prefix``."""
    env = os.environ if environ is None else environ
    prefixes = [Path(p) for p in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    if Path(sys.prefix) not in prefixes:
        prefixes.append(Path(sys.prefix))
    return prefixes


def split_type_name(type_name: str) -> Tuple[str, str, str]:
    """
    Split ``pkg/msg/Type`` (or ``pkg/Type``) into ``(package, 'msg', Type)``.

    :raises DefinitionNotFoundError: for a name of another shape.
    """
    match = _TYPE_NAME.match(type_name)
    if match is None:
        raise DefinitionNotFoundError(f'{type_name!r} is not a ROS message type name '
                                      '(expected pkg/msg/Type)')
    return match.group(1), (match.group(2) or 'msg/').rstrip('/'), match.group(3)


def message_class(type_name: str) -> Any:
    """Import the Python class of ``pkg/msg/Type``."""
    package, kind, name = type_name.split('/')
    return getattr(importlib.import_module(f'{package}.{kind}'), name)


def parse_dependencies(text: str, package: str) -> List[str]:
    """
    Return the sorted non-primitive field types of a ``.msg`` text, as rosbag2 finds them.

    A type without a package (``KeyValue``) is taken from ``package``.
    """
    deps: Set[str] = set()
    for match in _FIELD_TYPE.finditer(text):
        name = match.group(1)
        if name in PRIMITIVE_TYPES:
            continue
        deps.add(name if '/' in name else f'{package}/{name}')
    return sorted(deps)


def first_field_type(text: str, package: str) -> Optional[str]:
    """Return the type of the first field of a ``.msg`` text (``None`` if it has none)."""
    for line in text.splitlines():
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        parts = line.split()
        if len(parts) >= 2 and '=' not in line:
            name = re.sub(r'\[[^\]]*\]$', '', parts[0])
            return name if '/' in name or name in PRIMITIVE_TYPES else f'{package}/{name}'
    return None


class MessageDefinitions:
    """
    Finds, caches and assembles installed message definitions.

    :param prefixes: install prefixes to search (default: :func:`ament_prefixes`).
    """

    def __init__(self, prefixes: Optional[Sequence[Path]] = None) -> None:
        self._prefixes = list(prefixes) if prefixes is not None else ament_prefixes()
        self._texts: Dict[str, str] = {}
        self._full: Dict[str, str] = {}

    def _msg_file(self, type_name: str, suffix: str) -> Optional[Path]:
        package, kind, name = split_type_name(type_name)
        for prefix in self._prefixes:
            path = prefix / 'share' / package / kind / f'{name}{suffix}'
            if path.is_file():
                return path
        return None

    def msg_text(self, type_name: str) -> str:
        """
        Return the ``.msg`` file of one type, as installed.

        :raises DefinitionNotFoundError: when no prefix has it.
        """
        if type_name not in self._texts:
            path = self._msg_file(type_name, '.msg')
            if path is None:
                raise DefinitionNotFoundError(
                    f'no .msg file for {type_name} under share/ of '
                    + ', '.join(str(p) for p in self._prefixes)
                    + ' (is its package installed and on AMENT_PREFIX_PATH?)')
            self._texts[type_name] = path.read_text(encoding='utf-8')
        return self._texts[type_name]

    def full_text(self, type_name: str) -> str:
        """
        Return the ``ros2msg`` schema text of a type: its ``.msg`` plus every dependency.

        :raises DefinitionNotFoundError: when a definition is missing.
        """
        if type_name in self._full:
            return self._full[type_name]
        seen: Set[str] = set()

        def append(name: str, depth: int) -> str:
            if depth <= 0:
                raise DefinitionNotFoundError(f'definition of {type_name} nests too deeply')
            text = self.msg_text(name)
            out = text
            for dep in parse_dependencies(text, split_type_name(name)[0]):
                if dep not in seen:
                    seen.add(dep)
                    out += f'\n{SEPARATOR}\nMSG: {dep}\n' + append(dep, depth - 1)
            return out

        self._full[type_name] = result = append(type_name, 50)
        return result

    def type_hash(self, type_name: str) -> str:
        """Return the RIHS01 type hash from the installed ``.json``, or '' when there is none."""
        path = self._msg_file(type_name, '.json')
        if path is None:
            return ''
        try:
            hashes = json.loads(path.read_text(encoding='utf-8')).get('type_hashes', [])
        except (OSError, ValueError):
            return ''
        wanted = '/'.join(split_type_name(type_name))
        for entry in hashes:
            if entry.get('type_name') == wanted:
                return str(entry.get('hash_string', ''))
        return ''

    def has_header(self, type_name: str) -> bool:
        """Return True when the type's first field is a ``std_msgs/Header``."""
        text = self.msg_text(type_name)
        return first_field_type(text, split_type_name(type_name)[0]) in (
            'std_msgs/Header', 'std_msgs/msg/Header')
