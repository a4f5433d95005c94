import glob
import os

from setuptools import find_packages, setup

package_name = 'axis_runtime'
# realpath: `colcon build --symlink-install` runs a symlink of this file from the build directory.
_HERE = os.path.dirname(os.path.realpath(__file__))

data_files = [
    ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
    ('share/' + package_name, ['package.xml']),
]

# The repository's config/ (presets *.yaml, layouts *.json / *.xml, axis.urdf; at the repo root, two
# levels up) go to share/<pkg>/config.
# Relative to the working directory (setuptools wants that; colcon runs this file from the
# source or, with --symlink-install, the build directory). Nothing is added outside this repo.
_config = sorted(p for ext in ('*.yaml', '*.json', '*.xml', '*.urdf')
                 for p in glob.glob(os.path.join(_HERE, '..', '..', 'config', ext)))
if _config:
    data_files.append((os.path.join('share', package_name, 'config'),
                       [os.path.relpath(p) for p in _config]))


setup(
    name=package_name,
    version='0.3.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=data_files,
    # the Python distributions of package.xml's python3-* keys (ROS packages are not
    # listed: they come from the ROS install)
    install_requires=['setuptools', 'numpy', 'PyYAML', 'mcap', 'zstandard', 'lz4', 'foxglove-sdk'],
    zip_safe=True,
    maintainer='Project maintainers',
    maintainer_email='maintainer@example.com',
    description='What runs beside an axis graph: the recorder node, MCAP and rosbag2 bag I/O, playback, the live bridge, the composed node, the launcher and the parameter CLI. No numba, Dask or matplotlib.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'recorder_node = axis_runtime.entry:recorder_node',
            'play = axis_runtime.entry:play',
            'param = axis_runtime.entry:param',
            'lifecycle = axis_runtime.entry:lifecycle',
            'live_bridge = axis_runtime.entry:live_bridge',
            'composed_node = axis_runtime.entry:composed_node',
            'launch = axis_runtime.entry:launch',
            'graph_agent = axis_runtime.entry:graph_agent',
        ],
    },
)
