"""
The points of a sweep: grid and range axes (their full product) or Monte Carlo samples.

A parameter is named as in ``amb sim -p``: ``NODE.PARAM`` with ``rig.x`` and ``<law>.gain``
nested (``controller.pid.omega``, ``plant.rig.mass``) or ``/**.PARAM`` for every node. A
point is the list of ``NODE.PARAM:=VALUE`` overrides that ``amb sim -p`` takes, so each row of
the table can be rerun by hand. Every value is validated before anything runs, by the same
code that validates ``-p``.
"""

from dataclasses import dataclass, field
import itertools
import math

import numpy as np

from ...core.laws import LAWS
from ...core.params import ParameterError
from ...core.plants import PLANTS, make_plant
from ...core.scenario import ALL_NODES, NODES, parse_value, Scenario
from ...core.simulation import CORE_NODES


@dataclass(frozen=True)
class Axis:
    """
    One varied parameter.

    Attributes
    ----------
    name : str
        ``NODE.PARAM`` as given (the column of the table).
    kind : str
        ``grid`` (listed values), ``range`` (``LO:HI:N``), ``uniform`` (Monte Carlo, between
        two bounds) or ``normal`` (Monte Carlo, relative standard deviation).
    values : tuple
        Grid and range: the values. Uniform: ``(lo, hi)``. Normal: ``(nominal, sigma)``, sigma
        relative (0.05 = 5 %).
    text : str
        The option's text, for ``sweep.yaml`` and messages.

    """

    name: str
    kind: str
    values: tuple
    text: str = ''


@dataclass
class Plan:
    """
    Everything that defines a sweep's points (written to ``sweep.yaml``).

    Attributes
    ----------
    axes : list of Axis
        Varied parameters, in the order given.
    fixed : list of str
        ``-p`` overrides applied to every point, before the point's own.
    samples : int
        Monte Carlo runs (0 for a grid).
    seed : int
        Seed of the Monte Carlo draws (``numpy.random.default_rng``).

    """

    axes: list = field(default_factory=list)
    fixed: list = field(default_factory=list)
    samples: int = 0
    seed: int = 0

    def points(self):
        """
        Return every point as a dict ``NODE.PARAM -> value``, in a fixed order.

        Grid: the full product, the last axis fastest. Monte Carlo: ``samples`` draws, each
        parameter an independent stream of one generator seeded with ``seed`` (axis order).
        """
        if not self.samples:
            names = [a.name for a in self.axes]
            return [dict(zip(names, combo))
                    for combo in itertools.product(*(a.values for a in self.axes))]
        return [dict(zip([a.name for a in self.axes], row)) for row in self.draws().T.tolist()]

    def draws(self):
        """Monte Carlo values, shape (number of axes, samples)."""
        rng = np.random.default_rng(self.seed)
        out = []
        for axis in self.axes:
            if axis.kind == 'uniform':
                out.append(rng.uniform(axis.values[0], axis.values[1], self.samples))
            else:
                nominal, sigma = axis.values
                out.append(nominal * (1.0 + sigma * rng.standard_normal(self.samples)))
        return np.array(out).reshape(len(self.axes), self.samples)


def assignment(name, value):
    """Return the ``-p`` text of one value (a float written to read back bit for bit)."""
    return f'{name}:={format_value(value)}'


def format_value(value):
    """Write a value as ``parse_value`` reads it back exactly (``repr`` of a float)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(format_value(v) for v in value) + ']'
    return str(value)


def overrides(plan, point):
    """Return the ``-p`` list of one point: the fixed overrides, then the point's values."""
    return list(plan.fixed) + [assignment(name, value) for name, value in point.items()]


def _split(option, text):
    name, sep, spec = text.partition('=')
    if not sep or not spec or spec.startswith('='):
        raise ParameterError(f'{option} {text!r} is not of the form NODE.PARAM=...')
    if name.endswith(':'):
        raise ParameterError(f'{option} {text!r}: write NODE.PARAM=..., not :=')
    node, _, rest = name.partition('.')
    if not rest or not all(rest.split('.')):
        raise ParameterError(f'{option} {text!r}: {name!r} is not NODE.PARAM')
    if node not in NODES and node != ALL_NODES:
        raise ParameterError(f'{option} {text!r}: unknown node {node!r}; nodes: '
                             f'{", ".join(NODES)}, {ALL_NODES}')
    return name, spec


def _number(option, text, what):
    try:
        value = float(text)
    except ValueError:
        raise ParameterError(f'{option}: {what} {text!r} is not a number') from None
    if not math.isfinite(value):
        raise ParameterError(f'{option}: {what} {text!r} is not finite')
    return value


def parse_grid(text):
    """``NODE.PARAM=V1,V2,...`` into an Axis (values typed as ``-p`` types them)."""
    name, spec = _split('--grid', text)
    values = tuple(parse_value(v) for v in spec.split(','))
    if any(isinstance(v, str) and not v for v in values):
        raise ParameterError(f'--grid {text!r} has an empty value')
    return Axis(name, 'grid', values, text)


def parse_range(text):
    """``NODE.PARAM=LO:HI:N`` into an Axis of N values from LO to HI, both included."""
    name, spec = _split('--range', text)
    parts = spec.split(':')
    if len(parts) != 3:
        raise ParameterError(f'--range {text!r}: expected LO:HI:N')
    lo, hi = (_number('--range', p, 'bound') for p in parts[:2])
    try:
        count = int(parts[2])
    except ValueError:
        raise ParameterError(f'--range {text!r}: N {parts[2]!r} is not an integer') from None
    if count < 1 or (count == 1 and lo != hi):
        raise ParameterError(f'--range {text!r}: N must be at least 2 (1 when LO equals HI)')
    return Axis(name, 'range', tuple(float(v) for v in np.linspace(lo, hi, count)), text)


def integral(axis, scenario):
    """
    Return a range axis over an integer parameter with integer values (``plant.seed=0:9:10``).

    Any other axis is returned as it is; so is one whose values are not all whole numbers
    (``-p`` then refuses them by name).
    """
    node, *names = axis.name.split('.')
    view, name = _typed_view(scenario, 'plant' if node == ALL_NODES else node, names)
    current = getattr(view, name, None) if view is not None else None
    if (isinstance(current, int) and not isinstance(current, bool)
            and all(float(v).is_integer() for v in axis.values)):
        return Axis(axis.name, axis.kind, tuple(int(v) for v in axis.values), axis.text)
    return axis


def parse_vary(text, scenario):
    """``NODE.PARAM=+-P%`` (uniform around the nominal) or ``NODE.PARAM=LO:HI`` into an Axis."""
    name, spec = _split('--vary', text)
    if spec.startswith('+-'):
        if not spec.endswith('%'):
            raise ParameterError(f'--vary {text!r}: write the spread as +-P%')
        share = _number('--vary', spec[2:-1], 'spread') / 100.0
        if not 0.0 < share < 1.0:
            raise ParameterError(f'--vary {text!r}: the spread must be in (0, 100) %')
        nominal = nominal_value(scenario, name)
        lo, hi = sorted((nominal * (1.0 - share), nominal * (1.0 + share)))
    else:
        parts = spec.split(':')
        if len(parts) != 2:
            raise ParameterError(f'--vary {text!r}: expected +-P% or LO:HI')
        lo, hi = (_number('--vary', p, 'bound') for p in parts)
        if not lo < hi:
            raise ParameterError(f'--vary {text!r}: LO must be below HI')
    return Axis(name, 'uniform', (lo, hi), text)


def parse_normal(text, scenario):
    """``NODE.PARAM=SIGMA%`` into an Axis: normal around the nominal, relative sigma."""
    name, spec = _split('--normal', text)
    if not spec.endswith('%'):
        raise ParameterError(f'--normal {text!r}: write the deviation as SIGMA%')
    sigma = _number('--normal', spec[:-1], 'deviation') / 100.0
    if not 0.0 < sigma < 1.0:
        raise ParameterError(f'--normal {text!r}: the deviation must be in (0, 100) %')
    return Axis(name, 'normal', (nominal_value(scenario, name), sigma), text)


def _typed_view(scenario, node, names):
    """Return the validated parameter set that holds ``names`` on ``node``, and the field."""
    if names[0] == 'rig' and len(names) == 2:
        return PLANTS[scenario.model()].Rig.from_dict(scenario.rig(node)), names[1]
    if node == 'controller' and len(names) == 2 and names[0] in LAWS:
        gains = scenario.controller_params()[1]
        return LAWS[names[0]].Gains.from_dict(gains.get(names[0], {})), names[1]
    if len(names) == 1:
        views = {'plant': scenario.plant_options, 'flux_estimator': scenario.estimator_params,
                 'controller': lambda: scenario.controller_params()[0],
                 'disturbance': scenario.disturbance_params}
        own = scenario.node_params(node) if node in CORE_NODES else None
        if own is not None and hasattr(own, names[0]):
            return own, names[0]
        if node in views:
            return views[node](), names[0]
    return None, None


def nominal_value(scenario, name):
    """
    Return the number a node of ``scenario`` runs with for ``NODE.PARAM`` (``/**``: plant's).

    Raises
    ------
    ParameterError
        The parameter is unknown or not a number.

    """
    node, *names = name.split('.')
    node = 'plant' if node == ALL_NODES else node
    view, field_name = _typed_view(scenario, node, names)
    if view is None or not hasattr(view, field_name):
        raise ParameterError(f'{name}: no such parameter of {node} in {scenario.name}')
    value = getattr(view, field_name)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f'{name} is {value!r}, not a number: it cannot be varied by %')
    return float(value)


def check(scenario_name, scenario_data, plan):
    """
    Validate every value of the plan as ``amb sim -p`` would, before anything runs.

    Grid and range: every value of every axis, one axis at a time (with the fixed
    overrides). Monte Carlo: the smallest and largest draw of each parameter.

    Raises
    ------
    ParameterError
        Naming the option and the value that fails.

    """
    if plan.samples:
        draws = plan.draws()
        tries = [(axis, (float(row.min()), float(row.max())))
                 for axis, row in zip(plan.axes, draws)]
    else:
        tries = [(axis, axis.values) for axis in plan.axes]
    validate_overrides(scenario_name, scenario_data, plan.fixed, '-p')
    for axis, values in tries:
        for value in values:
            validate_overrides(scenario_name, scenario_data,
                               list(plan.fixed) + [assignment(axis.name, value)],
                               f'{axis.text or axis.name} (value {format_value(value)})')


def validate_overrides(name, data, assignments, origin):
    """Build the scenario with ``assignments`` and every node's rig; raise naming ``origin``."""
    scenario = Scenario(name, data).override(assignments)
    try:
        scenario.validate()
        model = scenario.model()
        for node in CORE_NODES:
            make_plant(model, scenario.rig(node))
    except ParameterError as err:
        raise ParameterError(f'{origin}: {err}') from None
    return scenario
