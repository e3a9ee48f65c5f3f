"""The ``amb`` command's edges: its version, a bad duration, a reader that goes away."""

import os
import re
import subprocess
import sys
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import pytest

from amb_ros import __version__
from amb_ros.tools import cli

ROOT = Path(__file__).resolve().parents[1]


def amb(*words, **kwargs):
    return subprocess.run([sys.executable, '-m', 'amb_ros.tools.cli', *words], text=True,
                          capture_output='stdout' not in kwargs, timeout=120, **kwargs)


def test_version_is_the_one_of_package_xml_and_setup_py():
    package = ElementTree.parse(ROOT / 'package.xml').getroot().findtext('version')
    setup = re.search(r"version='([^']+)'", (ROOT / 'setup.py').read_text()).group(1)
    assert __version__ == package == setup
    done = amb('--version')
    assert done.returncode == 0 and done.stdout.split() == ['amb', '(amb_ros)', __version__]


@pytest.mark.parametrize('value', ['-1', '0', 'nan', 'inf', 'soon'])
def test_a_duration_that_is_not_a_positive_time_is_refused_by_name(capsys, value):
    with pytest.raises(SystemExit) as stop:
        cli.main(['sim', 'beam_pid', '--no-bag', '--duration', value])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert 'argument --duration:' in err and value in err and 'Traceback' not in err


def test_a_reader_that_goes_away_ends_the_command_without_a_traceback():
    read, write = os.pipe()
    os.close(read)  # `amb scenarios | head -0`: the pipe is broken before the first line
    try:
        done = amb('scenarios', stdout=write, stderr=subprocess.PIPE)
    finally:
        os.close(write)
    assert done.returncode == 1
    assert 'Traceback' not in done.stderr and 'BrokenPipeError' not in done.stderr


@pytest.mark.parametrize('override, named', [
    ('plant.initial_position:=[1e-5, 2e-5]', 'initial_position: expected 1 values (one per DOF)'),
    ('plant.initial_flux:=[0.01]', 'initial_flux: expected 2 values (one per coil)')])
def test_an_initial_state_of_the_wrong_length_is_refused_by_name(capsys, override, named):
    assert cli.main(['sim', 'beam_pid', '--no-bag', '--duration', '0.01', '-p', override]) == 2
    err = capsys.readouterr().err
    assert named in err and 'Traceback' not in err and len(err.strip().splitlines()) == 1


def test_a_first_run_says_the_kernels_compile_and_a_warm_one_not(tmp_path, monkeypatch):
    import io
    from amb_ros.core import jit
    out = io.StringIO()
    monkeypatch.setattr(jit, '_dir', str(tmp_path))  # an empty cache: a first run
    assert jit.cache_is_cold() and cli.announce_compile('sim', out)
    assert 'compiling the kernels, once' in out.getvalue()
    assert not cli.announce_compile('analyze', io.StringIO())  # runs no kernel
    (tmp_path / 'sub').mkdir()
    (tmp_path / 'sub' / 'loop.run_stretch-41.py311.nbi').write_bytes(b'')
    assert not jit.cache_is_cold() and not cli.announce_compile('sim', io.StringIO())
    monkeypatch.setattr(jit, '_dir', None)  # no usable cache: every run compiles
    assert jit.cache_is_cold()
