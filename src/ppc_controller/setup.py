import glob
import os

from setuptools import find_packages, setup

package_name = 'ppc_controller'
# realpath: `colcon build --symlink-install` runs a symlink of this file from the build directory.
_HERE = os.path.dirname(os.path.realpath(__file__))

data_files = [
    ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
    ('share/' + package_name, ['package.xml']),
]

# The repository's config/*.yaml (at the repo root, two levels up) go to share/<pkg>/config.
# Relative to the working directory (setuptools wants that; colcon runs this file from the
# source or, with --symlink-install, the build directory). Nothing is added outside this repo.
_config = sorted(glob.glob(os.path.join(_HERE, '..', '..', 'config', '*.yaml')))
if _config:
    data_files.append((os.path.join('share', package_name, 'config'),
                       [os.path.relpath(p) for p in _config]))


setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=data_files,
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Project maintainers',
    maintainer_email='maintainer@example.com',
    description='Adaptive prescribed-performance controller node, in-process simulator, recorder and tools.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'controller_node = ppc_controller.controller_node:main',
            'recorder_node = ppc_controller.recorder_node:main',
        ],
    },
)
