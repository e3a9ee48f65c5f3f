"""
Launch the amb_ros node network of one scenario: what ``amb run`` does, on a full Jazzy install.

Usage: ``ros2 launch amb_ros amb.launch.py scenario:=baloh_beam_product_sine``. Arguments:
``timing`` (``lockstep`` or ``realtime``; default the scenario's), ``duration`` (rig time [s];
default the scenario's ``run_duration``; ``0`` in realtime runs until stopped), ``bag`` (the
recorder's folder; default ``runs/<scenario>_<timing>``), ``namespace`` (``rig1``: the rig runs
as ``/rig1/<node>`` on its own ``/rig1/clock``, beside other rigs on one domain) and
``transport`` (``udp``, the default: UDP over loopback by a Fast DDS profile, so a node
restarted after a crash gets the next sample; ``fastdds``: rmw_fastrtps's own choice;
``shm``: shared memory only) and ``compose`` (``true``: the whole rig in one ``container``
process, its nodes delivering to each other in process, as ``amb run --compose``).

The nodes, their parameters (the plant's lockstep protocol and ``run_steps``, the recorder's
bag, sample count and ``use_sim_time``) and their start order come from the same plan as
``amb run``'s (``amb_ros.tools.plan.run_plan``). A lockstep run ends when its recorder has
every sample and closes the bag, a realtime one with a duration when the plant has run it: the
launch then shuts down (the other nodes on SIGINT). Unlike ``amb run``, Ctrl-C stops
every node at once (``amb run`` stops the plant first and the recorder last) and nothing
analyzes the bag afterwards (``amb analyze BAG``). No launch package exists on PyPI: the tests
check the plan, and run this file against stand-ins of ``launch`` and ``launch_ros``.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import (DeclareLaunchArgument, EmitEvent, OpaqueFunction,
                            RegisterEventHandler)
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from amb_ros.core.scenario import Scenario
from amb_ros.tools.plan import run_plan
from amb_ros.tools.transports import DEFAULT_TRANSPORT, transport_env


def _nodes(context):
    name = LaunchConfiguration('scenario').perform(context)
    path = os.path.join(get_package_share_directory('amb_ros'), 'config', 'scenarios',
                        f'{name}.yaml')
    namespace = LaunchConfiguration('namespace').perform(context).strip('/')
    scenario = Scenario.load(path, namespace or '/').validate()
    timing = LaunchConfiguration('timing').perform(context) or scenario.timing()
    duration = LaunchConfiguration('duration').perform(context)
    duration = float(duration) if duration else scenario.duration()
    bag = LaunchConfiguration('bag').perform(context) or os.path.join(
        'runs', f'{name}_{namespace + "_" if namespace else ""}{timing}')
    plan = run_plan(scenario, timing, duration, bag)
    params = str(plan.write('amb_launch_'))
    env = transport_env(LaunchConfiguration('transport').perform(context))
    common = dict(package='amb_ros', namespace=namespace, remappings=plan.remappings(),
                  output='screen', additional_env=env, parameters=[params])
    if LaunchConfiguration('compose').perform(context) == 'true':
        # no name: a launch name would rename every node of the process
        container = Node(executable='container', arguments=list(plan.start_order), **common)
        nodes = dict.fromkeys(plan.start_order, container)
        actions = [container]
    else:
        nodes = {node: Node(executable=node, name=node, **common) for node in plan.start_order}
        actions = list(nodes.values())
    # lockstep: the recorder ends the run once it has every sample; realtime: the plant does
    # after run_steps samples (with a duration)
    last = 'recorder' if timing == 'lockstep' else 'plant'
    ended = RegisterEventHandler(OnProcessExit(
        target_action=nodes[last],
        on_exit=[EmitEvent(event=Shutdown(reason=f'the {last} ended the run'))]))
    return [*actions, ended]


def generate_launch_description():
    """Declare scenario, timing, duration, bag, namespace, transport, compose; plan the nodes."""
    return LaunchDescription([
        DeclareLaunchArgument('scenario', default_value='baloh_beam_product_sine'),
        DeclareLaunchArgument('timing', default_value='',
                              description='lockstep or realtime (empty: the scenario\'s)'),
        DeclareLaunchArgument('duration', default_value='',
                              description='rig time [s] (empty: the scenario\'s run_duration)'),
        DeclareLaunchArgument('bag', default_value='',
                              description='bag folder (empty: runs/<scenario>_<timing>)'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of the rig (empty: the root)'),
        DeclareLaunchArgument('transport', default_value=DEFAULT_TRANSPORT,
                              description='udp, fastdds (shared memory + UDP) or shm'),
        DeclareLaunchArgument('compose', default_value='false',
                              description='true: the whole rig in one container process'),
        OpaqueFunction(function=_nodes),
    ])
