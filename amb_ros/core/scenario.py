"""
Scenario files: ROS 2 params files with a section per node plus the shared ``/**`` section.

``config/scenarios/<name>.yaml`` works unchanged with ``--ros-args --params-file``. Shared keys
(``model``, ``rate_hz``, ``timing``, ``run_duration``, ``rig``) sit under ``/**`` so every node
builds the same rig; node sections override them. The first comment line is the one-line
description that ``amb scenarios`` prints. Overrides use the ``-p node.param:=value`` syntax of
``ros2 run`` with ROS value typing (``2e-5`` is a double, ``[1, 2]`` an array).
"""

import copy
import os
import re
from dataclasses import dataclass
from pathlib import Path

import yaml

from .controller_core import ControllerParams
from .disturbances import DisturbanceParams
from .estimators import EstimatorParams
from .laws import LAWS
from .params import TIMINGS, Params, ParameterError, lookup, param
from .plants import PLANTS, PlantParams

NODES = ('plant', 'flux_estimator', 'controller', 'disturbance', 'recorder')
SHARED = ('model', 'rate_hz', 'timing', 'run_duration', 'rig')


@dataclass(frozen=True)
class RosParams(Params):
    """Parameters of every node that belong to ROS, not to the core."""

    use_sim_time: bool = param(False, '', description='follow /clock (lockstep only; a realtime '
                               'node refuses it)', read_only=True)


@dataclass(frozen=True)
class PlantNodeParams(RosParams):
    """Parameters of the plant node itself (lockstep protocol, input bounds), not of the rig."""

    run_steps: int = param(0, '', 0, 2**62, 'stop after this many samples (0 = run until '
                           'stopped)')
    wait_for_disturbance: bool = param(False, '', description='lockstep: wait for the '
                                       'disturbance of each sample', read_only=True)
    expected_subscribers: int = param(2, '', 0, 64, 'lockstep: sensors subscribers to wait '
                                      'for before the first sample', read_only=True)
    lockstep_timeout_s: float = param(5.0, 's', 1e-3, 3600.0, 'lockstep: longest wait for an '
                                      'answer before stopping')
    voltage_bound: float = param(1e4, 'V or N', 0.0, 1e7, 'largest physical |voltage| (or '
                                 '|force|) accepted; only lowered at runtime', safety='upper')


#: Parameters of the nodes themselves (ROS plumbing, lockstep protocol), not of the core.
NODE_PARAMS = {'plant': PlantNodeParams, 'flux_estimator': RosParams, 'controller': RosParams,
               'disturbance': RosParams}
NODE_ONLY = tuple(sorted({f for cls in NODE_PARAMS.values() for f, _, _ in cls.specs()}))


class _Loader(yaml.SafeLoader):
    """SafeLoader that reads ``1e-4`` as a float, as the ROS params parser does."""


_Loader.add_implicit_resolver(
    'tag:yaml.org,2002:float',
    re.compile(r'^[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^[-+]?\.(inf|Inf)$|^\.(nan|NaN)$'),
    list('-+0123456789.'))


def scenario_dir():
    """
    Folder of the scenario files.

    In order: ``AMB_SCENARIO_DIR``; the source tree; the install prefix of this package
    (``<prefix>/share/amb_ros/config/scenarios``, as colcon and pip install it); every prefix
    of ``AMENT_PREFIX_PATH``.
    """
    env = os.environ.get('AMB_SCENARIO_DIR')
    candidates = [Path(env)] if env else []
    here = Path(__file__).resolve()
    share = Path('share') / 'amb_ros' / 'config' / 'scenarios'
    candidates.append(here.parents[2] / 'config' / 'scenarios')
    candidates.append(here.parents[5] / share if len(here.parents) > 5 else share)
    candidates.append(Path(os.sys.prefix) / share)
    candidates += [Path(p) / share for p in os.environ.get('AMENT_PREFIX_PATH', '').split(':')
                   if p]
    for path in candidates:
        if path.is_dir():
            return path
    raise ParameterError('no scenario folder found (set AMB_SCENARIO_DIR)')


def parse_params_file(text, path='params file'):
    """
    Parse a ROS params file (``node: {ros__parameters: {...}}``); refuse a malformed one.

    Parameters
    ----------
    text : str
        File content.
    path : str or Path
        Its name, for the message.

    Returns
    -------
    dict
        Node name -> ``{'ros__parameters': dict}``.

    Raises
    ------
    ParameterError
        One line: where the YAML is broken, or which section is not a parameter mapping.

    """
    try:
        data = yaml.load(text, Loader=_Loader) or {}
    except yaml.YAMLError as err:
        mark = getattr(err, 'problem_mark', None)
        where = f' (line {mark.line + 1}, column {mark.column + 1})' if mark else ''
        problem = getattr(err, 'problem', None) or type(err).__name__
        raise ParameterError(f'{path}: not a valid YAML params file{where}: {problem}') from None
    if not isinstance(data, dict):
        raise ParameterError(f'{path}: expected node sections (node: {{ros__parameters: ...}})')
    for node, section in data.items():
        if not isinstance(section, dict) or not isinstance(
                section.get('ros__parameters', {}), dict):
            raise ParameterError(f'{path}: section {node!r} is not of the form '
                                 f'{{ros__parameters: {{name: value}}}}')
    return data


def parse_value(text):
    """
    Type a command-line parameter value the way ROS 2 does.

    ``true``/``false`` are booleans, integers and doubles are numbers, ``[a, b]`` is an array
    of such items, anything else is a string.
    """
    text = text.strip()
    if text.startswith('[') and text.endswith(']'):
        inner = text[1:-1].strip()
        return [parse_value(item) for item in inner.split(',')] if inner else []
    if text.lower() in ('true', 'false'):
        return text.lower() == 'true'
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return text.strip('\'"')


class Scenario:
    """
    A loaded scenario: parameters per node, shared keys merged in.

    Parameters
    ----------
    name : str
        Scenario name (file stem).
    data : dict
        The params-file content.
    path : Path, optional
        File it came from.
    description : str
        One-line description.

    """

    def __init__(self, name, data, path=None, description=''):
        self.name = name
        self.path = path
        self.description = description
        self.data = data

    @classmethod
    def load(cls, name_or_path):
        """Load by name (from ``scenario_dir()``) or by path."""
        path = Path(name_or_path)
        if not path.suffix:
            path = scenario_dir() / f'{name_or_path}.yaml'
        if not path.is_file():
            names = ', '.join(n for n, _ in list_scenarios())
            raise ParameterError(f'no scenario {name_or_path!r}; available: {names}')
        try:
            text = path.read_text()
        except (OSError, UnicodeDecodeError) as err:
            raise ParameterError(f'{path}: cannot read the scenario ({err})') from None
        first = text.splitlines()[0] if text else ''
        description = first.lstrip('#').strip() if first.startswith('#') else ''
        data = parse_params_file(text, path)
        return cls(path.stem, data, path, description)

    def section(self, node):
        """Return a copy of a node section's ``ros__parameters``, without shared keys."""
        return copy.deepcopy((self.data.get(node) or {}).get('ros__parameters', {}))

    def shared(self):
        """Return the shared ``/**`` parameters."""
        return copy.deepcopy((self.data.get('/**') or {}).get('ros__parameters', {}))

    def params(self, node):
        """Shared keys overlaid by the node's own section."""
        merged = self.shared()
        for key, value in self.section(node).items():
            if isinstance(value, dict) and isinstance(merged.get(key), dict):
                merged[key].update(value)
            else:
                merged[key] = value
        return merged

    def override(self, assignments):
        """
        Apply ``node.param:=value`` overrides (``rig.x`` and ``law.gain`` nest).

        Raises
        ------
        ParameterError
            On a malformed assignment or an unknown node.

        """
        for item in assignments or ():
            if ':=' not in item or '.' not in item.split(':=')[0]:
                raise ParameterError(f'override {item!r} is not of the form node.param:=value')
            key, value = item.split(':=', 1)
            node, *names = key.split('.')
            if node not in NODES and node != '/**':
                raise ParameterError(f'unknown node {node!r} in {item!r}; nodes: '
                                     f'{", ".join(NODES)}')
            target = self.data.setdefault(node, {}).setdefault('ros__parameters', {})
            for name in names[:-1]:
                target = target.setdefault(name, {})
            target[names[-1]] = parse_value(value)
        return self

    # -- typed views -----------------------------------------------------------------------
    def model(self):
        """Rig name (validated)."""
        name = self.shared().get('model', self.section('plant').get('model'))
        lookup(PLANTS, name, 'plant model')
        return name

    def rate_hz(self):
        """Control rate [Hz]."""
        rate = float(self.params('plant').get('rate_hz', 10000.0))
        if not 1.0 <= rate <= 1e6:
            raise ParameterError(f'rate_hz {rate:g} is outside [1, 1e6] Hz')
        return rate

    def timing(self):
        """Return the timing mode of the network (``lockstep`` or ``realtime``)."""
        timing = self.params('plant').get('timing', 'lockstep')
        if timing not in TIMINGS:
            raise ParameterError(f'timing {timing!r} is not one of {", ".join(TIMINGS)}')
        return timing

    def duration(self):
        """Return the default run length [s]."""
        return float(self.shared().get('run_duration', 1.0))

    def rig(self, node='plant'):
        """Rig constant overrides as seen by a node."""
        return dict(self.params(node).get('rig', {}))

    def core_params(self, node):
        """Return a node's parameters without the shared and the node's own keys."""
        own = {f for f, _, _ in NODE_PARAMS.get(node, RosParams).specs()}
        return {k: v for k, v in self.params(node).items() if k not in SHARED and k not in own}

    def node_params(self, node):
        """Return the node's own parameters (``PlantNodeParams`` or ``RosParams``)."""
        cls = NODE_PARAMS.get(node, RosParams)
        names = {f for f, _, _ in cls.specs()}
        return cls.from_dict({k: v for k, v in self.params(node).items() if k in names})

    def plant_options(self):
        """``PlantParams`` of the plant node."""
        return PlantParams.from_dict(self.core_params('plant'))

    def estimator_params(self):
        """``EstimatorParams`` of the flux estimator node."""
        return EstimatorParams.from_dict(self.core_params('flux_estimator'))

    def controller_params(self):
        """``(ControllerParams, gains per law)`` of the controller node."""
        values = self.core_params('controller')
        gains = {k: values.pop(k) for k in list(values) if k in LAWS}
        return ControllerParams.from_dict(values), gains

    def disturbance_params(self):
        """``DisturbanceParams`` of the disturbance node."""
        return DisturbanceParams.from_dict(self.core_params('disturbance'))

    def validate(self):
        """Build every typed view, so a bad file fails before anything runs."""
        plant = PLANTS[self.model()]
        plant.Rig.from_dict(self.rig('plant'))
        self.rate_hz()
        self.timing()
        self.plant_options()
        self.estimator_params()
        params, gains = self.controller_params()
        for name, values in gains.items():
            LAWS[name].Gains.from_dict(values)
        self.disturbance_params()
        for node in NODE_PARAMS:
            own = self.node_params(node)
            if own.use_sim_time and self.timing() == 'realtime':
                raise ParameterError(f'{node}: use_sim_time:=true needs the /clock of a '
                                     'lockstep plant; a realtime network runs on wall time')
        return self


def list_scenarios():
    """Scenario names with their descriptions, ``[(name, description)]`` sorted by name."""
    folder = scenario_dir()
    out = []
    for path in sorted(folder.glob('*.yaml')):
        first = path.read_text().splitlines()[:1]
        out.append((path.stem, first[0].lstrip('#').strip() if first else ''))
    return out
