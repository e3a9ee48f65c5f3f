"""ament_python package definition of amb_ros (also pip-installable into a venv)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'amb_ros'
NODES = ['plant', 'flux_estimator', 'controller', 'disturbance', 'recorder', 'player',
         'container']

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config/scenarios', glob('config/scenarios/*.yaml')),
        ('share/' + PACKAGE + '/launch', glob('launch/*.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='amb_ros developers',
    maintainer_email='amb_ros@example.com',
    description='Active magnetic bearing rig as a ROS 2 node network',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [f'{n} = {PACKAGE}.nodes.{n}:main' for n in NODES]
        + ['amb = amb_ros.tools.cli:main'],
    },
)
