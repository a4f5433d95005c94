from setuptools import find_packages, setup

package_name = 'ppc_controller'

setup(
    name=package_name,
    version='0.3.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    # the Python distributions of package.xml's python3-* keys (ROS packages are not
    # listed: they come from the ROS install)
    install_requires=['setuptools', 'numpy', 'numba'],
    zip_safe=True,
    maintainer='Project maintainers',
    maintainer_email='maintainer@example.com',
    description='Control laws of the hydraulic servo axis (AAPPC, AAC, PID) and the controller node.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'controller_node = ppc_controller.entry:controller_node',
        ],
    },
)
