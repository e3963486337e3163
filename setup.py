"""ament_python build script for mr_adaptive_control."""

from glob import glob
import os
import re

from setuptools import find_packages
from setuptools import setup

package_name = 'mr_adaptive_control'
_here = os.path.abspath(os.path.dirname(__file__))


def _read_version():
    """Return ``__version__`` from the package's ``__init__.py`` without importing it."""
    with open(os.path.join(_here, package_name, '__init__.py'), encoding='utf-8') as stream:
        match = re.search(r"^__version__\s*=\s*['\"]([^'\"]+)['\"]", stream.read(), re.M)
    if match is None:
        raise RuntimeError(f'no __version__ in {package_name}/__init__.py')
    return match.group(1)


setup(
    name=package_name,
    version=_read_version(),
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['data/*']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', sorted(glob('config/*.yaml'))),
        ('share/' + package_name + '/config/studies', sorted(glob('config/studies/*.yaml'))),
        # environment hook named in colcon.pkg: sourcing install/setup.bash puts
        # lib/mr_adaptive_control (mrac and the node executables) on PATH
        ('share/' + package_name + '/hook', sorted(glob('hook/*'))),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='mr_adaptive_control maintainers',
    maintainer_email='maintainers@mr-adaptive-control.invalid',
    description='Fully adaptive semi-active MR-damper vibration control on ROS 2.',
    license='Apache-2.0',
    tests_require=['pytest'],
    # every executable starts in nodes/process.py, which handles SIGINT/SIGTERM before the
    # heavy imports of the module it then runs
    entry_points={
        'console_scripts': [
            'mrac = mr_adaptive_control.nodes.process:mrac',
            'plant = mr_adaptive_control.nodes.process:plant',
            'damper_identifier = mr_adaptive_control.nodes.process:damper_identifier',
            'inverse_controller = mr_adaptive_control.nodes.process:inverse_controller',
            'reference_controller = mr_adaptive_control.nodes.process:reference_controller',
            'lqg_controller = mr_adaptive_control.nodes.process:lqg_controller',
            'constant_voltage = mr_adaptive_control.nodes.process:constant_voltage',
            'graph = mr_adaptive_control.nodes.process:graph',
            'recorder = mr_adaptive_control.nodes.process:recorder',
            'replay = mr_adaptive_control.nodes.process:replay',
        ],
    },
)
