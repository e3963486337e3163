"""
How the package's executables (the console scripts of ``setup.py``) start and stop.

Design note. SIGINT or SIGTERM ends an executable within a second at any moment from its
start, with exit code 0 (``mrac``: 130) and no traceback. The entry points are the functions at
the end of this module, which imports only the standard library, so the handlers are in place
before the first heavy import: numpy, numba and rclpy take one to several seconds to import on
a loaded machine, and node construction (where numba loads, or with a cold cache compiles, the
core's kernels) several more. While the executable starts, a signal raises
:class:`StopRequested` in the main thread wherever it is, and what was being built is dropped:
none of it needs keeping. The raise happens once. Then, and as soon as the executable calls
:func:`quiet` (before it spins, or before it opens something that must be finalised, such as a
recorder's bag), a signal only sets the flag that :func:`requested` reads: the spin loop sees
it at its next turn, never inside a callback, and shutdown is never cut short.
"""

import importlib
import os
import signal
import sys
import threading
import time

_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class StopRequested(KeyboardInterrupt):
    """SIGINT or SIGTERM while starting (a KeyboardInterrupt: what handles Ctrl-C handles it)."""


class _State:
    requested = False
    raising = False
    repeat = False
    on_stop = None


def _handler(signum, frame):
    _State.requested = True
    if _State.on_stop is not None:
        _State.on_stop()
    if _State.raising:
        _State.raising = _State.repeat
        raise StopRequested(signal.Signals(signum).name)


def _unraisable(unraisable):
    """
    Raise again a stop that a C callback swallowed; report anything else as Python does.

    A signal that lands while numba loads its cache runs the handler inside llvmlite's ctypes
    callback, where the raised StopRequested cannot propagate: Python reports it as an
    "exception ignored" traceback and goes on. The signal is then sent once more, a moment
    later, so the stop is raised at the next chance outside the callback.
    """
    if not isinstance(unraisable.exc_value, StopRequested):
        sys.__unraisablehook__(unraisable)
        return
    _State.raising = True
    signum = signal.Signals[str(unraisable.exc_value)]

    def again():
        time.sleep(0.001)           # once the callback, and this hook, have returned
        os.kill(os.getpid(), signum)
    threading.Thread(target=again, daemon=True).start()


def install(repeat=False):
    """
    Handle SIGINT and SIGTERM here from now on; return the handlers replaced, or None.

    Until :func:`quiet`, the first signal raises :class:`StopRequested` (with ``repeat``, every
    signal does: a command-line tool stays interruptible). None means the handlers were already
    installed (by the entry point): nothing is reset, a request already made stands. Outside the
    main thread nothing is installed (Python delivers signals to the main thread only).
    """
    if threading.current_thread() is not threading.main_thread():
        return None
    if signal.getsignal(signal.SIGINT) is _handler:
        return None
    _State.requested = False
    _State.raising = True
    _State.repeat = repeat
    _State.on_stop = None
    sys.unraisablehook = _unraisable
    return {sig: signal.signal(sig, _handler) for sig in _SIGNALS}


def restore(previous):
    """Put back the handlers :func:`install` returned (nothing for None)."""
    if not previous:
        return
    _State.raising = False
    _State.on_stop = None
    sys.unraisablehook = sys.__unraisablehook__
    for sig, handler in previous.items():
        signal.signal(sig, handler)


def quiet(on_stop=None):
    """From now on a signal only sets :func:`requested` and calls ``on_stop`` (if given)."""
    _State.raising = False
    _State.on_stop = on_stop
    if on_stop is not None and _State.requested:
        on_stop()


def requested():
    """Return True once SIGINT or SIGTERM has come since :func:`install`."""
    return _State.requested


def _entry(module, stop_code=0, repeat=False):
    """Return the console-script function running ``mr_adaptive_control.<module>.main``."""
    def main():
        install(repeat=repeat)
        try:
            run = importlib.import_module(f'mr_adaptive_control.{module}').main
            return stop_code if requested() else run()
        except SystemExit as exc:
            return exc.code
        except BaseException:
            # StopRequested, or what it became inside an import (a C extension's module
            # initialisation turns it into ImportError)
            if requested():
                return stop_code
            raise
        finally:
            quiet()
    main.__doc__ = f'Entry point of mr_adaptive_control.{module} (signals handled first).'
    return main


mrac = _entry('cli', stop_code=130, repeat=True)
plant = _entry('nodes.plant')
damper_identifier = _entry('nodes.damper_identifier')
inverse_controller = _entry('nodes.inverse_controller')
reference_controller = _entry('nodes.reference_controller')
lqg_controller = _entry('nodes.lqg_controller')
constant_voltage = _entry('nodes.constant_voltage')
graph = _entry('nodes.graph')
recorder = _entry('nodes.recorder')
replay = _entry('nodes.replay')
