"""
Scenario files: ROS 2 params files with a section per node plus the shared ``/**`` section.

``config/scenarios/<name>.yaml`` works unchanged with ``--ros-args --params-file``, under any
namespace: shared keys (``model``, ``rate_hz``, ``timing``, ``run_duration``, ``rig``) sit under
``/**`` so every node builds the same rig, and the node sections are ``/**/plant``,
``/**/controller``, ... (a node of that name in any namespace). The first comment line is the
one-line description that ``amb scenarios`` prints. Overrides use the ``-p node.param:=value``
syntax of ``ros2 run`` with ROS value typing (``2e-5`` is a double, ``[1, 2]`` an array).

Which sections a node gets follows rcl (a node's parameters at start-up): a section name is a
fully qualified node name (a leading ``/`` implied) in which the token ``*`` stands for one name
and ``**`` for any number of namespace levels; every section that matches the node's full name
applies, in file order, a later value overriding an earlier one (per parameter, nested names
joined with dots). The old form, a plain ``plant:`` section, is read as the node's own section
wherever the rig runs (rcl applies it to ``/plant`` only; ``amb run`` writes the resolved
parameters of every node, so it applies there under a namespace too).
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
ALL_NODES = '/**'   # the section every node reads
_NAME = re.compile(r'[A-Za-z_][A-Za-z0-9_]*')


def section_key_error(key):
    """
    Tell why rcl would refuse ``key`` as a params-file section name (None when valid).

    A section name is ``/``-separated tokens (a leading ``/`` optional), each a ROS name
    (letters, digits, ``_``, not starting with a digit) or the wildcard ``*`` or ``**``.
    """
    if not isinstance(key, str) or not key.strip('/'):
        return 'a section name must name a node (e.g. /**/plant)'
    for token in (key[1:] if key.startswith('/') else key).split('/'):
        if token in ('*', '**'):
            continue
        if not token:
            return 'empty name token (a repeated or trailing /)'
        if not _NAME.fullmatch(token):
            return (f'token {token!r} is not a ROS name (letters, digits and _, not starting '
                    'with a digit) nor * or **')
    return None


def section_matches(key, node):
    """
    Tell whether the params-file section ``key`` applies to the node of full name ``node``.

    rclpy's rule (``_populate_node_parameters_from_rcl_params``): a leading ``/`` is implied,
    every ``/*`` stands for one ``/name`` level (so ``/**``, a ``/*`` repeated, for any number
    of levels, none included), and the whole name must match. ``/**`` applies to
    every node, ``/**/plant`` to ``plant`` in any namespace, ``/*/plant`` to ``plant`` one level
    down (``/rig1/plant``, not ``/plant``), ``plant`` to ``/plant`` only.

    Parameters
    ----------
    key : str
        Section name (validated by ``section_key_error``; an invalid one never matches).
    node : str
        Fully qualified node name, e.g. ``/rig1/plant``.

    """
    if section_key_error(key) is not None:
        return False
    pattern = (key if key.startswith('/') else '/' + key).replace('/*', r'(/\w+)')
    return re.fullmatch(pattern, node, re.ASCII) is not None


def normalize_namespace(namespace):
    """
    Return ``namespace`` as an absolute ROS namespace (``rig1`` -> ``/rig1``, None -> ``/``).

    Raises
    ------
    ParameterError
        A token that is not a ROS name (``rig-1``, ``1rig``, ``a//b``).

    """
    text = (namespace or '/').strip()
    if text in ('', '/'):
        return '/'
    tokens = text.strip('/').split('/') if text.strip('/') else []
    for token in tokens:
        if not _NAME.fullmatch(token):
            raise ParameterError(f'namespace {namespace!r}: {token!r} is not a ROS name '
                                 '(letters, digits and _, not starting with a digit)')
    return '/' + '/'.join(tokens)


def node_fqn(node, namespace='/'):
    """Full name of node ``node`` in ``namespace`` (``/rig1/plant``; ``/plant`` at the root)."""
    namespace = normalize_namespace(namespace)
    return f'{namespace.rstrip("/")}/{node}'


def merge_params(target, tree):
    """Overlay the parameter tree ``tree`` on ``target`` per leaf (as rcl's dotted names)."""
    for key, value in tree.items():
        if isinstance(value, dict) and isinstance(target.get(key), dict):
            merge_params(target[key], value)
        else:
            target[key] = copy.deepcopy(value)
    return target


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
    wait_for_flux: bool = param(False, '', description='lockstep: wait for the flux estimate '
                                'of each sample as well as its voltage', read_only=True)
    hold_at_end: bool = param(False, '', description='lockstep: after run_steps keep the '
                              'writers until stopped (a recorder behind gets the tail)',
                              read_only=True)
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


MAX_NESTING = 32  # deepest params file read [levels]; the deepest valid one has about 6


def nesting(data):
    """
    Count the depth of nested mappings and lists in parsed YAML, without recursion.

    Returns
    -------
    int
        0 for a scalar, 1 for a flat mapping or list, and so on.

    """
    deepest, todo = 0, [(data, 1)]
    while todo:
        item, depth = todo.pop()
        if isinstance(item, dict):
            children = item.values()
        elif isinstance(item, list):
            children = item
        else:
            continue
        deepest = max(deepest, depth)
        if depth <= MAX_NESTING:
            todo.extend((child, depth + 1) for child in children)
    return deepest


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
    except RecursionError:  # the YAML composer recurses once per level
        data = None
    if data is None or nesting(data) > MAX_NESTING:
        raise ParameterError(f'{path}: nested deeper than {MAX_NESTING} levels (a params file '
                             'is node: ros__parameters: name: value)')
    if not isinstance(data, dict):
        raise ParameterError(f'{path}: expected node sections (node: {{ros__parameters: ...}})')
    for node, section in data.items():
        if not isinstance(section, dict) or not isinstance(
                section.get('ros__parameters', {}), dict):
            raise ParameterError(f'{path}: section {node!r} is not of the form '
                                 f'{{ros__parameters: {{name: value}}}}')
        why = section_key_error(node)
        if why:
            raise ParameterError(f'{path}: section {node!r} is not a node name: {why}')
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
    A loaded scenario: the sections of a params file, resolved per node as rcl does.

    Parameters
    ----------
    name : str
        Scenario name (file stem).
    data : dict
        The params-file content (section name -> ``{'ros__parameters': dict}``).
    path : Path, optional
        File it came from.
    description : str
        One-line description.
    namespace : str
        Namespace of the rig's nodes (``/`` or ``/rig1``); the typed views are what the
        nodes of that namespace get.

    """

    def __init__(self, name, data, path=None, description='', namespace='/'):
        self.name = name
        self.path = path
        self.description = description
        self.data = data
        self.namespace = normalize_namespace(namespace)
        self.overrides = []  # [(node or '/**', [names], value)] in the order given

    @classmethod
    def load(cls, name_or_path, namespace='/'):
        """Load by name (from ``scenario_dir()``) or by path, for a rig in ``namespace``."""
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
        return cls(path.stem, data, path, description, namespace)

    def in_namespace(self, namespace):
        """Set the rig's namespace (``rig1`` or ``/rig1``); return the scenario."""
        self.namespace = normalize_namespace(namespace)
        return self

    def sections(self, node, namespace=None):
        """
        Names of the sections that apply to ``node``, in file order (the order rcl applies).

        Parameters
        ----------
        node : str
            Node name (``plant``, ``controller``, ...).
        namespace : str, optional
            Its namespace (default: the scenario's).

        Returns
        -------
        list of str
            Every section whose name matches the node's full name by rcl's rule
            (``section_matches``), and a plain section named ``node`` (the old form) in any
            namespace.

        """
        fqn = node_fqn(node, self.namespace if namespace is None else namespace)
        return [key for key in self.data
                if key == node or section_matches(str(key), fqn)]

    def plain_sections(self):
        """Names of the old-form sections (``plant:``): rcl applies them to ``/plant`` only."""
        return [key for key in self.data if isinstance(key, str) and '/' not in key
                and '*' not in key]

    def _section(self, key):
        return (self.data.get(key) or {}).get('ros__parameters', {}) or {}

    def _apply_overrides(self, merged, nodes):
        for target in (ALL_NODES, *nodes):  # a node's own override over an all-nodes one
            for who, names, value in self.overrides:
                if who != target:
                    continue
                tree = merged
                for name in names[:-1]:
                    if not isinstance(tree.get(name), dict):
                        tree[name] = {}
                    tree = tree[name]
                tree[names[-1]] = copy.deepcopy(value)
        return merged

    def section(self, node, namespace=None):
        """Parameters the node's own sections give (every matching one but ``/**``)."""
        merged = {}
        for key in self.sections(node, namespace):
            if key != ALL_NODES:
                merge_params(merged, self._section(key))
        return self._apply_overrides(merged, (node,))

    def shared(self):
        """Return the shared ``/**`` parameters (with the ``/**.name:=value`` overrides)."""
        merged = merge_params({}, self._section(ALL_NODES))
        return self._apply_overrides(merged, ())

    def params(self, node, namespace=None):
        """
        Parameters node ``node`` starts with: its sections merged in file order, then overrides.

        Parameters
        ----------
        node : str
            Node name.
        namespace : str, optional
            Its namespace (default: the scenario's).

        Returns
        -------
        dict
            Nested parameter tree (``{'pid': {'omega': 150.0}, ...}``).

        """
        merged = {}
        for key in self.sections(node, namespace):
            merge_params(merged, self._section(key))
        return self._apply_overrides(merged, (node,))

    def override(self, assignments):
        """
        Apply ``node.param:=value`` overrides (``rig.x`` and ``law.gain`` nest).

        ``/**.param:=value`` applies to every node; a node's own override wins over it, and
        a later one over an earlier one of the same node.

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
            if node not in NODES and node != ALL_NODES:
                raise ParameterError(f'unknown node {node!r} in {item!r}; nodes: '
                                     f'{", ".join(NODES)}')
            if not all(names):
                raise ParameterError(f'override {item!r} has an empty parameter name')
            self.overrides.append((node, names, parse_value(value)))
        return self

    # -- typed views -----------------------------------------------------------------------
    def model(self):
        """Rig name (validated)."""
        name = self.params('plant').get('model')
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
        return float(self.params('plant').get('run_duration', 1.0))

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
