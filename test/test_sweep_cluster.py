"""
``amb sweep`` on Dask.

A scheduler and two workers started by hand, a killed sweep resumed, and a Monte Carlo with its
pages. Each process started is ended by its process group.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from amb_ros.tools import cli

pytestmark = pytest.mark.network

BIN = Path(sys.executable).parent


def _start(argv, **options):
    return subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True, text=True, **options)


def _end(process):
    """End a process and its children (its own session), by its PID."""
    if process.poll() is None:
        os.killpg(process.pid, signal.SIGTERM)
        try:
            process.wait(timeout=15)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait(timeout=15)


def _wait(condition, timeout, what):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return
        time.sleep(0.1)
    raise AssertionError(f'timed out after {timeout} s waiting for {what}')


def amb(*words, timeout=300):
    return subprocess.run([sys.executable, '-m', 'amb_ros.tools.cli', *words], text=True,
                          capture_output=True, timeout=timeout)


def _sim_row(capsys, overrides, duration):
    argv = ['sim', 'beam_pid', '--no-bag', '--json', '--duration', str(duration)]
    assert cli.main(argv + sum((['-p', o] for o in overrides), [])) == 0
    return cli.flatten(json.loads(capsys.readouterr().out))


def test_a_sweep_on_a_scheduler_uses_both_workers_and_each_row_is_amb_sim(tmp_path, capsys):
    from dask.distributed import Client
    address_file = tmp_path / 'scheduler.json'
    processes = [_start([str(BIN / 'dask'), 'scheduler', '--host', '127.0.0.1', '--port', '0',
                         '--no-dashboard', '--scheduler-file', str(address_file)])]
    try:
        _wait(address_file.exists, 60, 'the scheduler file')
        address = json.loads(address_file.read_text())['address']
        for name in ('w1', 'w2'):
            processes.append(_start([str(BIN / 'dask'), 'worker', address, '--nthreads', '1',
                                     '--no-dashboard', '--name', name]))
        with Client(address, timeout='20s') as client:
            client.wait_for_workers(2, timeout=60)
        done = amb('sweep', 'beam_pid', '--duration', '0.2', '--scheduler', address,
                   '--grid', 'controller.pid.omega=100.0,130.0,160.0,190.0',
                   '--range', 'controller.pid.zeta=0.6:1.2:4', '--json',
                   '--out', str(tmp_path / 'sweep'))
        assert done.returncode == 0, done.stderr
    finally:
        for process in reversed(processes):
            _end(process)
    rows = [json.loads(line) for line in done.stdout.splitlines()]
    assert [r['point'] for r in rows] == list(range(16))
    assert len({r['worker'] for r in rows}) == 2  # both workers ran points
    for row in rows:
        overrides = [f'controller.pid.omega:={row["controller.pid.omega"]!r}',
                     f'controller.pid.zeta:={row["controller.pid.zeta"]!r}']
        expected = _sim_row(capsys, overrides, 0.2)
        same = [k for k, v in expected.items() if not isinstance(v, list)]
        assert all(row[k] == expected[k] for k in same), row['point']


def test_a_killed_sweep_resumes_and_runs_only_the_missing_points(tmp_path):
    out = tmp_path / 'sweep'
    argv = [sys.executable, '-m', 'amb_ros.tools.cli', 'sweep', 'beam_pid', '--duration',
            '0.3', '--range', 'controller.pid.omega=60:300:40', '--workers', '1',
            '--out', str(out)]
    sweep = _start(argv)
    rows = out / 'points.jsonl'
    try:
        _wait(lambda: rows.exists() and len(rows.read_text().splitlines()) >= 5, 120,
              'the first rows')
        os.killpg(sweep.pid, signal.SIGKILL)  # the sweep and its cluster, mid-run
        sweep.wait(timeout=15)
    finally:
        _end(sweep)
    before = {json.loads(line)['point']: line for line in rows.read_text().splitlines()
              if line.endswith('}')}
    assert 5 <= len(before) < 40
    done = amb('sweep', '--resume', str(out))
    assert done.returncode == 0, done.stderr
    assert f'{len(before)} of 40 points done, {40 - len(before)} to run' in done.stderr
    assert f'ran {40 - len(before)} here' in done.stderr
    lines = rows.read_text().splitlines()
    finished = [json.loads(line)['point'] for line in lines if line.endswith('}')]
    assert sorted(finished) == list(range(40))  # every point once: none ran twice
    assert all(line in lines for line in before.values())  # the old rows kept as they were
    import pyarrow.parquet as pq
    assert pq.read_table(out / 'results.parquet').column('point').to_pylist() == list(range(40))


def test_a_monte_carlo_gives_the_table_the_cdf_page_and_the_stable_share(tmp_path):
    out = tmp_path / 'mc'
    done = amb('sweep', 'disk_pid', '--duration', '0.2', '--monte-carlo', '60', '--seed', '3',
               '--vary', 'plant.rig.mass=+-10%', '--vary', 'plant.rig.gap=+-10%',
               '--vary', 'plant.rig.l0=+-10%', '--workers', '2', '--plot', '--out', str(out))
    assert done.returncode == 0, done.stderr
    import pyarrow.parquet as pq
    table = pq.read_table(out / 'results.parquet').to_pylist()
    assert len(table) == 60 and {r['seed'] for r in table} == {3}
    for name in ('plant.rig.mass', 'plant.rig.gap', 'plant.rig.l0'):
        values = [r[name] for r in table]
        assert len(set(values)) == 60  # drawn, not fixed
    assert {r['status'] for r in table} <= {'ok', 'unstable', 'touchdown', 'saturated'}
    assert (out / 'monte_carlo.png').stat().st_size > 10_000
    ok = sum(r['status'] == 'ok' for r in table)
    assert f'(stable: {ok / 60:.1%})' in done.stderr and 'results.parquet' in done.stderr
