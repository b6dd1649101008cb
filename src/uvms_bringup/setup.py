"""Build script of the uvms_bringup package (ament_python, built by colcon)."""

from glob import glob
import os

from setuptools import find_packages, setup

PACKAGE = 'uvms_bringup'

# Files of the workspace's top-level config/ that this package installs into
# share/uvms_bringup/config/, so a node started by `ros2 run` finds its defaults without the
# source tree. Patterns are globbed: a file that does not exist (yet) is skipped.
CONFIG_PATTERNS: list[str] = ['recorder*.yaml', 'bringup*.yaml']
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
# Scenarios: `uvms run <name>` finds share/uvms_bringup/config/scenarios/<name>.yaml.
SCENARIOS = sorted(glob(os.path.join(CONFIG_DIR, 'scenarios', '*.yaml')))
if SCENARIOS:
    data_files.append((f'share/{PACKAGE}/config/scenarios', SCENARIOS))
# Fault campaigns: `uvms campaign <name>` finds share/uvms_bringup/config/campaigns/<name>.yaml.
CAMPAIGNS = sorted(glob(os.path.join(CONFIG_DIR, 'campaigns', '*.yaml')))
if CAMPAIGNS:
    data_files.append((f'share/{PACKAGE}/config/campaigns', CAMPAIGNS))
# `ros2 launch uvms_bringup uvms.launch.py` finds share/uvms_bringup/launch/uvms.launch.py.
data_files.append((f'share/{PACKAGE}/launch', sorted(glob(os.path.join('launch',
                                                                      '*.launch.py')))))
# `uvms` on PATH after `source install/setup.bash` (colcon puts <prefix>/bin on PATH;
# ros2 run executables live in lib/<pkg>, which is not on PATH).
data_files.append(('bin', ['scripts/uvms']))

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=data_files,
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='UVMS maintainers',
    maintainer_email='uvms-maintainers@users.noreply.github.com',
    description='Bringup of the UVMS: the recorder node and the `uvms` command-line tool.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'recorder_node = uvms_msgs_py.launch:recorder_node',
            'uvms = uvms_bringup.cli:main',
        ],
    },
)
