"""
Message definitions and type hashes for the bag schemas, as rosbag2 writes them.

Design note: rosbag2 (Jazzy, ``LocalMessageDefinitionSource``) stores in each ``ros2msg`` schema
the type's ``.msg`` text followed, depth first in sorted order, by every dependency not yet
seen, each after a line of 80 ``=`` and a ``MSG: pkg/Type`` line. This module rebuilds exactly
that text from the ``.msg`` files the installed message packages ship in their share directory
(found through the ament index), and reads the RIHS01 type description hash from the ``.json``
file rosidl generates beside each ``.msg``. Where a package is not installed the definition comes
from the ``rosbags`` type store (same text layout) so recording never fails for a standard type.
"""

import functools
import json
import os
import re
import sys

#: The line rosbag2 puts between the definitions of a schema.
SEPARATOR = '=' * 80 + '\n'

_PRIMITIVES = frozenset((
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'))
_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_TYPE_NAME = re.compile(r'^([a-zA-Z0-9_]+)/(?:msg/)?([a-zA-Z0-9_]+)$')


class UnknownTypeError(LookupError):
    """A message type whose definition is found neither installed nor in rosbags."""


def split_type(type_name):
    """Return ``(package, name)`` of ``pkg/msg/Name`` or ``pkg/Name``."""
    match = _TYPE_NAME.match(type_name)
    if match is None:
        raise UnknownTypeError(f'not a ROS message type name: {type_name!r}')
    return match.group(1), match.group(2)


def _share_dirs(package):
    """Yield candidate share directories of ``package``: ament index, then the Python prefix."""
    try:
        # here, not at the top: the ament index is there only with ROS; without it the
        # definitions are looked up under the Python prefix
        from ament_index_python.packages import get_package_share_directory
        yield get_package_share_directory(package)
    except (ImportError, LookupError, ValueError, OSError):
        pass
    yield os.path.join(sys.prefix, 'share', package)


def _share_file(package, name, suffix):
    """Return the path of ``share/<package>/msg/<name><suffix>`` or None."""
    for share in _share_dirs(package):
        path = os.path.join(share, 'msg', name + suffix)
        if os.path.isfile(path):
            return path
    return None


@functools.lru_cache(maxsize=None)
def _msg_text(package, name):
    """Return the installed ``.msg`` text of ``package/name`` or None."""
    path = _share_file(package, name, '.msg')
    if path is None:
        return None
    with open(path, encoding='utf-8') as stream:
        return stream.read()


def _dependencies(text, package):
    """Return the sorted message types ``text`` uses, as rosbag2's regex finds them."""
    found = set()
    for match in _FIELD_TYPE.finditer(text):
        field_type = match.group(1)
        if field_type in _PRIMITIVES:
            continue
        found.add(field_type if '/' in field_type else f'{package}/{field_type}')
    return sorted(found)


@functools.lru_cache(maxsize=1)
def typestore():
    """Return the rosbags Jazzy type store."""
    # here, not at the top: rosbags takes most of a second to import, and the recorder and
    # replay nodes import this module at start-up but need rosbags only for a type whose
    # definition is not installed
    from rosbags.typesys import get_typestore, Stores
    return get_typestore(Stores.ROS2_JAZZY)


def _rosbags_definition(type_name):
    """Return the rosbags type store's ``ros2msg`` text for ``type_name`` or None."""
    try:
        store = typestore()
        package, name = split_type(type_name)
        text, _ = store.generate_msgdef(f'{package}/msg/{name}', ros_version=2)
    except Exception:  # noqa: B902 - any failure means "not known there"
        return None
    return text


@functools.lru_cache(maxsize=None)
def message_definition(type_name):
    """Return the full ``ros2msg`` schema text of ``type_name`` with all its dependencies."""
    package, name = split_type(type_name)
    if _msg_text(package, name) is None:
        text = _rosbags_definition(type_name)
        if text is None:
            raise UnknownTypeError(f'no message definition found for {type_name}')
        return text
    seen = set()

    def append(pkg, typ):
        text = _msg_text(pkg, typ)
        if text is None:
            raise UnknownTypeError(f'no message definition found for {pkg}/{typ}'
                                   f' (needed by {type_name})')
        result = text
        for dep in _dependencies(text, pkg):
            if dep not in seen:
                seen.add(dep)
                dep_pkg, dep_name = split_type(dep)
                result += '\n' + SEPARATOR + f'MSG: {dep}\n' + append(dep_pkg, dep_name)
        return result

    return append(package, name)


@functools.lru_cache(maxsize=None)
def type_hash(type_name):
    """Return the RIHS01 type description hash of ``type_name``, or '' if not known."""
    package, name = split_type(type_name)
    path = _share_file(package, name, '.json')
    if path is not None:
        with open(path, encoding='utf-8') as stream:
            hashes = json.load(stream).get('type_hashes', [])
        full = f'{package}/msg/{name}'
        for entry in hashes:
            if entry.get('type_name') == full:
                return entry.get('hash_string', '')
    try:
        return typestore().hash_rihs01(f'{package}/msg/{name}')
    except Exception:  # noqa: B902 - any failure means "not known"
        return ''


_STAMP_TYPES = ('std_msgs/Header', 'builtin_interfaces/Time')


@functools.lru_cache(maxsize=None)
def stamp_at_start(type_name):
    """Return whether the first field of ``type_name`` is a Header or a Time (a stamp)."""
    try:
        text = message_definition(type_name).split(SEPARATOR, 1)[0]
    except UnknownTypeError:
        return False
    for line in text.splitlines():
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        field_type, _, rest = line.partition(' ')
        if '=' in rest:
            continue
        return field_type in _STAMP_TYPES or field_type in ('Header', 'Time')
    return False
