"""The ament_python package layout: what colcon installs and ``ros2 run`` expects."""

import configparser
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EXECUTABLES = {'plant', 'flux_estimator', 'controller', 'disturbance', 'recorder', 'player'}


def test_setup_cfg_installs_scripts_into_lib_amb_ros():
    cfg = configparser.ConfigParser()
    cfg.read(ROOT / 'setup.cfg')
    assert cfg['install']['install_scripts'] == '$base/lib/amb_ros'
    assert cfg['develop']['script_dir'] == '$base/lib/amb_ros'
    assert cfg['build_scripts']['executable'] == '/usr/bin/env python3'


def test_entry_points_and_data_files():
    out = subprocess.run([sys.executable, 'setup.py', '--quiet', 'egg_info', '--egg-base',
                          '/tmp'], cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    entry = Path('/tmp/amb_ros.egg-info/entry_points.txt').read_text()
    scripts = set(re.findall(r'^(\w+) = ', entry, re.M))
    assert EXECUTABLES | {'amb'} <= scripts
    setup = (ROOT / 'setup.py').read_text()
    assert "'share/ament_index/resource_index/packages'" in setup
    assert (ROOT / 'resource' / 'amb_ros').is_file()
    for script in EXECUTABLES:
        assert (ROOT / 'amb_ros' / 'nodes' / f'{script}.py').is_file()


def test_package_xml_is_format_3_ament_python():
    root = ET.parse(ROOT / 'package.xml').getroot()
    assert root.get('format') == '3'
    assert root.findtext('name') == 'amb_ros'
    assert root.find('export/build_type').text == 'ament_python'
    deps = {e.text for e in root.findall('exec_depend')}
    assert {'rclpy', 'sensor_msgs', 'geometry_msgs', 'diagnostic_msgs', 'rosgraph_msgs',
            'std_msgs'} <= deps
    assert {e.text for e in root.findall('test_depend')} >= {'ament_flake8', 'ament_pep257'}
