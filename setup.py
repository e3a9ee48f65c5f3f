"""ament_python package definition of amb_ros (also pip-installable into a venv)."""

import ast
from glob import glob
from pathlib import Path

from setuptools import find_packages, setup

PACKAGE = 'amb_ros'


def executables():
    """Read the node executables that ``amb_ros/nodes/__init__.py`` lists (not imported)."""
    tree = ast.parse((Path(__file__).parent / PACKAGE / 'nodes' / '__init__.py').read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and getattr(node.targets[0], 'id', '') == 'EXECUTABLES':
            return list(ast.literal_eval(node.value))
    raise RuntimeError('amb_ros/nodes/__init__.py lists no EXECUTABLES')


NODES = executables()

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
