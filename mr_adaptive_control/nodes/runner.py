"""
How a node process runs: executor, start-up checks, spin, and a quiet end.

Design note. :func:`main_for` is what every node's executable calls. Its nodes are managed
(``nodes/managed.py``): constructing one configures and activates it unless its
``lifecycle.autostart`` is false, when it waits for the lifecycle services while this spins. A
process started by :func:`run_nodes` checks its params files first (one line instead of rcl's
multi-line error), uses ``rclpy.experimental.EventsExecutor`` (several times cheaper per
callback; the portable ``SingleThreadedExecutor`` where it cannot be created or
``MRAC_EXECUTOR=single``), freezes the garbage collector's view of the start-up objects
(``gc.freeze``) and, with ``MRAC_RT_PRIORITY=<1..99>`` in the environment, runs under
SCHED_FIFO at that priority, set before ``rclpy.init`` so the middleware's threads inherit it
(refused quietly where the machine does not allow it). It prints one line and exits 2 on an
invalid configuration, and exits 0 on SIGINT/SIGTERM at any moment (``nodes/process.py``).
"""

import contextlib
import gc
import os
import sys

import rclpy
from rclpy.exceptions import ParameterException
import yaml

from mr_adaptive_control.core.validation import ConfigError
from mr_adaptive_control.nodes import process


def make_executor(context=None):
    """Return an EventsExecutor for ``context``, or a SingleThreadedExecutor if unavailable."""
    if os.environ.get('MRAC_EXECUTOR', '').lower() != 'single':
        try:
            from rclpy.experimental import EventsExecutor
            return EventsExecutor(context=context)
        except Exception:  # noqa: B902 - any failure means: use the portable executor
            pass
    from rclpy.executors import SingleThreadedExecutor
    return SingleThreadedExecutor(context=context)


def check_params_files(args):
    """
    Return None, or one line naming the first ``--params-file`` that is missing or not YAML.

    rcl would print its own multi-line error for a malformed file; checking first keeps the
    node's promise of one clear line.
    """
    for flag, path in zip(args, args[1:]):
        if flag != '--params-file':
            continue
        try:
            with open(path) as handle:
                content = yaml.safe_load(handle)
        except OSError as exc:
            return f'params file {path}: {exc.strerror}'
        except yaml.YAMLError as exc:
            return f'params file {path} is not valid YAML: {str(exc).splitlines()[0]}'
        if not isinstance(content, dict):
            return f'params file {path} must map node names to ros__parameters'
    return None


def real_time_priority(env=None):
    """
    Apply SCHED_FIFO at ``MRAC_RT_PRIORITY`` (1..99) to this process; return it or None.

    Threads created afterwards (the middleware's) inherit the policy. Nothing happens when the
    variable is unset, invalid, or the machine refuses (no CAP_SYS_NICE).
    """
    value = (os.environ if env is None else env).get('MRAC_RT_PRIORITY', '')
    try:
        priority = int(value)
    except ValueError:
        return None
    if not 1 <= priority <= 99 or not hasattr(os, 'sched_setscheduler'):
        return None
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError:
        return None
    return priority


def init_rclpy(prog, args):
    """
    Initialise rclpy with ``args``, its signal handlers left to ``nodes/process.py``.

    Returns False, after one line on stderr, when rclpy refuses the arguments (bad
    ``--ros-args``).
    """
    try:
        rclpy.init(args=args, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    except Exception as exc:  # noqa: B902 - bad --ros-args etc.
        print(f'{prog}: invalid arguments: {exc}'.splitlines()[0], file=sys.stderr)
        return False
    return True


def run_main(prog, body, errors, args=None):
    """
    Run ``body(stack)`` as the main of executable ``prog``; return its exit code.

    Signals are handled as ``nodes/process.py`` describes; rclpy is initialised with ``args``
    (default ``sys.argv``; refused ones: exit 2). ``body`` registers on ``stack`` (an
    ``ExitStack``) what must be destroyed, which happens after :func:`process.quiet` and
    before rclpy's shutdown, last registered first. Exit codes: 0 when ``body`` returns or on
    SIGINT/SIGTERM; 2 on an exception of ``errors``, with ``prog: <its first line>`` on
    stderr unless a stop was requested (then it is the stop's doing, not an error).
    """
    args = sys.argv if args is None else args
    previous = process.install()
    stack = contextlib.ExitStack()
    code = 0
    try:
        if not init_rclpy(prog, args):
            return 2
        body(stack)
    except KeyboardInterrupt:                   # process.StopRequested while starting
        code = 0
    except errors as exc:
        if not process.requested():
            print(f'{prog}: {exc}'.splitlines()[0], file=sys.stderr)
            code = 2
    finally:
        process.quiet()
        stack.close()
        if rclpy.ok():
            rclpy.shutdown()
        process.restore(previous)
    return code


def run_nodes(factories, args=None, prog=None):
    """
    Create the nodes of ``factories`` (callables taking no argument) and spin them.

    Returns the process exit code: 0 on SIGINT/SIGTERM (at any moment, start-up included: see
    ``nodes/process.py``) or when a node asks to finish, 2 on an invalid configuration (one
    line on stderr, no traceback).
    """
    prog = prog or os.path.basename(sys.argv[0])
    args = sys.argv if args is None else args
    previous = process.install()
    try:
        return _run_nodes(factories, args, prog)
    except BaseException:
        if process.requested():                 # StopRequested, or what it broke on its way
            return 0
        raise
    finally:
        process.restore(previous)


def _run_nodes(factories, args, prog):
    problem = check_params_files(list(args))
    if problem:
        print(f'{prog}: invalid configuration: {problem}', file=sys.stderr)
        return 2
    real_time_priority()
    nodes = []
    executor = None
    code = 0
    try:
        if not init_rclpy(prog, args):
            return 2
        for factory in factories:
            if process.requested():
                return 0
            nodes.append(factory())
        executor = make_executor()
        for node in nodes:
            executor.add_node(node)
        gc.collect()
        gc.freeze()
        process.quiet()
        while (rclpy.ok() and not process.requested()
               and not any(getattr(n, 'finished_and_exit', False) for n in nodes)):
            executor.spin_once(timeout_sec=0.1)
    except ConfigError as exc:
        if not process.requested():
            print(f'{prog}: invalid configuration: {exc}', file=sys.stderr)
            code = 2
    except (ParameterException, ValueError, TypeError) as exc:
        if not process.requested():
            print(f'{prog}: invalid configuration: {exc}'.splitlines()[0], file=sys.stderr)
            code = 2
    finally:
        process.quiet()
        if executor is not None:
            try:
                executor.shutdown(timeout_sec=1.0)
            except Exception:  # noqa: B902
                pass
        for node in nodes:
            try:
                node.destroy_node()
            except Exception:  # noqa: B902
                pass
        if rclpy.ok():
            rclpy.shutdown()
    return code


def main_for(node_class, args=None):
    """Return the exit code of running one node class as a process (``ros2 run``)."""
    return run_nodes([node_class], args=args)
