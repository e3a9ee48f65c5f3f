"""
Launch the amb_ros node network of one scenario (what ``amb run`` does on a full Jazzy install).

Usage: ``ros2 launch amb_ros amb.launch.py scenario:=baloh_beam_product_sine``; add
``namespace:=rig1`` to run the rig as ``/rig1/<node>`` on its own ``/rig1/clock``, beside other
rigs on the same domain (the scenario files' node sections are ``/**/plant``, ... so they apply
in any namespace). Lockstep needs ``use_sim_time`` on every node but the plant (the recorder
too) and ``run_steps`` on the plant; ``amb run`` sets both (and records, stops in order and
analyzes the bag). No launch package exists on PyPI, so this file is not run by the tests.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

NODES = ('recorder', 'controller', 'flux_estimator', 'disturbance', 'plant')


def _nodes(context):
    scenario = LaunchConfiguration('scenario').perform(context)
    params = os.path.join(get_package_share_directory('amb_ros'), 'config', 'scenarios',
                          f'{scenario}.yaml')
    timing = LaunchConfiguration('timing').perform(context)
    sim_time = timing == 'lockstep'
    namespace = LaunchConfiguration('namespace').perform(context).strip('/')
    # the rig's own clock: its sim-time nodes follow its plant, not another rig's
    remappings = [('/clock', f'/{namespace}/clock')] if namespace else []
    return [Node(package='amb_ros', executable=name, name=name, namespace=namespace,
                 remappings=remappings, output='screen',
                 parameters=[params, {'timing': timing},
                             {'use_sim_time': sim_time and name != 'plant'},
                             {'expected_subscribers': 3, 'wait_for_disturbance': True}
                             if name == 'plant' else {}])
            for name in NODES]


def generate_launch_description():
    """Declare the scenario, timing and namespace arguments and the five nodes."""
    return LaunchDescription([
        DeclareLaunchArgument('scenario', default_value='baloh_beam_product_sine'),
        DeclareLaunchArgument('timing', default_value='lockstep'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of the rig (empty: the root)'),
        OpaqueFunction(function=_nodes),
    ])
