"""Shared fixtures: scenario runs are cached per session (they are the slow part)."""

import functools

import pytest

from amb_ros.core.scenario import Scenario
from amb_ros.core.simulation import simulate


@pytest.fixture(scope='session', autouse=True)
def compiled_kernels():
    """Compile (or load) the core's kernels once, before any test starts a node."""
    from amb_ros.core.warmup import compile_kernels
    compile_kernels()


@functools.lru_cache(maxsize=None)
def _run(name, duration, overrides):
    scenario = Scenario.load(name).override(list(overrides))
    return simulate(scenario, duration)


@pytest.fixture(scope='session')
def run_scenario():
    """Run a scenario (name, duration=None, *overrides), cached per session."""
    def run(name, duration=None, *overrides):
        return _run(name, duration, tuple(overrides))
    return run
