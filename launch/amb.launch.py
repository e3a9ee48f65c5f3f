"""
Launch the amb_ros node network of one scenario (what ``amb run`` does on a full Jazzy install).

Usage: ``ros2 launch amb_ros amb.launch.py scenario:=baloh_beam_product_sine``; add
``namespace:=rig1`` to run the rig as ``/rig1/<node>`` on its own ``/rig1/clock``, beside other
rigs on the same domain (the scenario files' node sections are ``/**/plant``, ... so they apply
in any namespace). ``transport:=udp`` (the default) runs every node on UDP over loopback, by a
Fast DDS profile with subnet discovery, so that a node restarted after a crash gets the next
sample (Fast DDS 2.14's shared memory does not recover a crashed process); ``fastdds`` leaves
rmw_fastrtps's own choice (shared memory + UDP), ``shm`` shared memory only. Lockstep needs
``use_sim_time`` on every node but the plant (the recorder too) and ``run_steps`` on the plant;
``amb run`` sets both (and records, stops in order and analyzes the bag). No launch package
exists on PyPI, so this file is not run by the tests.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from amb_ros.tools.transports import DEFAULT_TRANSPORT, transport_env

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
    env = transport_env(LaunchConfiguration('transport').perform(context))
    return [Node(package='amb_ros', executable=name, name=name, namespace=namespace,
                 remappings=remappings, output='screen', additional_env=env,
                 parameters=[params, {'timing': timing},
                             {'use_sim_time': sim_time and name != 'plant'},
                             {'expected_subscribers': 3, 'wait_for_disturbance': True}
                             if name == 'plant' else {}])
            for name in NODES]


def generate_launch_description():
    """Declare the scenario, timing, namespace and transport arguments and the five nodes."""
    return LaunchDescription([
        DeclareLaunchArgument('scenario', default_value='baloh_beam_product_sine'),
        DeclareLaunchArgument('timing', default_value='lockstep'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of the rig (empty: the root)'),
        DeclareLaunchArgument('transport', default_value=DEFAULT_TRANSPORT,
                              description='udp, fastdds (shared memory + UDP) or shm'),
        OpaqueFunction(function=_nodes),
    ])
