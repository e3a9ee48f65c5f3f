"""The ament_python package layout: what colcon installs and ``ros2 run`` expects."""

import ast
import configparser
import os
import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from amb_ros.nodes import EXECUTABLES as NODE_EXECUTABLES

ROOT = Path(__file__).resolve().parents[1]
EXECUTABLES = set(NODE_EXECUTABLES) - {'container'}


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


def test_every_ros_package_the_launch_file_imports_is_an_exec_depend():
    tree = ast.parse((ROOT / 'launch' / 'amb.launch.py').read_text())
    imported = {node.module.split('.')[0] for node in ast.walk(tree)
                if isinstance(node, ast.ImportFrom) and node.module}
    imported |= {alias.name.split('.')[0] for node in ast.walk(tree)
                 if isinstance(node, ast.Import) for alias in node.names}
    ros = imported - set(sys.stdlib_module_names) - {'amb_ros'}  # the package itself
    assert ros >= {'launch', 'launch_ros', 'ament_index_python'}
    deps = {e.text for e in ET.parse(ROOT / 'package.xml').getroot().findall('exec_depend')}
    assert ros <= deps, ros - deps


#: rosdep key of every third-party module the package imports (ROS packages: their own name)
ROSDEP = {'numpy': 'python3-numpy', 'numba': 'python3-numba', 'scipy': 'python3-scipy',
          'yaml': 'python3-yaml', 'matplotlib': 'python3-matplotlib',
          'rosbags': 'python3-rosbags-pip', 'ruamel': 'python3-ruamel.yaml',
          'dask': 'python3-dask', 'distributed': 'python3-distributed',
          'pyarrow': 'python3-pyarrow-pip'}


def test_every_module_the_package_imports_at_runtime_is_an_exec_depend():
    imported = set()
    for path in (ROOT / 'amb_ros').rglob('*.py'):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and not node.level:
                imported.add(node.module.split('.')[0])
            elif isinstance(node, ast.Import):
                imported |= {alias.name.split('.')[0] for alias in node.names}
    third = imported - set(sys.stdlib_module_names) - {'amb_ros'}
    deps = {e.text for e in ET.parse(ROOT / 'package.xml').getroot().findall('exec_depend')}
    missing = sorted(ROSDEP.get(m, m) for m in third if ROSDEP.get(m, m) not in deps)
    assert not missing, missing


def test_an_install_puts_amb_and_the_nodes_where_ros2_run_looks(tmp_path):
    """What colcon's ament_python build runs: ``setup.py install`` into a prefix."""
    src = tmp_path / 'src'
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(
        '.venv', '.git', 'build', 'install', 'log', 'runs', '__pycache__', '*.egg-info', 'test'))
    prefix = tmp_path / 'install'
    out = subprocess.run([sys.executable, 'setup.py', '-q', 'build', '--build-base',
                          str(tmp_path / 'build'), 'egg_info', '--egg-base', str(tmp_path),
                          'install', '--prefix', str(prefix),
                          '--single-version-externally-managed', '--record',
                          str(tmp_path / 'installed.txt')],
                         cwd=src, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    lib = prefix / 'lib' / 'amb_ros'
    assert EXECUTABLES | {'amb'} <= {p.name for p in lib.iterdir()}
    assert (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'amb_ros').exists()
    share = prefix / 'share' / 'amb_ros'
    assert (share / 'package.xml').is_file() and (share / 'launch' / 'amb.launch.py').is_file()
    assert (share / 'config' / 'scenarios' / 'beam_pid.yaml').is_file()
    site = next((prefix / 'lib').glob('python3*/site-packages'))
    run = subprocess.run([sys.executable, str(lib / 'amb'), 'scenarios'], capture_output=True,
                         text=True, env=dict(os.environ, PYTHONPATH=str(site),
                                             AMB_SCENARIO_DIR=''), cwd=tmp_path, timeout=120)
    assert run.returncode == 0 and 'beam_pid' in run.stdout, run.stderr
    where = subprocess.run([sys.executable, '-c', 'import amb_ros; print(amb_ros.__file__)'],
                           capture_output=True, text=True, cwd=tmp_path, timeout=60,
                           env=dict(os.environ, PYTHONPATH=str(site)))
    assert where.stdout.startswith(str(site)), where  # the installed copy ran, not the tree


@pytest.mark.network
@pytest.mark.skipif(shutil.which('colcon') is None, reason="Debian's colcon is not installed")
def test_colcon_builds_an_install_space_ros2_run_can_use(tmp_path):
    src = tmp_path / 'src'
    src.mkdir()
    archive = subprocess.run(['git', 'archive', 'HEAD', '--prefix=amb_ros/'], cwd=ROOT,
                             capture_output=True, check=True).stdout
    subprocess.run(['tar', '-x', '-C', str(src)], input=archive, check=True)
    for path in ('amb_ros', 'config', 'setup.py', 'setup.cfg', 'package.xml'):  # the worktree
        target = src / 'amb_ros' / path
        if (ROOT / path).is_dir():
            shutil.rmtree(target)
            shutil.copytree(ROOT / path, target, ignore=shutil.ignore_patterns('__pycache__'))
        else:
            shutil.copy(ROOT / path, target)
    env = dict(os.environ, PATH=f'{Path(sys.executable).parent}:{os.environ["PATH"]}')
    out = subprocess.run(['colcon', 'build', '--packages-select', 'amb_ros'], cwd=tmp_path,
                         capture_output=True, text=True, env=env, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    prefix = tmp_path / 'install' / 'amb_ros'
    lib = prefix / 'lib' / 'amb_ros'
    assert EXECUTABLES <= {p.name for p in lib.iterdir()}
    assert (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'amb_ros').exists()
    assert (lib / 'plant').read_text().startswith('#!/usr/bin/env python3')
    site = next((prefix / 'lib').glob('python3*/site-packages'))
    run = subprocess.run([str(lib / 'amb'), 'scenarios'], capture_output=True, text=True,
                         env=dict(env, PYTHONPATH=str(site), AMB_SCENARIO_DIR=''), cwd=tmp_path)
    assert run.returncode == 0 and 'baloh_beam_sum_startup' in run.stdout
