"""Message definitions as rosbag2 stores them in an MCAP schema (encoding ``ros2msg``).

A type's ``.msg`` text followed by each of its (transitive) dependencies once, found on
the share path (``AMENT_PREFIX_PATH``, then this interpreter's prefix): what rosbag2's
LocalMessageDefinitionSource writes, so that a bag opens in ``ros2 bag``, Foxglove and
``rosbags`` without rosbag2 here.
"""

from __future__ import annotations

import functools
import os
import re
import sys
from pathlib import Path

from .errors import MessageDefinitionNotFound

DEFINITION_SEPARATOR = '=' * 80

_PRIMITIVE_TYPES = frozenset(
    {
        'bool',
        'byte',
        'char',
        'float32',
        'float64',
        'int8',
        'uint8',
        'int16',
        'uint16',
        'int32',
        'uint32',
        'int64',
        'uint64',
        'string',
        'wstring',
    }
)
_NAME_RE = re.compile(r'^[A-Za-z][A-Za-z0-9_]*$')


def share_dirs() -> list[Path]:
    """Share directories to search: AMENT_PREFIX_PATH entries, then this interpreter's prefix."""
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    prefixes += [sys.prefix, sys.base_prefix]
    out: list[Path] = []
    for prefix in prefixes:
        share = Path(prefix) / 'share'
        if share not in out:
            out.append(share)
    return out


def split_type(type_name: str) -> tuple[str, str]:
    """``'pkg/msg/Type'`` or ``'pkg/Type'`` -> ``('pkg', 'Type')``."""
    parts = type_name.strip().split('/')
    if len(parts) == 3 and parts[1] == 'msg':
        pkg, name = parts[0], parts[2]
    elif len(parts) == 2:
        pkg, name = parts
    else:
        raise ValueError(
            f'message type {type_name!r} is not of the form "pkg/msg/Type" or "pkg/Type"'
        )
    if not (_NAME_RE.match(pkg) and _NAME_RE.match(name)):
        raise ValueError(f'message type {type_name!r} has an invalid package or type name')
    return pkg, name


@functools.cache
def _msg_text(pkg: str, name: str) -> str:
    searched = []
    for share in share_dirs():
        candidate = share / pkg / 'msg' / f'{name}.msg'
        searched.append(str(candidate))
        if candidate.is_file():
            return candidate.read_text(encoding='utf-8')
    raise MessageDefinitionNotFound(
        f'no .msg file for {pkg}/msg/{name}; looked in: ' + ', '.join(searched)
    )


def _base_field_type(token: str) -> str:
    """Strip array (``[]``, ``[3]``, ``[<=5]``) and string bounds (``<=10``) from a field type."""
    base = token.split('[', 1)[0]
    return base.split('<=', 1)[0]


def definition_dependencies(text: str, package: str) -> list[str]:
    """Non-primitive field types of a .msg text, as sorted unique ``pkg/Type`` names.

    Unqualified names resolve in ``package``, except ``Header`` which means
    ``std_msgs/Header``. Constants (``TYPE NAME=VALUE``) of primitive type and
    default values are ignored since only the first token of a line is a type.
    """
    deps: set[str] = set()
    for raw_line in text.splitlines():
        line = raw_line.strip()
        if not line or line.startswith('#'):
            continue
        token = line.split(None, 1)[0]
        base = _base_field_type(token)
        if base in _PRIMITIVE_TYPES:
            continue
        if '/' in base:
            dep_pkg, dep_name = split_type(base)
        elif base == 'Header':
            dep_pkg, dep_name = 'std_msgs', 'Header'
        else:
            dep_pkg, dep_name = package, base
        deps.add(f'{dep_pkg}/{dep_name}')
    return sorted(deps)


@functools.cache
def message_definition(type_name: str) -> str:
    """Full ``ros2msg`` text of ``type_name`` as rosbag2 stores it in an MCAP schema.

    The type's own ``.msg`` text comes first, then every (transitive) dependency
    exactly once, depth first in sorted order like rosbag2's
    LocalMessageDefinitionSource, each preceded by a newline, 80 ``=``, a newline and
    ``MSG: pkg/Type`` with its newline.

    Parameters
    ----------
    type_name : str
        ``'pkg/msg/Type'`` or ``'pkg/Type'``.

    Returns
    -------
    str
        The schema text.

    Raises
    ------
    ValueError
        The type name is malformed.
    MessageDefinitionNotFound
        A ``.msg`` file (of the type or a dependency) is missing.
    """
    pkg, name = split_type(type_name)
    seen = {f'{pkg}/{name}'}

    def expand(dep_pkg: str, dep_name: str, depth: int) -> str:
        if depth <= 0:
            raise ValueError(f'message definition of {type_name} nests too deeply')
        text = _msg_text(dep_pkg, dep_name)
        for dep in definition_dependencies(text, dep_pkg):
            if dep in seen:
                continue
            seen.add(dep)
            sub_pkg, sub_name = dep.split('/')
            text += f'\n{DEFINITION_SEPARATOR}\nMSG: {dep}\n'
            text += expand(sub_pkg, sub_name, depth - 1)
        return text

    return expand(pkg, name, 50)
