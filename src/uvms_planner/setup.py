"""Build script of the uvms_planner package (ament_python, built by colcon)."""

from glob import glob
import os

from setuptools import find_packages, setup

PACKAGE = 'uvms_planner'

# Files of the workspace's top-level config/ that this package installs into
# share/uvms_planner/config/, so a node started by `ros2 run` finds its defaults without the
# source tree. Patterns are globbed: a file that does not exist (yet) is skipped.
CONFIG_PATTERNS: list[str] = ['planner*.yaml']
CONFIG_DIR = os.path.join('..', '..', 'config')
CONFIG_FILES = sorted(
    {path for pattern in CONFIG_PATTERNS for path in glob(os.path.join(CONFIG_DIR, pattern))}
)

data_files = [
    ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
    (f'share/{PACKAGE}', ['package.xml']),
]
if CONFIG_FILES:
    data_files.append((f'share/{PACKAGE}/config', CONFIG_FILES))

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=data_files,
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='UVMS maintainers',
    maintainer_email='uvms-maintainers@users.noreply.github.com',
    description=(
        'Unified dynamics-based motion planner node of the UVMS (publishes the reference '
        'trajectory, task path and setpoint).'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'planner_node = uvms_msgs_py.launch:planner_node',
        ],
    },
)
