"""The core imports no ROS module (it must run, and be tested, without a ROS install)."""

import pkgutil
import subprocess
import sys

import amb_ros.core

ROS_MODULES = ('rclpy', 'std_msgs', 'sensor_msgs', 'geometry_msgs', 'diagnostic_msgs',
               'rosgraph_msgs', 'rcl_interfaces')


def test_core_imports_no_ros_module():
    modules = [m.name for m in pkgutil.walk_packages(amb_ros.core.__path__, 'amb_ros.core.')]
    assert len(modules) > 20
    code = ('import importlib, sys\n'
            f'for m in {modules!r}: importlib.import_module(m)\n'
            f'print(sorted(n for n in sys.modules if n.split(".")[0] in {ROS_MODULES!r}))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == '[]'
