"""
The ground motions of a study: shipped, synthetic or the user's files, loaded once.

A study file's ``records`` list holds entries of three kinds: a name of the shipped or
synthetic records (``el-centro``, ``kanai-tajimi``), a path (a PEER NGA ``.AT2`` or a
two-column CSV file, a directory of them, or a glob), or a mapping with ``source`` (one of the
former) and optionally ``name`` (for an entry that gives one record), ``time_scale`` and, for
``kanai-tajimi``, ``count`` (records with seeds ``seed`` .. ``seed + count - 1``) and the
arguments of :func:`core.ground_motion.kanai_tajimi`. Relative paths are taken from the study
file's folder. The records are read where the study is started; the runs get the motion
itself, so workers need no shared file system.
"""

from dataclasses import dataclass
import glob
import hashlib
import inspect
import os

import numpy as np

from mr_adaptive_control.core import ground_motion as gm
from mr_adaptive_control.core.validation import ConfigError

#: File endings of record files found in a directory or by a glob.
RECORD_FILES = ('.at2', '.csv', '.txt')
#: Entry keys besides the generator's arguments.
ENTRY_KEYS = ('source', 'name', 'time_scale', 'count')
_KANAI_TAJIMI_ARGS = tuple(inspect.signature(gm.kanai_tajimi).parameters)
_NAMES = {'el-centro': 'El Centro', 'kanai-tajimi': 'Kanai-Tajimi'}


@dataclass(frozen=True)
class Record:
    """One ground motion of a study: its name, where it came from, its time scale, its data."""

    name: str
    source: str
    time_scale: float
    motion: gm.GroundMotion

    @property
    def digest(self):
        """Return a hash of the samples (time and acceleration), for the run keys."""
        data = np.ascontiguousarray(np.column_stack([self.motion.time,
                                                     self.motion.acceleration]))
        return hashlib.sha256(data.tobytes()).hexdigest()[:16]


def load_records(entries, time_scale, base_dir):
    """
    Return the Records of a study file's ``records`` entries, in order.

    ``time_scale`` is the study's default, ``base_dir`` the folder relative paths start from.
    Two records with one name, an empty directory or glob, and an unreadable or malformed
    file raise one ConfigError naming the entry.
    """
    if not isinstance(entries, list) or not entries:
        raise ConfigError('records: must be a non-empty list')
    records = []
    for index, entry in enumerate(entries):
        where = f'records[{index}]'
        records.extend(_entry_records(entry, time_scale, base_dir, where))
    seen = set()
    for record in records:
        if record.name in seen:
            raise ConfigError(f'records: two records are named {record.name!r} (give one a '
                              'name:)')
        seen.add(record.name)
    return records


def _entry_records(entry, time_scale, base_dir, where):
    if isinstance(entry, str):
        entry = {'source': entry}
    if not isinstance(entry, dict) or 'source' not in entry:
        raise ConfigError(f'{where}: must be a record name, a path or a mapping with source:')
    source = entry['source']
    if not isinstance(source, str) or not source:
        raise ConfigError(f'{where}.source: must be a non-empty string')
    scale = entry.get('time_scale', time_scale)
    if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not scale > 0.0:
        raise ConfigError(f'{where}.time_scale: must be a number > 0, got {scale!r}')
    allowed = ENTRY_KEYS + (_KANAI_TAJIMI_ARGS if source == 'kanai-tajimi' else ())
    unknown = sorted(set(entry) - set(allowed))
    if unknown:
        raise ConfigError(f'{where}.{unknown[0]}: unknown key (use {", ".join(allowed)})')
    if source == 'kanai-tajimi':
        motions = _kanai_tajimi(entry, where)
    elif source == 'el-centro':
        motions = [('El Centro', source, gm.el_centro())]
    else:
        motions = [(m.name, path, m) for path, m in _files(source, base_dir, where)]
    if 'name' in entry:
        if len(motions) != 1:
            raise ConfigError(f'{where}.name: only for an entry of one record, this one has '
                              f'{len(motions)}')
        motions = [(str(entry['name']),) + motions[0][1:]]
    return [Record(name, src, float(scale), motion) for name, src, motion in motions]


def _kanai_tajimi(entry, where):
    count = entry.get('count', 1)
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        raise ConfigError(f'{where}.count: must be an integer >= 1, got {count!r}')
    kwargs = {k: v for k, v in entry.items() if k in _KANAI_TAJIMI_ARGS}
    first = kwargs.pop('seed', 0)
    if isinstance(first, bool) or not isinstance(first, int) or first < 0:
        raise ConfigError(f'{where}.seed: must be an integer >= 0, got {first!r}')
    motions = []
    for seed in range(first, first + count):
        try:
            motion = gm.kanai_tajimi(seed=seed, **kwargs)
        except (ConfigError, TypeError, ValueError) as exc:
            raise ConfigError(f'{where}: {exc}') from None
        name = _NAMES['kanai-tajimi'] if count == 1 else f'Kanai-Tajimi seed {seed}'
        motions.append((name, 'kanai-tajimi', motion))
    return motions


def _files(source, base_dir, where):
    """Yield (path, GroundMotion) of a file, a directory's record files or a glob's."""
    path = source if os.path.isabs(source) else os.path.join(base_dir, source)
    if os.path.isdir(path):
        paths = sorted(os.path.join(path, name) for name in os.listdir(path)
                       if name.lower().endswith(RECORD_FILES))
        empty = f'{where}: no {"/".join(RECORD_FILES)} file in the directory {source}'
    elif glob.has_magic(path):
        paths = sorted(p for p in glob.glob(path) if os.path.isfile(p))
        empty = f'{where}: the pattern {source} matches no file'
    elif os.path.isfile(path):
        paths, empty = [path], ''
    else:
        raise ConfigError(f'{where}: no such record file, directory or name: {source} (the '
                          f'names are el-centro and kanai-tajimi)')
    if not paths:
        raise ConfigError(empty)
    for file in paths:
        try:
            motion = gm.read_at2(file) if file.lower().endswith('.at2') else gm.read_csv(file)
        except ConfigError as exc:
            raise ConfigError(f'{where}: {exc}') from None
        except OSError as exc:
            raise ConfigError(f'{where}: {file}: {exc.strerror or exc}') from None
        yield file, motion
