from setuptools import find_packages, setup

package_name = 'axis_offline'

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
    install_requires=['setuptools', 'numpy', 'PyYAML', 'matplotlib', 'tqdm', 'numba', 'distributed', 'scipy', 'cma', 'pythonfmu'],
    zip_safe=True,
    maintainer='Project maintainers',
    maintainer_email='maintainer@example.com',
    description='Offline work on the axis: the compiled closed loop, the in-process simulator, the batch engine, robustness studies, robust tuning, identification of an axis from its recordings, the reproduction of the paper study, reports and figures, the plant as an FMU.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'simulate = axis_offline.entry:simulate',
            'study = axis_offline.entry:study',
            'report = axis_offline.entry:report',
            'tune = axis_offline.entry:tune',
            'reproduce = axis_offline.entry:reproduce',
        ],
    },
)
