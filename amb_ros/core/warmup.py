"""
Load, or compile once, every kernel the loop nodes and ``amb sim`` call.

A kernel is compiled the first time it is called and then cached on disk (``jit.py``); loading
the cache still takes ~0.5 s. The nodes call ``compile_kernels`` before they join the ROS
graph, so the first sample of a run is as fast as the others (a lockstep plant would otherwise
re-send it) and a signal at start-up is not held up; ``amb run`` calls it once before starting
the nodes, so they load the cache instead of compiling side by side.
"""


def compile_kernels(stretch=True):
    """
    Run one sample of the beam PID scenario through every kernel entry point.

    Parameters
    ----------
    stretch : bool
        Also the compiled loop of ``amb sim`` (the nodes do not need it).

    """
    from .scenario import Scenario
    from .simulation import Loop, simulate
    loop = Loop(Scenario.load('beam_pid'))
    record = loop.step()
    law = loop.controller.law
    law.reset(record['meas'], record['flux'], record['reference'])
    law.compute(0.0, record['meas'], record['flux'], record['reference'])
    if stretch:
        simulate(Scenario.load('beam_pid'), 2.0 / loop.rate_hz)
