"""
The ``amb`` command: sim, run, analyze, param, scenarios, bench, sensitivity, sweep.

Errors in the user's input (a scenario, a bag, a parameter) print one line and exit with 2;
nothing prints a traceback for them.
"""

import argparse
import json
import os
import sys
import time
from pathlib import Path

from .. import __version__
from ..core.bag.errors import BagError
from ..core.params import ParameterError
from .transports import DEFAULT_TRANSPORT, TRANSPORTS


def _fail(command, message):
    print(f'amb {command}: error: {message}', file=sys.stderr)
    return 2


def positive_seconds(text):
    """Parse a duration [s] that must be a positive finite number (argparse type)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected a number of seconds, got {text!r}')
    if not 0.0 < value < float('inf'):
        raise argparse.ArgumentTypeError(f'must be a positive number of seconds, got {text}')
    return value


SECTIONS = ('messages_per_topic', 'rate_per_topic_hz', 'skipped', 'bag', 'unavailable')


def flatten(metrics):
    """One level of ``analyze``'s metrics: ``rms_error.y``; the per-topic sections left out."""
    flat = {}
    for key, value in metrics.items():
        if key in SECTIONS:
            continue
        if isinstance(value, dict):
            for sub, v in value.items():
                flat[f'{key}.{sub}'] = v
        else:
            flat[key] = value
    return flat


def _format(value):
    if value is None:
        return '-'
    if isinstance(value, float):
        return f'{value:.4g}'
    return str(value)


def print_table(results, out=sys.stdout, names=None):
    """
    Print metrics of several bags side by side (one column per bag, or per ``names``).

    A metric that could not be computed shows ``n/a``; the reasons follow the table, one line
    per bag and metric.
    """
    flats = [flatten(r) for r in results]
    keys = []
    for flat in flats:
        keys.extend(k for k in flat if k not in keys)
    names = names or [Path(r['bag']).name for r in results]
    width = max(len(k) for k in keys) + 2
    cols = [max(12, len(n) + 2) for n in names]
    print(''.ljust(width) + ''.join(n.rjust(c) for n, c in zip(names, cols)), file=out)
    for key in keys:
        cells = []
        for flat, result, c in zip(flats, results, cols):
            value = flat.get(key)
            missing = value is None and key in (result.get('unavailable') or {})
            cells.append(('n/a' if missing else _format(value)).rjust(c))
        print(key.ljust(width) + ''.join(cells), file=out)
    for name, result in zip(names, results):
        for key, why in (result.get('unavailable') or {}).items():
            print(f'n/a {key} ({name}): {why}', file=out)


def rig_overrides(items):
    """
    Parse ``rig.<name>:=value`` options into rig constants.

    Raises
    ------
    ParameterError
        For an item of another form.

    """
    if not items:
        return {}
    from ..core.scenario import parse_value
    rig = {}
    for item in items:
        key, sep, value = item.partition(':=')
        if not sep or not key.startswith('rig.') or key.count('.') != 1 or key == 'rig.':
            raise ParameterError(f'override {item!r} is not of the form rig.<name>:=value')
        rig[key[4:]] = parse_value(value)
    return rig


def cmd_scenarios(args):
    from ..core.scenario import list_scenarios
    for name, description in list_scenarios():
        print(f'{name:32s} {description}')
    return 0


def _default_bag(name):
    return Path('runs') / f'{name}_{time.strftime("%Y%m%d-%H%M%S")}'


def sim_metadata(scenario, overrides, events=()):
    """Return the custom data of an ``amb sim`` run: supply limit, rig, overrides, events."""
    return {'v_max': scenario.plant_options().v_max, 'rig': scenario.rig('plant'),
            'overrides': list(overrides), 'events': [[float(t), a] for t, a in events]}


def run_metrics(run, metadata):
    """Metrics of a run in process (``amb sim --no-bag``): ``analyze`` with its custom data."""
    from ..core.metrics import analyze
    run.custom.update(metadata)
    metrics = analyze(run)
    metrics['bag'] = None
    return metrics


def cmd_sim(args):
    from ..core.scenario import Scenario
    from ..core.simulation import simulate
    try:
        scenario = Scenario.load(args.scenario).override(args.param)
        scenario.validate()
        events = [tuple(pair) for pair in args.at]
        start = time.perf_counter()
        run = simulate(scenario, args.duration, events)
        elapsed = time.perf_counter() - start
    except (ParameterError, ValueError) as err:
        return _fail('sim', err)
    simulated = len(run['stamp_ns']) / run.rate_hz
    print(f'simulated {simulated:.3g} s of {scenario.name} in {elapsed:.3g} s '
          f'(real-time factor {simulated / elapsed:.3g})', file=sys.stderr)
    metadata = sim_metadata(scenario, args.param, args.at)
    if args.no_bag:  # the metrics of the recording itself
        metrics = run_metrics(run, metadata)
        if args.json:
            print(json.dumps(metrics))
        else:
            print_table([metrics], names=[scenario.name])
        return 0
    from ..core.bag.writer import write_run
    bag = Path(args.bag) if args.bag else _default_bag(scenario.name)
    try:
        data = write_run(run, bag, args.storage, metadata)
    except ValueError as err:
        return _fail('sim', err)
    return report(bag, scenario.name, args, data)


def report(bag, title, args, data=None):
    """
    Print the metrics of a new bag (table or JSON) and write its report beside it.

    ``data`` is the recording as written (``writer.write_run``); without it the bag is read.
    """
    from ..core.metrics import analyze
    if data is None:
        from ..core.bag.reader import read_bag
        data = read_bag(bag)
    metrics = analyze(data)
    if args.json:
        print(json.dumps(metrics))
    else:
        print_table([metrics])
    if args.no_plot:
        print(f'bag: {bag}', file=sys.stderr)
    else:
        from .report import report_pages
        pages = report_pages(data, bag.parent / f'{bag.name}_report', title)
        print(f'bag: {bag}\nreport: {", ".join(str(p) for p in pages)}', file=sys.stderr)
    return 0


def cmd_analyze(args):
    from ..core.bag.reader import read_bag
    from ..core.metrics import analyze
    rig = rig_overrides(args.param)
    results, datasets = [], []
    for path in args.bags:
        try:
            data = read_bag(path)
        except BagError as err:
            return _fail('analyze', err)
        try:
            result = analyze(data, args.model, rig)
        except (ParameterError, ValueError) as err:
            return _fail('analyze', f'{path}: {err}')
        if 'error' in result:
            return _fail('analyze', '; '.join([f'{path}: {result["error"]}'] + data.skipped))
        if data.skipped:
            print(f'amb analyze: {path}: skipped {"; ".join(data.skipped)}', file=sys.stderr)
        results.append(result)
        datasets.append(data)
    if args.json:
        for r in results:
            print(json.dumps(r))
    else:
        print_table(results)
    if args.csv:
        from .export import export_csv
        for data in datasets:
            folder = Path(args.csv) / Path(data.path).name if len(datasets) > 1 else args.csv
            export_csv(data, folder)
    if args.plot:
        from .report import comparison_pages, report_pages
        for data in datasets:
            pages = report_pages(data, Path(f'{data.path}_report'), model=args.model, rig=rig)
            print(f'report: {", ".join(str(p) for p in pages)}', file=sys.stderr)
        if len(datasets) > 1:
            page = comparison_pages(datasets, Path(f'{datasets[0].path}_report'))
            print(f'report: {page}', file=sys.stderr)
    return 0


def cmd_info(args):
    from .info import main as info_main
    return info_main(args)


def cmd_bench(args):
    from .bench import main as bench_main
    return bench_main(args)


def cmd_run(args):
    from .launcher import run_network
    try:
        return run_network(args)
    except (ParameterError, ValueError, BagError) as err:
        return _fail('run', err)


def cmd_replay(args):
    from .replay import main as replay_main
    return replay_main(args)


def cmd_recover(args):
    from ..core.bag.recover import recover
    try:
        out, count = recover(args.bag, args.out)
    except (ValueError, OSError) as err:
        return _fail('recover', err)
    print(f'recovered {count} messages into {out}')
    return 0


def cmd_param(args):
    from .param_client import main as param_main
    return param_main(args)


def _metrics_help():
    from ..core.metrics import METRICS
    width = max(len(k) for k in METRICS) + 2
    lines = ['metrics (unit, meaning):']
    lines += [f'  {k.ljust(width)}[{unit}] {text}' if unit else f'  {k.ljust(width)}{text}'
              for k, (unit, text) in METRICS.items()]
    return '\n'.join(lines)


METRICS_EPILOG = '<the metrics table>'


class _MetricsHelp(argparse.RawTextHelpFormatter):
    """Help formatter that writes the metrics table only when the help is printed."""

    def add_text(self, text):
        """Add a text block; the epilog placeholder becomes the metrics table."""
        super().add_text(_metrics_help() if text == METRICS_EPILOG else text)


def build_parser():
    """Build the argument parser of ``amb``."""
    parser = argparse.ArgumentParser(prog='amb', description='amb_ros tools')
    parser.add_argument('--version', action='version', version=f'amb (amb_ros) {__version__}')
    sub = parser.add_subparsers(dest='command', required=True)

    p = sub.add_parser('scenarios', help='list the scenarios')
    p.set_defaults(func=cmd_scenarios)

    for name, func, text in (('sim', cmd_sim, 'closed loop in one process'),
                             ('run', cmd_run, 'every node as its own process')):
        p = sub.add_parser(name, help=text)
        p.add_argument('scenario', nargs='?' if name == 'run' else None,
                       default='baloh_beam_product_sine' if name == 'run' else None,
                       help='scenario name (amb scenarios) or YAML file')
        p.add_argument('--duration', type=positive_seconds, help='run length [s]')
        p.add_argument('--bag', help='bag folder to write (default runs/<scenario>_<time>)')
        p.add_argument('--storage', default='mcap', choices=('mcap', 'sqlite3'),
                       help='rosbag2 storage plugin of the bag (default mcap)')
        p.add_argument('-p', dest='param', action='append', default=[],
                       metavar='NODE.PARAM:=VALUE', help='parameter override')
        p.add_argument('--json', action='store_true', help='print the metrics as JSON')
        p.add_argument('--no-plot', action='store_true', help='skip the plot report')
        if name == 'sim':
            p.add_argument('--no-bag', action='store_true',
                           help='do not record; print the metrics of the run itself')
            p.add_argument('--at', action='append', nargs=2, default=[],
                           metavar=('T', 'node.param:=value'),
                           help='scripted change at rig time T [s], applied at the top of '
                                'that sample as a parameter set on the running node '
                                '(repeatable)')
        else:
            p.add_argument('--timing', choices=('realtime', 'lockstep'),
                           help='plant paced by the wall clock, or waiting for every '
                                'voltage (default: the scenario\'s)')
            p.add_argument('--domain', type=int,
                           help='ROS_DOMAIN_ID (default: a free one); refused only when a '
                                'node with one of the rig\'s own full names runs there '
                                '(another rig); observers and other namespaces are welcome')
            p.add_argument('--compose', action='store_true',
                           help='run the whole rig in one process (container: messages '
                                'between its nodes skip DDS; faster, one failure domain)')
            p.add_argument('--realtime-priority', type=int, default=0, metavar='P',
                           help='run every node on SCHED_FIFO at priority P (1..99; needs '
                                'CAP_SYS_NICE or an rtprio limit; default 0: the normal '
                                'scheduler)')
            p.add_argument('--transport', choices=TRANSPORTS, default=DEFAULT_TRANSPORT,
                           help='DDS transport of every node: UDP on loopback only (default: '
                                'a node restarted after a crash gets the next sample), Fast '
                                'DDS\'s own (shared memory + UDP; cheaper, but a crashed '
                                'node\'s shared-memory port can starve the one started in its '
                                'place for seconds), or shared memory only')
            p.add_argument('--namespace', metavar='NS',
                           help='run the rig as /NS/<node> (-r __ns:=/NS) on its own clock '
                                '(-r /clock:=/NS/clock), beside other rigs on one domain')
        p.set_defaults(func=func)

    p = sub.add_parser('analyze', help='metrics of bags, side by side',
                       description='Metrics of one or more bags (of amb or any other tool), '
                                   'side by side. The rig comes from the bag\'s custom data, '
                                   'else header.frame_id, else the joint names; metrics that '
                                   'need a rig and cannot have one say why.',
                       epilog=METRICS_EPILOG, formatter_class=_MetricsHelp)
    p.add_argument('bags', nargs='+', help='bag folders (mcap or sqlite3)')
    p.add_argument('--json', action='store_true', help='one JSON object per bag')
    p.add_argument('--plot', action='store_true',
                   help='write the report pages to <bag>_report/ (overview, orbit, psd, '
                        'effort; comparison with several bags)')
    p.add_argument('--csv', metavar='DIR', help='export every topic as CSV (units in headers)')
    p.add_argument('--model', help='rig to use instead of the one the bag names')
    p.add_argument('-p', dest='param', action='append', default=[],
                   metavar='rig.NAME:=VALUE', help='rig constant override (repeatable)')
    p.set_defaults(func=cmd_analyze)

    p = sub.add_parser('info', help='what ros2 bag info prints, plus the run\'s custom data')
    p.add_argument('bag', help='bag folder')
    p.add_argument('--json', action='store_true', help='print one JSON object')
    p.set_defaults(func=cmd_info)

    p = sub.add_parser('param', help='parameters of a running node (as ros2 param)')
    p.add_argument('verb', choices=('list', 'get', 'set', 'describe', 'dump', 'load'),
                   help='list names, get/set one, describe one or more, dump all as YAML, '
                        'load a params file')
    p.add_argument('node', help='node name, e.g. /controller or /rig1/plant')
    p.add_argument('name', nargs='?', help='parameter name (load: the params file)')
    p.add_argument('value', nargs='*',
                   help='new value (set), in ros2 param set syntax; describe: more names')
    p.add_argument('--timeout', type=float, default=5.0,
                   help='seconds to wait for the node and each answer')
    p.set_defaults(func=cmd_param)

    p = sub.add_parser('replay', help='run a bag\'s measurements through another law')
    p.add_argument('bag', help='bag folder with sensors and voltage')
    p.add_argument('--law', required=True, help='law to replay (docs/rigs_and_laws.md lists them)')
    p.add_argument('--out', help='new bag folder (default <bag>_replay_<law>)')
    p.add_argument('-p', dest='param', action='append', default=[],
                   metavar='NODE.PARAM:=VALUE',
                   help='parameter override, on top of the scenario and the overrides the '
                        'bag recorded')
    p.set_defaults(func=cmd_replay)

    p = sub.add_parser('recover', help='rebuild a killed mcap recording into a bag')
    p.add_argument('bag', help='folder of the killed recording (mcap file, no metadata)')
    p.add_argument('--out', help='new bag folder (default <bag>_recovered)')
    p.set_defaults(func=cmd_recover)

    p = sub.add_parser('bench', help='performance benchmarks (ratios side by side)')
    p.add_argument('--quick', action='store_true', help='shorter runs')
    p.add_argument('--only', action='append', default=[],
                   help='sections: sim, laws, bag, analyze, network (default: these); '
                        'levitate, soak, worst, sweep')
    p.set_defaults(func=cmd_bench)
    from .sensitivity import add_parser as add_sensitivity
    add_sensitivity(sub)
    from .sweep.command import add_parser as add_sweep
    add_sweep(sub)
    return parser


#: Commands that run the compiled kernels (the first run compiles them, about a minute).
COMPILING = ('sim', 'run', 'sweep', 'sensitivity', 'replay')


def announce_compile(command, out=sys.stderr):
    """Say so before a command whose kernels compile on this first run (nothing is cached)."""
    if command not in COMPILING:
        return False
    from ..core import jit
    if not jit.cache_is_cold():
        return False
    print('amb: compiling the kernels, once (about a minute on two cores); later runs load '
          'them from the cache', file=out, flush=True)
    return True


def main(argv=None):
    """Entry point of ``amb``."""
    args = build_parser().parse_args(argv)
    announce_compile(args.command)
    try:
        code = args.func(args)
        sys.stdout.flush()  # a reader gone shows here, inside the try, not at exit
        return code
    except (ParameterError, BagError) as err:  # bad input anywhere: one line, no traceback
        return _fail(args.command, err)
    except BrokenPipeError:  # the reader went away (amb sim --json | head): no traceback
        # Python's recipe: stdout to devnull, so the flush at exit finds no broken pipe either
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1


if __name__ == '__main__':
    sys.exit(main())
