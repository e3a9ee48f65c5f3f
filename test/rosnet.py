"""Helpers of the tests that start ROS processes: isolation, bounded waits, PIDs ended."""

import os
import signal
import subprocess
import time
from pathlib import Path

from amb_ros.core.scenario import Scenario
from amb_ros.tools.domains import reserve_block
from amb_ros.tools.transports import DEFAULT_TRANSPORT
from amb_ros.tools.launcher import (executable, isolated_env, params_file, START_ORDER, stop,
                                    STOP_ORDER)

#: This session's block of 5 ROS domains: safe ones (no DDS port in the ephemeral range),
#: reserved for the session's life, so concurrent sessions and ``amb run`` never share one.
BASE_DOMAIN, _RESERVED = reserve_block(5, start=os.getpid())


def isolate():
    """Give this test session its own ROS domain, discovery on localhost only."""
    os.environ['ROS_DOMAIN_ID'] = str(BASE_DOMAIN)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'


class Network:
    """The five nodes of a scenario as processes; every one ended by PID on ``close``."""

    def __init__(self, tmp, name, overrides=(), timing='lockstep', duration=0.0, domain=1,
                 transport=DEFAULT_TRANSPORT, composed=()):
        self.domain = BASE_DOMAIN + domain
        self.composed = tuple(composed)  # these nodes share one ``container`` process
        self.env = isolated_env(self.domain, transport)
        self.scenario = Scenario.load(name).override(list(overrides)).validate()
        self.bag = Path(tmp) / 'bag'
        self.params = params_file(self.scenario, timing, duration, self.bag, 'mcap')
        self.recorder_ends = timing == 'lockstep' and duration > 0.0
        self.logs = Path(tmp)
        self.processes = {}
        try:
            for node in START_ORDER:
                self.start(node)
        except BaseException:
            self.close()
            raise

    def start(self, node):
        """Start ``node`` with the run's params file (the container, for a composed node)."""
        if node in self.composed:
            if node in self.processes:  # the container of an earlier one holds it
                return self.processes[node]
            names, command = self.composed, executable('container') + list(self.composed)
        else:
            names, command = (node,), executable(node)
        log = open(self.logs / f'{self.log_name(node)}.log', 'a')
        process = subprocess.Popen(command + ['--ros-args', '--params-file', str(self.params)],
                                   stdout=log, stderr=subprocess.STDOUT, env=self.env)
        self.processes.update(dict.fromkeys(names, process))
        return process

    def log_name(self, node):
        """Name of the log of ``node``'s process (``container`` for a composed node)."""
        return 'container' if node in self.composed else node

    def kill(self, node):
        process = self.processes[node]
        process.send_signal(signal.SIGKILL)
        process.wait(5)

    def wait_run(self, timeout, spin=None):
        """
        Wait until the run is over; return the exit code of the node that ended it (or None).

        A lockstep run with a duration is ended by its recorder once it has every sample (the
        plant holds its writers until then); otherwise the plant ends it after its samples.
        ``spin`` (an in-process peer's) runs between the looks instead of a sleep.
        """
        ender = self.processes['recorder' if self.recorder_ends else 'plant']
        deadline = time.monotonic() + timeout
        while ender.poll() is None and time.monotonic() < deadline:
            if self.processes['plant'].poll() not in (None, 0):
                return self.processes['plant'].poll()  # the plant timed out or failed
            if spin is None:
                time.sleep(0.05)
            else:
                spin()
        return ender.poll()

    def close(self):
        codes = {n: stop(self.processes[n]) for n in STOP_ORDER if n in self.processes}
        self.params.unlink(missing_ok=True)
        return codes

    def log(self, node):
        return (self.logs / f'{self.log_name(node)}.log').read_text()


def wait_for(predicate, timeout, step=0.05, spin=None):
    """Poll ``predicate`` (spinning ``spin`` if given) until true or ``timeout`` [s]."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if spin is not None:
            spin()
        if predicate():
            return True
        time.sleep(0 if spin else step)
    return False
