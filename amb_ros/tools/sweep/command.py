"""
``amb sweep SCENARIO``: a grid or a Monte Carlo of in-process runs on Dask, into one table.

Each point is an ``amb sim --no-bag`` run with the point's ``-p`` overrides, on a worker of a
``LocalCluster`` (``--workers N``) or of a running scheduler (``--scheduler ADDRESS``). The
rows go to ``DIR/points.jsonl`` as they finish and, at the end, to ``DIR/results.parquet``
and ``DIR/results.csv``; ``DIR/sweep.yaml`` says what was run, so ``amb sweep --resume DIR``
finishes an interrupted sweep without rerunning a finished point.
"""

import json
import sys
import time
from pathlib import Path

from ...core.params import ParameterError
from ..cli import positive_seconds
from . import axes as ax
from .point import Job, STATUSES
from .store import plain, read_rows, read_spec, RowLog, SWEEP_FILE, write_spec, write_tables


def _fail(message):
    print(f'amb sweep: error: {message}', file=sys.stderr)
    return 2


def new_spec(args):
    """Build and check the sweep that the options describe (a ParameterError if invalid)."""
    from ...core.scenario import Scenario
    if not args.scenario:
        raise ParameterError('give a SCENARIO, or --resume DIR')
    scenario = Scenario.load(args.scenario)
    if args.monte_carlo is not None:
        if args.grid or args.range:
            raise ParameterError('--monte-carlo draws its points: no --grid or --range with it')
        if args.monte_carlo < 1:
            raise ParameterError(f'--monte-carlo {args.monte_carlo}: at least one run')
        fixed = scenario.override(args.param)  # nominal values include the -p overrides
        axes = ([ax.parse_vary(t, fixed) for t in args.vary]
                + [ax.parse_normal(t, fixed) for t in args.normal])
        if not axes:
            raise ParameterError('--monte-carlo needs at least one --vary or --normal')
        plan = ax.Plan(axes, list(args.param), args.monte_carlo, args.seed)
    else:
        if args.vary or args.normal:
            raise ParameterError('--vary and --normal belong to --monte-carlo N')
        axes = ([ax.parse_grid(t) for t in args.grid]
                + [ax.integral(ax.parse_range(t), scenario) for t in args.range])
        if not axes:
            raise ParameterError('give at least one --grid or --range (or --monte-carlo N)')
        plan = ax.Plan(axes, list(args.param))
    names = [a.name for a in axes]
    if len(set(names)) != len(names):
        raise ParameterError(f'a parameter is varied twice: {", ".join(names)}')
    if not 0.0 <= args.saturation_limit <= 1.0:
        raise ParameterError(f'--saturation-limit {args.saturation_limit:g} is not in [0, 1]')
    ax.check(scenario.name, scenario.data, plan)
    return {'scenario': scenario.name, 'data': scenario.data, 'plan': plan,
            'duration': args.duration, 'saturation_limit': args.saturation_limit,
            'sensitivity': ('measured' if args.measured else 'theory') if args.sensitivity
            else '', 'bags': bool(args.bags), 'created': time.strftime('%Y-%m-%d %H:%M:%S')}


def main(args):
    """Run ``amb sweep`` (see ``add_parser``); return the exit code."""
    try:
        if args.measured and not args.sensitivity:
            raise ParameterError('--measured belongs to --sensitivity')
        if args.workers is not None and (args.workers < 1 or args.scheduler):
            raise ParameterError('--workers N needs N >= 1 and no --scheduler')
        if args.resume_dir:
            if args.scenario or args.grid or args.range or args.monte_carlo is not None:
                raise ParameterError('--resume DIR takes no scenario or axes: the sweep is in '
                                     'DIR/sweep.yaml')
            folder = Path(args.resume_dir)
            spec = read_spec(folder)
        else:
            spec = new_spec(args)
            folder = Path(args.out) if args.out else Path('sweeps') / (
                f'{spec["scenario"]}_{time.strftime("%Y%m%d-%H%M%S")}')
            if (folder / SWEEP_FILE).exists():
                raise ParameterError(f'{folder} holds a sweep already; finish it with '
                                     f'--resume {folder}, or give another --out')
            write_spec(folder, spec)
    except (ParameterError, ValueError) as err:
        return _fail(err)
    return run(spec, folder, args)


def run(spec, folder, args, quiet=False):
    """
    Run the points of ``spec`` that ``folder`` lacks; write the tables; return 0.

    ``quiet``: no progress line and no summary (the bench).
    """
    from . import runner
    plan = spec['plan']
    points = plan.points()
    rows = read_rows(folder)
    rows = {i: r for i, r in rows.items() if i < len(points)}
    todo = [(i, ax.overrides(plan, p)) for i, p in enumerate(points) if i not in rows]
    quiet = quiet or args.json
    if rows and not quiet:
        print(f'resuming {folder}: {len(rows)} of {len(points)} points done, '
              f'{len(todo)} to run', file=sys.stderr)
    job = Job(spec['scenario'], spec['data'], spec['duration'], spec['saturation_limit'],
              spec['sensitivity'], str(folder / 'bags') if spec['bags'] else '')
    progress = runner.Progress(len(points), len(rows), enabled=not quiet)
    log = RowLog(folder)
    seed = plan.seed if plan.samples else None

    def finished(row):
        row = {**points[row['point']], 'seed': seed, **row}
        rows[row['point']] = row
        log.add(row)
        progress.add(row)

    client = None
    try:
        if todo:
            client, workers = runner.connect(args.workers, args.scheduler)
            runner.run_points(client, workers, job, todo, finished)
    except OSError as err:  # no scheduler at that address
        return _fail(f'Dask: {err}')
    except KeyboardInterrupt:
        print(f'\namb sweep: interrupted with {len(rows)} of {len(points)} points done; '
              f'finish with amb sweep --resume {folder}', file=sys.stderr)
        return 130
    finally:
        log.close()
        progress.finish()
        if client is not None:
            runner.close(client)
    first = ['point'] + [a.name for a in plan.axes] + ['status', 'reason', 'error']
    parquet, text = write_tables(folder, rows.values(), first)
    ordered = [rows[i] for i in sorted(rows)]
    if args.json:
        for row in ordered:
            print(json.dumps(plain(row)))
    counts = {s: sum(r['status'] == s for r in ordered) for s in STATUSES}
    summary = ', '.join(f'{n} {s}' for s, n in counts.items() if n)
    if plan.samples:
        summary += f' (stable: {counts["ok"] / max(1, len(ordered)):.1%})'
    if not quiet:
        print(f'{len(ordered)} points: {summary}; ran {len(todo)} here\n'
              f'results: {parquet}, {text}', file=sys.stderr)
    if args.plot:
        from .plots import plot_sweep
        pages = plot_sweep(ordered, plan, folder, spec['scenario'])
        print(f'plots: {", ".join(str(p) for p in pages)}', file=sys.stderr)
    return 0


def add_parser(sub):
    """Register ``amb sweep`` on the subcommand parsers ``sub``."""
    p = sub.add_parser('sweep', help='grid or Monte Carlo of in-process runs on Dask, into '
                       'one table (parquet and CSV)', description=__doc__.strip())
    p.add_argument('scenario', nargs='?', help='scenario name (amb scenarios) or YAML file')
    p.add_argument('--duration', type=positive_seconds,
                   help='run length of every point [s] (default the scenario\'s)')
    p.add_argument('--grid', action='append', default=[], metavar='NODE.PARAM=V1,V2,...',
                   help='axis of listed values (repeatable; the sweep is the full product)')
    p.add_argument('--range', action='append', default=[], metavar='NODE.PARAM=LO:HI:N',
                   help='axis of N values from LO to HI, both included (repeatable)')
    p.add_argument('--monte-carlo', type=int, metavar='N', help='N runs with the parameters '
                   'of --vary and --normal drawn at random')
    p.add_argument('--vary', action='append', default=[],
                   metavar='NODE.PARAM=+-P%%|NODE.PARAM=LO:HI',
                   help='uniform around the nominal value, or between two values; '
                        'plant.rig.mass changes the true rig only (the controller keeps the '
                        'nominal: a model error), /**.rig.mass every node')
    p.add_argument('--normal', action='append', default=[], metavar='NODE.PARAM=SIGMA%%',
                   help='normal around the nominal value, relative standard deviation')
    p.add_argument('--seed', type=int, default=0, help='seed of the Monte Carlo draws')
    p.add_argument('-p', dest='param', action='append', default=[],
                   metavar='NODE.PARAM:=VALUE', help='override for every point (as amb sim)')
    p.add_argument('--sensitivity', action='store_true',
                   help='add the ISO 14839-3 peak sensitivity, its frequency and zone per '
                        'DOF (of the linearized loop; measured with --measured)')
    p.add_argument('--measured', action='store_true',
                   help='with --sensitivity: measure it (stepped sine in process, slow)')
    p.add_argument('--saturation-limit', type=float, default=0.2, metavar='F',
                   help='a point with a coil at the supply limit on more than this share of '
                        'the samples is "saturated" (default 0.2)')
    p.add_argument('--workers', type=int, metavar='N',
                   help='worker processes of a local Dask cluster (default: the cores)')
    p.add_argument('--scheduler', metavar='ADDRESS',
                   help='run on an existing Dask cluster, e.g. tcp://10.0.0.5:8786')
    p.add_argument('--out', metavar='DIR', help='sweep folder (default '
                   'sweeps/<scenario>_<time>)')
    p.add_argument('--bags', action='store_true', help='keep each point\'s bag in DIR/bags/')
    p.add_argument('--resume', dest='resume_dir', metavar='DIR',
                   help='finish the sweep in DIR: run only the points it lacks')
    p.add_argument('--plot', action='store_true',
                   help='plots in DIR: the metrics against a 1-D axis, heatmaps of a 2-D '
                        'grid, histograms and CDFs of a Monte Carlo')
    p.add_argument('--json', action='store_true',
                   help='print every row as one JSON object (no progress line)')
    p.set_defaults(func=main)
    return p
