"""
Shared test set-up: import the source tree, isolate ROS traffic, locate the colcon install.

Tests import ``mr_adaptive_control`` from the repository (no build needed for that). Tests
that start installed executables use ``install_prefix`` (skips until ``make build`` has run)
and pass ``ros_env`` as the subprocess environment.
"""

import os
import sys

import pytest

REPO_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PACKAGE = 'mr_adaptive_control'
INSTALL_PREFIX = os.path.join(REPO_ROOT, 'install', PACKAGE)
SITE_PACKAGES = os.path.join(
    INSTALL_PREFIX, 'lib', f'python{sys.version_info.major}.{sys.version_info.minor}',
    'site-packages')

if sys.path[:1] != [REPO_ROOT]:
    sys.path.insert(0, REPO_ROOT)


def _domain_id_for_this_run():
    """
    Return a ROS domain id for this pytest run, in 1..101.

    Fast DDS ports of domains >= 102 fall into Linux's ephemeral port range, so stay below.
    """
    return str(os.getpid() % 101 + 1)


def _prepend(value, existing):
    """Return the path list ``existing`` with ``value`` first and not repeated."""
    rest = [part for part in existing.split(os.pathsep) if part and part != value]
    return os.pathsep.join([value] + rest)


# In-process rclpy reads these at rclpy.init(); `make test` sets them already.
os.environ.setdefault('ROS_DOMAIN_ID', _domain_id_for_this_run())
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')


@pytest.fixture(scope='session')
def install_prefix():
    """Return install/mr_adaptive_control; skip if colcon build has not produced it."""
    exe = os.path.join(INSTALL_PREFIX, 'lib', PACKAGE, 'mrac')
    if not os.access(exe, os.X_OK):
        pytest.skip(f'{INSTALL_PREFIX} is not built (no lib/{PACKAGE}/mrac): run `make build`')
    return INSTALL_PREFIX


@pytest.fixture
def ros_env():
    """
    Return an environment dict for subprocesses that run this package's ROS nodes.

    Like ``source install/setup.bash``: the install prefix first on AMENT_PREFIX_PATH (the
    venv, itself an ament prefix, after it), its site-packages on PYTHONPATH and its
    executables on PATH; plus this run's ROS_DOMAIN_ID and localhost-only discovery.
    """
    env = dict(os.environ)
    ament = _prepend(sys.prefix, env.get('AMENT_PREFIX_PATH', ''))
    env['AMENT_PREFIX_PATH'] = _prepend(INSTALL_PREFIX, ament)
    env['PYTHONPATH'] = _prepend(SITE_PACKAGES, env.get('PYTHONPATH', ''))
    env['PATH'] = _prepend(os.path.join(INSTALL_PREFIX, 'lib', PACKAGE), env.get('PATH', ''))
    env['ROS_DOMAIN_ID'] = os.environ['ROS_DOMAIN_ID']
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONUNBUFFERED'] = '1'
    return env


@pytest.fixture
def context():
    """Yield an rclpy context of the test's own (signal handlers left to pytest), then end it."""
    import rclpy
    ctx = rclpy.Context()
    rclpy.init(context=ctx, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    try:
        yield ctx
    finally:
        ctx.try_shutdown()
