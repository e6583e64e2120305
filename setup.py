"""ament_python set-up for auv_dive (also installable with pip in a plain venv)."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'auv_dive'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*', 'bench']),
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
        (f'share/{PACKAGE}/config', sorted(glob('config/*.yaml'))),
        (f'share/{PACKAGE}/config/scenarios', sorted(glob('config/scenarios/*.yaml'))),
        (f'share/{PACKAGE}/launch', sorted(glob('launch/*.py'))),
    ],
    # numpy/scipy/... come from apt (package.xml) on a ROS install and from
    # requirements.txt in a venv; the ROS wheels are never pulled from here.
    install_requires=['setuptools'],
    extras_require={
        'ros-wheels': ['ros-jazzy-rclpy[fastrtps]', 'ros-jazzy-common-interfaces'],
    },
    zip_safe=True,
    maintainer='auv_dive maintainers',
    maintainer_email='auv-dive@example.org',
    description='Adaptive NN backstepping diving control for the REMUS 100 AUV.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'simulator = auv_dive_bringup.entry_points:simulator',
            'controller = auv_dive_bringup.entry_points:controller',
            'controller_lifecycle = auv_dive_bringup.entry_points:controller_lifecycle',
            'headless = auv_dive_sim.scenario_cli:main',
            'dive = auv_dive_bringup.dive:main',
            'recorder = auv_dive_bringup.entry_points:recorder',
            'player = auv_dive_bringup.entry_points:player',
            'bag = auv_dive_bag.cli:main',
            'campaign = auv_dive_campaign.cli:main',
            'auv-dive-suite = auv_dive_sim.suite:main',
        ],
    },
)
