"""
``amb bench``: the commands as a user times them, beside the loop and the disk they run on.

- ``sim`` (``bench_command``): the whole ``amb sim`` process, timed from outside as
  ``/usr/bin/time`` would (wall clock around the process). The end-to-end real-time factor of
  a scenario is ``6 s / (wall(6.05 s run) - wall(0.05 s run))``, the 0.05 s run the best of
  two, so the start-up cancels; it is printed beside the in-loop factor of the same scenario
  (``simulate`` alone, in process) and the start-up itself (the best 0.05 s run), without the
  bag and with the bag and the report. The runs of one scenario are interleaved (0.05, 6.05,
  0.05 without the bag, then with it), so a shared machine slows both alike.
- ``analyze`` (``bench_read``): ``amb analyze`` of a 10 s, 10 kHz bag of ``beam_pid`` in
  messages per second, against reading the same bytes from disk (the page cache: the limit)
  and the record-by-record walk of the mcap file that the reader used before (``record_walk``,
  the walk alone, its decoding not counted); and the whole command's wall time.
"""

import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SCENARIOS = ('baloh_beam_product_sine', 'tsiotras_zero_bias_clf', 'queiroz_disk_backstepping')
SHORT, LONG = 0.05, 6.05  # run lengths of the end-to-end factor [s]


def command_wall(words, cwd):
    """
    Wall time of one ``amb`` command in a new process [s] (raises if it fails).

    Parameters
    ----------
    words : list of str
        Arguments after ``amb``.
    cwd : str or Path
        Working folder (the default bag folder ``runs/`` lands there).

    """
    start = time.perf_counter()
    out = subprocess.run([sys.executable, '-m', 'amb_ros.tools.cli', *words], cwd=cwd,
                         capture_output=True, text=True)
    wall = time.perf_counter() - start
    if out.returncode:
        raise RuntimeError(f'amb {" ".join(words)} failed: {out.stderr.strip()[-300:]}')
    return wall


def _sim(name, duration, bag, tmp, tag):
    words = ['sim', name, '--duration', str(duration)]
    words += ['--bag', str(Path(tmp) / tag)] if bag else ['--no-bag']
    return command_wall(words, tmp)


def end_to_end(name, bag, tmp, long=LONG):
    """
    Start-up and end-to-end real-time factor of ``amb sim`` of one scenario.

    Returns
    -------
    startup : float
        Wall time of the best of two 0.05 s runs [s].
    factor : float
        ``(long - 0.05) / (wall(long) - startup)``.

    """
    tag = f'{name}_{"bag" if bag else "nobag"}'
    first = _sim(name, SHORT, bag, tmp, tag + '_a')
    wall = _sim(name, long, bag, tmp, tag + '_long')
    startup = min(first, _sim(name, SHORT, bag, tmp, tag + '_b'))
    return startup, (long - SHORT) / max(wall - startup, 1e-9)


def in_loop(name, duration):
    """Real-time factor of ``simulate`` alone (in process, kernels loaded) [-]."""
    from ..core.scenario import Scenario
    from ..core.simulation import simulate
    simulate(Scenario.load(name), 0.01)
    start = time.perf_counter()
    simulate(Scenario.load(name), duration)
    return duration / (time.perf_counter() - start)


def bench_command(quick):
    """Print the start-up and end-to-end factor of ``amb sim`` beside the in-loop factor."""
    long = 2.05 if quick else LONG
    print(f'\n## amb sim as a user times it ({long - SHORT:g} s / (wall({long:g} s run) - '
          f'wall(best {SHORT:g} s run)), whole processes; bars: end to end >= 40 without / '
          '>= 10 with the bag and report; start-up of beam_pid <= 1.5 s / <= 4 s)')
    print(f'{"scenario":28s} {"in loop":>8s} {"no bag":>7s} {"/ loop":>7s} {"bag+rep":>8s} '
          f'{"/ loop":>7s} {"start no bag":>13s} {"start bag":>10s}')
    with tempfile.TemporaryDirectory() as tmp:
        for name in SCENARIOS:
            loop = in_loop(name, long - SHORT)
            start_n, plain = end_to_end(name, False, tmp, long)
            start_b, full = end_to_end(name, True, tmp, long)
            print(f'{name:28s} {loop:8.1f} {plain:7.1f} {plain / loop:7.2f} {full:8.1f} '
                  f'{full / loop:7.2f} {start_n:12.2f}s {start_b:9.2f}s')
        walls = {bag: min(_sim('beam_pid', SHORT, bag, tmp, f'beam_pid_{bag}_{k}')
                          for k in range(2)) for bag in (False, True)}
    print(f'start-up of amb sim beam_pid --duration {SHORT:g}: --no-bag {walls[False]:.2f} s '
          f'(bar 1.5 s), with the bag and report {walls[True]:.2f} s (bar 4 s)')


_HEAD = struct.Struct('<BQ')
_MSG = struct.Struct('<HIQ')


def record_walk(data):
    """
    Walk an uncompressed mcap file record by record in Python (the reader's former path).

    Returns
    -------
    list of (int, int, memoryview)
        ``(channel id, log time [ns], serialized message)`` per message.

    """
    view, messages = memoryview(data), []

    def visit(pos, end):
        while pos + 9 <= end:
            opcode, length = _HEAD.unpack_from(view, pos)
            lo, hi = pos + 9, pos + 9 + length
            if hi > end:
                return
            if opcode == 0x05:
                cid, _, log_time = _MSG.unpack_from(view, lo)
                messages.append((cid, log_time, view[lo + 22:hi]))
            elif opcode == 0x06:
                size = struct.unpack_from('<I', view, lo + 28)[0]
                start = lo + 32 + size
                visit(start + 8, start + 8 + struct.unpack_from('<Q', view, start)[0])
            pos = hi

    visit(8, len(data))
    return messages


def _best(func, repeats=3):
    best = float('inf')
    for _ in range(repeats):
        start = time.perf_counter()
        func()
        best = min(best, time.perf_counter() - start)
    return best


def bench_read(seconds):
    """Print ``amb analyze`` throughput against the disk and the former record walk."""
    from ..core.bag.mcap_chunks import read_mcap
    from ..core.bag.reader import read_bag
    from ..core.bag.writer import write_recording
    from ..core.metrics import analyze
    from ..core.scenario import Scenario
    from ..core.simulation import simulate
    with tempfile.TemporaryDirectory() as tmp:
        bag = write_recording(simulate(Scenario.load('beam_pid'), seconds), Path(tmp) / 'bag')
        files = sorted(bag.glob('*.mcap'))
        count = sum(read_bag(bag).counts.values())
        size = sum(f.stat().st_size for f in files)
        t_disk = _best(lambda: [f.read_bytes() for f in files])
        t_walk = _best(lambda: [record_walk(f.read_bytes()) for f in files])
        t_table = _best(lambda: [read_mcap(f.read_bytes()) for f in files])
        t_read = _best(lambda: read_bag(bag))
        t_all = _best(lambda: analyze(read_bag(bag)))
        wall = min(command_wall(['analyze', str(bag)], tmp) for _ in range(2))
    print(f'\n## amb analyze of {seconds:g} s of beam_pid at 10 kHz ({count} messages, '
          f'{size / 2**20:.0f} MiB; bar: the command <= 2 s for 10 s)')
    print(f'{"step":44s} {"time":>8s} {"msg/s":>12s} {"/ disk":>7s}')
    for label, t in (('read the bytes (page cache): the limit', t_disk),
                     ('former record-by-record walk (walk alone)', t_walk),
                     ('chunk decoder: message table', t_table),
                     ('read_bag (table + decode)', t_read),
                     ('read_bag + metrics', t_all),
                     ('amb analyze, whole process', wall)):
        print(f'{label:44s} {t:7.3f}s {count / t:12.0f} {t / t_disk:7.1f}')
    print(f'read_bag is {t_walk / t_read:.1f}x faster than the former walk alone')
