import os

from setuptools import find_packages, setup

package_name = 'reference_gen'
_HERE = os.path.dirname(os.path.abspath(__file__))

data_files = [
    ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
    ('share/' + package_name, ['package.xml']),
]

setup(
    name=package_name,
    version='0.3.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=data_files,
    # the Python distributions of package.xml's python3-* keys (ROS packages are not
    # listed: they come from the ROS install)
    install_requires=['setuptools', 'numpy', 'PyYAML', 'numba'],
    zip_safe=True,
    maintainer='Project maintainers',
    maintainer_email='maintainer@example.com',
    description='Reference trajectory generator node for the hydraulic servo axis.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'reference_node = reference_gen.entry:reference_node',
        ],
    },
)
