"""ament_python package definition for raed_ros."""

import glob

from setuptools import find_packages, setup

PACKAGE = 'raed_ros'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', glob.glob('config/*.yaml')),
        ('share/' + PACKAGE + '/launch', glob.glob('launch/*.launch.py')),
    ],
    package_data={PACKAGE: ['config/*.yaml']},
    install_requires=['setuptools'],
    # `raed experiment --executor ray`: runs as Ray tasks on a cluster (README, "Sweeps on a
    # cluster"). The tests install it through requirements.txt.
    extras_require={'ray': ['ray==2.60.0']},
    zip_safe=True,
    maintainer='raed_ros maintainers',
    maintainer_email='maintainers@raed-ros.org',
    description='Simulated robot cell and AURORA with AE / RAED representations.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'raed = raed_ros.cli:main',
            'simulator_node = raed_ros.nodes.simulator_node:main',
            'distraction_node = raed_ros.nodes.distraction_node:main',
            'aurora_node = raed_ros.nodes.aurora_node:main',
            'live_cell_node = raed_ros.nodes.live_cell_node:main',
            'episode_bridge_node = raed_ros.nodes.episode_bridge_node:main',
            'recorder_node = raed_ros.nodes.recorder_node:main',
        ],
    },
)
