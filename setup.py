"""Packaging for neurodyn_nav (ament_python)."""

from glob import glob
import os

from setuptools import find_packages, setup

package_name = 'neurodyn_nav'


def _files(pattern):
    return [path for path in glob(pattern) if os.path.isfile(path)]


setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', _files('config/*.yaml') + _files('config/*.rviz')),
        ('share/' + package_name + '/config/scenarios', _files('config/scenarios/*.yaml')),
        ('share/' + package_name + '/config/maps',
         _files('config/maps/*.yaml') + _files('config/maps/*.pgm') + _files('config/maps/*.png')),
        ('share/' + package_name + '/config/maps/nav2',
         _files('config/maps/nav2/*.yaml') + _files('config/maps/nav2/*.pgm')
         + _files('config/maps/nav2/*.md')),
        ('share/' + package_name + '/launch', _files('launch/*.launch.py')),
    ],
    install_requires=['setuptools', 'numpy', 'PyYAML', 'matplotlib', 'rosbags'],
    zip_safe=True,
    maintainer='neurodyn_nav developers',
    maintainer_email='dev@neurodyn-nav.invalid',
    description='Neural-dynamics path planning and non-time-based tracking for a car-like robot.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'neurodyn-nav = neurodyn_nav.cli:main',
            'planner = neurodyn_nav.ros.planner_node:main',
            'controller = neurodyn_nav.ros.controller_node:main',
            'simulator = neurodyn_nav.ros.simulator_node:main',
            'scenario = neurodyn_nav.ros.scenario_node:main',
            'manager = neurodyn_nav.ros.manager:main',
            'obstacles = neurodyn_nav.ros.obstacles:main',
            'obstacle_server = neurodyn_nav.ros.obstacle_server:main',
            'navigate = neurodyn_nav.ros.navigate:main',
            'record = neurodyn_nav.bag.record:main',
            'replay = neurodyn_nav.bag.replay:main',
            'reproduce = neurodyn_nav.cli.reproduce:main',
        ],
    },
)
