"""Child processes of the benchmarks: their environment, the colcon install, ending them."""

import os
import signal
import subprocess
import sys
import time

from ament_index_python.packages import get_package_prefix

PACKAGE = 'mr_adaptive_control'
#: The directory holding the package (the repository root when run from the source tree).
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def child_env(priority=None):
    """Return the environment for child processes: this one, with the package importable."""
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(p for p in (ROOT, env.get('PYTHONPATH')) if p)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env['PYTHONUNBUFFERED'] = '1'
    if priority:
        env['MRAC_RT_PRIORITY'] = str(priority)
    else:
        env.pop('MRAC_RT_PRIORITY', None)
    return env


def install_prefix():
    """
    Return the install prefix with the package's executables, else None.

    The one the ament index names (``source install/setup.bash``, or the Makefile's
    environment), else ``install/mr_adaptive_control`` of the source tree (``make build``).
    """
    candidates = [os.path.join(ROOT, 'install', PACKAGE)]
    try:
        candidates.insert(0, get_package_prefix(PACKAGE))
    except (LookupError, ValueError):
        pass
    for prefix in candidates:
        if os.access(os.path.join(prefix, 'lib', PACKAGE, 'inverse_controller'), os.X_OK):
            return prefix
    return None


def installed_env(prefix, priority=None):
    """Return the environment ``source install/setup.bash`` would give the executables."""
    env = child_env(priority)
    env['AMENT_PREFIX_PATH'] = os.pathsep.join(
        p for p in (prefix, sys.prefix, env.get('AMENT_PREFIX_PATH')) if p)
    site = os.path.join(prefix, 'lib', f'python{sys.version_info[0]}.{sys.version_info[1]}',
                        'site-packages')
    env['PYTHONPATH'] = os.pathsep.join(p for p in (site, os.environ.get('PYTHONPATH')) if p)
    return env


def stop(procs, grace=3.0):
    """End child processes by PID: SIGINT, then SIGKILL after ``grace`` seconds."""
    for proc in procs:
        if proc.poll() is None:
            try:
                os.kill(proc.pid, signal.SIGINT)
            except ProcessLookupError:
                pass
    end = time.monotonic() + grace
    for proc in procs:
        try:
            proc.wait(max(0.1, end - time.monotonic()))
        except subprocess.TimeoutExpired:
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait(2.0)
