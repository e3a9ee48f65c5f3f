"""Clean shutdown: every node exits 0 without a traceback on SIGINT/SIGTERM, every time."""

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import rclpy
from rclpy.context import Context

from rosnet import BASE_DOMAIN, Network, isolate, wait_for
from amb_ros.tools.launcher import START_ORDER, STOP_ORDER

ROUNDS = int(os.environ.get('AMB_SHUTDOWN_ROUNDS', '4'))  # rounds of random signal times
BAD = ('Traceback', '[FATAL]', 'Exception in', 'RuntimeError')

isolate()


def graph_names(domain, expected, timeout):
    """Wait until every ``expected`` node name is in the graph of ``domain``; return them."""
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    try:
        node = rclpy.create_node('shutdown_probe', context=context)
        names = set()

        def seen():
            names.update(n for n, _ in node.get_node_names_and_namespaces())
            return set(expected) <= names

        wait_for(seen, timeout, step=0.1)
        node.destroy_node()
        return names
    finally:
        rclpy.try_shutdown(context=context)


@pytest.mark.network
def test_every_node_exits_0_without_a_traceback_on_sigint_and_sigterm(tmp_path):
    rng = random.Random(8)
    problems = []
    for r in range(ROUNDS):
        folder = tmp_path / f'round{r}'
        folder.mkdir()
        sig = (signal.SIGINT, signal.SIGTERM)[r % 2]
        net = Network(folder, 'beam_pid', timing='realtime', domain=r % 5)
        try:
            names = graph_names(net.domain, START_ORDER, 150.0)
            assert set(START_ORDER) <= names, f'round {r}: nodes up: {sorted(names)}'
            time.sleep(rng.uniform(0.0, 1.5))  # a signal at a random point of the loop
            codes = {}
            for name in STOP_ORDER:
                process = net.processes[name]
                process.send_signal(sig)
                try:
                    codes[name] = process.wait(10.0)
                except subprocess.TimeoutExpired:
                    codes[name] = 'hung'
        finally:
            net.close()
        for name in STOP_ORDER:
            log = net.log(name)
            bad = [line for line in log.splitlines() if any(b in line for b in BAD)]
            if codes[name] != 0 or bad:
                problems.append(f'round {r} {signal.Signals(sig).name} {name}: rc '
                                f'{codes[name]} {bad[:2]}')
    assert not problems, '\n'.join(problems)


@pytest.mark.network
@pytest.mark.parametrize('name', ['controller', 'recorder'])
@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_a_node_signalled_while_it_starts_exits_0_at_once(tmp_path, name, sig):
    """A signal during the imports, the kernel load or the node's construction."""
    from amb_ros.tools.launcher import executable
    env = dict(os.environ, ROS_DOMAIN_ID=str(BASE_DOMAIN + 4))
    for delay in (0.3, 1.0, 2.0):
        own = (f'path:={tmp_path / f"bag{delay}"}' if name == 'recorder'
               else 'rate_hz:=1000.0')
        process = subprocess.Popen(executable(name) + [
            '--ros-args', '-p', 'model:=beam', '-p', own], env=env, stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT, text=True)
        time.sleep(delay)
        process.send_signal(sig)
        try:
            out, _ = process.communicate(timeout=15)
        except subprocess.TimeoutExpired:
            process.kill()
            out, _ = process.communicate()
            pytest.fail(f'{name} still running 15 s after the signal at {delay} s: {out[-1500:]}')
        assert process.returncode == 0, (delay, out[-2000:])
        assert not any(b in out for b in BAD), (delay, out[-2000:])


# -- amb run: domain check, Ctrl-C, kill -9 -------------------------------------------------
def test_free_domain_refuses_a_used_domain_and_retries_random_ones(tmp_path):
    from amb_ros.core.params import ParameterError
    from amb_ros.tools.domains import Reservation
    from amb_ros.tools.launcher import DOMAINS, free_domain
    busy = {50: ['/plant', '/monitor'], 51: ['/recorder'], 53: ['/monitor', '/rig1/plant']}
    with pytest.raises(ParameterError, match='50 already runs /plant \\(another rig'):
        free_domain(50, lambda d: busy.get(d, []))
    assert free_domain(52, lambda d: busy.get(d, [])) == 52
    # an observer, or another namespace's rig, does not hold an explicit domain up
    assert free_domain(53, lambda d: busy.get(d, [])) == 53
    seen = []

    def probe(domain):  # the first two random picks are taken
        seen.append(domain)
        return ['someone'] if len(seen) <= 2 else []

    held = Reservation(tmp_path)
    chosen = free_domain(None, probe, random.Random(3), reservation=held)
    assert chosen == seen[-1] and len(seen) == 3 and DOMAINS[0] <= chosen <= DOMAINS[1]
    assert list(held.handles) == [chosen]  # the busy picks were let go, the chosen one held
    with pytest.raises(ParameterError, match='no free ROS domain'):
        free_domain(None, lambda d: ['x'], random.Random(3), reservation=Reservation(tmp_path))
    # a domain another run or test session holds is never probed
    first = random.Random(4).randint(*DOMAINS)
    other = Reservation(tmp_path)
    assert other.take([first])
    probed = []
    again = free_domain(None, lambda d: probed.append(d) or [], random.Random(4),
                        reservation=Reservation(tmp_path))
    assert again != first and first not in probed
    other.release()


def test_a_domain_whose_ports_reach_the_ephemeral_range_is_refused_with_the_reason():
    from amb_ros.core.params import ParameterError
    from amb_ros.tools.domains import domain_ports, max_safe_domain, unsafe_reason
    from amb_ros.tools.launcher import free_domain
    for low in (32768, 20000, 49152):
        top = max_safe_domain((low, 60999))
        assert domain_ports(top)[1] < low <= domain_ports(top + 1)[1]
        assert unsafe_reason(top, (low, 60999)) is None
        assert 'ephemeral port range' in unsafe_reason(top + 1, (low, 60999))
    assert max_safe_domain((32768, 60999)) == 101  # the ROS 2 documentation's 0..101
    with pytest.raises(ParameterError, match=r'ephemeral port range .*use 0\.\.'):
        free_domain(150, lambda d: [])


def test_a_reserved_domain_is_held_until_the_holding_process_ends(tmp_path):
    from amb_ros.tools.domains import Reservation
    holder = subprocess.Popen([sys.executable, '-c', (
        'import sys, time; from amb_ros.tools.domains import Reservation; '
        f'r = Reservation({str(tmp_path)!r}); assert r.take([7, 8]); print("held", flush=True); '
        'time.sleep(60)')], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == 'held'
        assert not Reservation(tmp_path).take([8, 9])
        assert Reservation(tmp_path).take([9])  # all or none: 9 was let go again
    finally:
        holder.kill()
        holder.wait(10)
    assert Reservation(tmp_path).take([7, 8])  # a kill -9 frees them


@pytest.mark.network
def test_a_domain_with_a_node_on_it_is_seen_as_used():
    from amb_ros.tools.launcher import domain_nodes
    domain = BASE_DOMAIN + 2
    assert domain_nodes(domain, 1.0) == []
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    try:
        squatter = rclpy.create_node('squatter', context=context)
        assert '/squatter' in domain_nodes(domain, 5.0)
        squatter.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def as_a_terminal_starts_it():
    """
    Run in the child before exec: SIGINT handled as in a terminal's foreground job.

    A test session started in the background by a script (``stress_tests.sh &``, a CI runner)
    ignores SIGINT, as POSIX has it for background jobs of a non-interactive shell, and a
    child inherits an ignored signal across exec: ``amb run`` then never saw the Ctrl-C and
    ran on for its 60 s (the intermittent failure of this test in full-suite runs).
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def amb_run(tmp_path, domain, *extra):
    """Start ``amb run`` as a terminal would: its own session (process group), SIGINT live."""
    amb = [sys.executable, '-m', 'amb_ros.tools.cli']
    return subprocess.Popen(amb + ['run', 'beam_pid', '--timing', 'realtime', '--duration',
                                   '60', '--no-plot', '--json', '--bag',
                                   str(tmp_path / 'bag'), '--domain', str(domain), *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, preexec_fn=as_a_terminal_starts_it)


def children(pid):
    """Return the PIDs of the direct children of ``pid``."""
    try:
        text = open(f'/proc/{pid}/task/{pid}/children').read()
    except OSError:
        return []
    return [int(c) for c in text.split()]


def alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie is dead
        return open(f'/proc/{pid}/stat').read().split(')')[-1].split()[0] != 'Z'
    except OSError:
        return False


def params_of(pid):
    argv = open(f'/proc/{pid}/cmdline').read().split('\0')
    return Path(argv[argv.index('--params-file') + 1])


def end_run(process, pids):
    """End ``amb run`` and every node it started (``pids``, and its children now) by PID."""
    for pid in children(process.pid) + list(pids):
        if alive(pid):
            os.kill(pid, signal.SIGKILL)
    if process.poll() is None:
        process.kill()


def wait_nodes(process, domain, timeout=150.0):
    """Wait until the five nodes of ``amb run`` are in the graph; return their PIDs."""
    # spawned once amb run's own domain check is over (a probe of ours would make it busy)
    assert wait_for(lambda: len(children(process.pid)) == len(START_ORDER), timeout), \
        process.poll()
    names = graph_names(domain, START_ORDER, timeout)
    assert set(START_ORDER) <= names, (sorted(names), process.poll())
    pids = children(process.pid)
    assert len(pids) == len(START_ORDER), pids
    return pids


@pytest.mark.network
def test_ctrl_c_of_amb_run_stops_the_nodes_in_order_and_still_reports(tmp_path):
    domain = BASE_DOMAIN + 3
    process = amb_run(tmp_path, domain)
    pids = []
    try:
        pids = wait_nodes(process, domain)
        group = os.getpgid(process.pid)
        assert all(os.getpgid(pid) != group for pid in pids), 'the nodes share the terminal group'
        time.sleep(2.0)
        os.killpg(group, signal.SIGINT)  # what the terminal does on Ctrl-C
        out, err = process.communicate(timeout=60)
    finally:
        end_run(process, pids)
    assert 'Traceback' not in err and 'KeyboardInterrupt' not in err, err[-3000:]
    assert process.returncode == 130, err[-3000:]
    metrics = json.loads(out.strip().splitlines()[-1])
    assert metrics['messages_per_topic']
    assert not any(alive(pid) for pid in pids)


@pytest.mark.network
def test_kill_9_of_amb_run_takes_its_nodes_and_params_file_with_it(tmp_path):
    domain = BASE_DOMAIN + 4
    process = amb_run(tmp_path, domain)
    pids = []
    try:
        pids = wait_nodes(process, domain)
        params = params_of(pids[0])
        assert params.is_file()
        process.kill()
        process.wait(10)
        assert wait_for(lambda: not any(alive(pid) for pid in pids), 15.0), \
            [pid for pid in pids if alive(pid)]
        assert not params.exists()
        assert (tmp_path / 'bag' / 'metadata.yaml').is_file()  # the recorder closed its bag
    finally:
        end_run(process, pids)
