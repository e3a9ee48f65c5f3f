"""
Run a sweep's points on Dask distributed.

The workers are a ``LocalCluster``'s processes, or those of a running scheduler
(``--scheduler tcp://host:8786``).

The points go out in batches (``batch_size``), so that the scheduler's cost per task
(about a millisecond) stays small against the runs of a batch; each finished row is written
to ``points.jsonl`` at once, so a killed sweep keeps it. When the kernel cache is empty, the
kernels are compiled once in this process before a local cluster starts, so its workers load
the cache instead of compiling side by side.
"""

import logging
import math
import sys
import time

from .point import run_batch

#: Batches per worker a sweep is cut into (more: finer progress and resume, more overhead).
BATCHES_PER_WORKER = 16
MAX_BATCH = 32
#: Worker settings of a local cluster. A worker samples its task thread's stack every 10 ms
#: for its dashboard profile, which took the GIL from the runs: a point cost 1.44x what it
#: costs in a plain loop, 0.95-1.08x without (``amb bench --only sweep``). The event loop's
#: health check every 20 ms is slowed to 0.5 s for the same reason.
WORKER_CONFIG = {'distributed.worker.profile.enabled': False,
                 'distributed.admin.tick.interval': '500ms'}


def quiet_worker(dask_worker):
    """Stop a running worker's stack sampling (a cluster started elsewhere; ``client.run``)."""
    for name in ('profile', 'profile-cycle'):
        callback = dask_worker.periodic_callbacks.pop(name, None)
        if callback is not None:
            callback.stop()


def batch_size(points, workers):
    """Points per task: ``points / (workers * BATCHES_PER_WORKER)``, 1 to ``MAX_BATCH``."""
    return max(1, min(MAX_BATCH, math.ceil(points / (max(1, workers) * BATCHES_PER_WORKER))))


def batches(todo, size):
    """Cut ``[(index, overrides)]`` into lists of ``size``."""
    return [todo[k:k + size] for k in range(0, len(todo), size)]


class Progress:
    """
    One progress line on stderr: points done, failed, and the time left.

    Quiet when ``enabled`` is False (``--json``).
    """

    def __init__(self, total, done=0, enabled=True, out=sys.stderr):
        self.total, self.done, self.failed = total, done, 0
        self.start_done = done
        self.enabled, self.out = enabled, out
        self.start = time.monotonic()

    def add(self, row):
        """Count one finished row and redraw the line."""
        self.done += 1
        self.failed += row['status'] != 'ok'
        if self.enabled:
            self.out.write('\r' + self.line())
            self.out.flush()

    def line(self):
        """Return the progress text: ``points 120/400, 3 not ok, ~12 s left``."""
        ran = self.done - self.start_done
        elapsed = time.monotonic() - self.start
        left = elapsed / ran * (self.total - self.done) if ran else float('nan')
        eta = f'~{left:.0f} s left' if math.isfinite(left) else 'estimating'
        return f'points {self.done}/{self.total}, {self.failed} not ok, {eta}   '

    def finish(self):
        """End the line."""
        if self.enabled:
            self.out.write('\n')
            self.out.flush()


def connect(workers=None, scheduler=None):
    """
    Connect a Dask client to ``scheduler`` (an address) or to a new ``LocalCluster``.

    Parameters
    ----------
    workers : int, optional
        Worker processes of the local cluster, one thread each (default: the cores).
    scheduler : str, optional
        Address of a running scheduler (``tcp://10.0.0.5:8786``).

    Returns
    -------
    (Client, int)
        The client and the number of workers it has.

    """
    import os
    import dask
    from dask.distributed import Client, LocalCluster
    if scheduler:
        client = Client(scheduler, timeout='10s')
        client.wait_for_workers(1, timeout=30)
        client.run(quiet_worker)
        return client, len(client.scheduler_info()['workers'])
    from ...core.jit import cache_is_cold
    if cache_is_cold():  # compile once here, so the workers load the cache, not all compile
        from ...core.warmup import compile_kernels
        compile_kernels()
    count = workers or os.cpu_count() or 1
    with dask.config.set(WORKER_CONFIG):  # the nannies hand it to their workers
        cluster = LocalCluster(n_workers=count, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.ERROR)
    return Client(cluster), count


def run_points(client, workers, job, todo, on_row):
    """
    Run ``todo`` (``[(index, overrides)]``) on the client's workers in batches.

    ``on_row(row)`` is called in this process for every finished row, in the order they
    finish.
    """
    from dask.distributed import as_completed
    if not todo:
        return
    size = batch_size(len(todo), workers)
    work = batches(todo, size)  # the job (the scenario's content, ~1 kB) goes with each
    futures = client.map(run_batch, [job] * len(work), work, pure=False)
    for future in as_completed(futures):
        for row in future.result():
            on_row(row)
        future.release()


def close(client):
    """Close the client and a local cluster it started."""
    cluster = client.cluster
    client.close()
    if cluster is not None:
        cluster.close()
