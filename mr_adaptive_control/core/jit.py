"""
The core's compiled kernels: ``numba.njit(cache=True)``, with a cache that cannot go stale.

numba keys a cached function on its own source file only, yet the machine code it caches holds
every kernel the function calls: after an edit of ``identifier.py`` alone, the cached closed
loop of ``compiled.py`` (or the plant's step, which calls the damper models) would still run the
old code. So the first import of this module compares a hash of the core's sources with the one
stored beside numba's cache files and, when they differ, deletes the core's cache files: every
kernel is then compiled afresh (once) from the current sources.
"""

import glob
import hashlib
import os

import numba
from numba.core.caching import FunctionCache

_CORE = os.path.dirname(os.path.abspath(__file__))


def kernel(function=None, **options):
    """Compile ``function`` with numba (nopython, cached; ``options`` as numba.njit's)."""
    compile_ = numba.njit(cache=True, **options)
    return compile_ if function is None else compile_(function)


def sources_hash(directory=_CORE):
    """Return a hash of the Python source files in ``directory`` (names and contents)."""
    digest = hashlib.sha256()
    for path in sorted(glob.glob(os.path.join(directory, '*.py'))):
        digest.update(os.path.basename(path).encode())
        with open(path, 'rb') as source:
            digest.update(source.read())
    return digest.hexdigest()


def drop_stale_cache(cache_dir, source_dir=_CORE):
    """
    Delete numba's cache files in ``cache_dir`` unless made from the current sources.

    A stamp file in ``cache_dir`` holds the :func:`sources_hash` of ``source_dir`` the files
    were made from; it is rewritten after a deletion.
    """
    stamp = os.path.join(cache_dir, 'mr_adaptive_control_core.sources')
    current = sources_hash(source_dir)
    try:
        with open(stamp) as handle:
            if handle.read() == current:
                return
    except OSError:
        pass
    for path in glob.glob(os.path.join(cache_dir, '*.nb[ic]')):
        try:
            os.remove(path)
        except OSError:
            pass                            # another process removed it first
    os.makedirs(cache_dir, exist_ok=True)
    with open(stamp, 'w') as handle:
        handle.write(current)


# numba's own choice of directory for the cache of this package's functions (in-tree,
# user-wide or NUMBA_CACHE_DIR), the same for every module of the core
drop_stale_cache(FunctionCache(sources_hash)._cache_path)


def state_value(index, kind, doc):
    """Return a read-only property: ``kind`` (float or int) of ``self._state[index]``."""
    return property(lambda self: kind(self._state[index]), doc=doc)


def state_slice(start, stop, doc):
    """Return a read-only property: a copy of ``self._state[start:stop]``."""
    return property(lambda self: self._state[start:stop].copy(), doc=doc)


def carry_state(new, old):
    """
    Give ``new`` the run-time state of ``old``, an object of the same class; return ``new``.

    Every core object keeps what it has learned and remembers in ``_state`` (its parameters in
    ``_params``), so an object rebuilt with other parameters continues where the old one was,
    e.g. an identifier whose gate changed keeps its estimate. A wrapped ``command`` object
    (the clipped-optimal controller's LQG law) is carried too.
    """
    if type(new) is type(old) and not hasattr(new, '_state'):
        return new                      # a stateless object (a constant voltage)
    if type(new) is not type(old) or new._state.shape != old._state.shape:
        raise ValueError(f'cannot carry the state of a {type(old).__name__} of state size '
                         f'{old._state.shape} to a {type(new).__name__} of {new._state.shape}')
    new._state[:] = old._state
    if getattr(new, 'command', None) is not None:
        carry_state(new.command, old.command)
    return new
