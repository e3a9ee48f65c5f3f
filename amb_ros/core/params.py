"""
Validated parameter sets: frozen dataclasses whose fields carry unit, range and description.

One definition serves the in-process simulator, the ROS parameter descriptors of the nodes and
the parameter tables of docs/parameters.md, so a range is written once.
"""

import dataclasses
import math
from typing import Any, Mapping


TIMINGS = ('lockstep', 'realtime')  # timing modes of the node network
MAX_ITEMS = 64  # longest array parameter unless a field says otherwise


class ParameterError(ValueError):
    """A parameter value that is unknown, of the wrong type or out of range."""


def param(default, unit='', low=None, high=None, description='', read_only=False,
          choices=None, items=float, max_items=MAX_ITEMS, safety=None):
    """
    Declare one validated dataclass field.

    Parameters
    ----------
    default : float, int, bool, str or tuple of float
        Default value; a tuple declares a float array.
    unit : str
        SI unit of the value (or of each element).
    low, high : float, optional
        Inclusive range of the value (or of each element).
    description : str
        One line for docs/parameters.md and the ROS parameter descriptor.
    read_only : bool
        Structural parameter that cannot change while a node runs.
    choices : sequence of str, optional
        Allowed values of a string parameter (or of each item of a string array).
    items : type
        Item type of an array parameter: float or str.
    max_items : int
        Longest array accepted.
    safety : str, optional
        A safety limit that may only be tightened while a node runs (loosening needs a
        restart): ``'upper'`` (a larger value is looser) or ``'upper0'`` (the same, and 0 means
        unlimited).

    """
    meta = {'unit': unit, 'low': low, 'high': high, 'description': description,
            'read_only': read_only, 'choices': tuple(choices) if choices else None,
            'items': items, 'max_items': int(max_items), 'safety': safety}
    if isinstance(default, (list, tuple)):
        value = tuple(items(v) for v in default)
        return dataclasses.field(default_factory=lambda: value, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def _coerce(name, spec, value):
    """Convert ``value`` to the declared type of ``spec`` or raise ParameterError."""
    default = spec.default if spec.default is not dataclasses.MISSING else spec.default_factory()
    meta = spec.metadata
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ParameterError(f'{name}: expected true/false, got {value!r}')
        return value
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ParameterError(f'{name}: expected a string, got {value!r}')
        if not value:
            raise ParameterError(f'{name}: must not be empty')
        if meta.get('choices') and value not in meta['choices']:
            raise ParameterError(
                f'{name}: {value!r} is not one of {", ".join(meta["choices"])}')
        return value
    if isinstance(default, tuple) and meta.get('items') is str:
        if isinstance(value, str):
            value = [v for v in value.split(',') if v] if value else []
        if not all(isinstance(v, str) for v in value):
            raise ParameterError(f'{name}: expected a list of strings, got {value!r}')
        _check_length(name, meta, value)
        for v in value:
            if not v:
                raise ParameterError(f'{name}: an empty name')
            if meta.get('choices') and v not in meta['choices']:
                raise ParameterError(
                    f'{name}: {v!r} is not one of {", ".join(meta["choices"])}')
        return tuple(value)
    if isinstance(default, tuple):
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            value = (value,)
        if hasattr(value, '__len__'):
            _check_length(name, meta, value)
        try:
            items = tuple(float(v) for v in value)
        except (TypeError, ValueError):
            raise ParameterError(f'{name}: expected a list of numbers, got {value!r}') from None
        for v in items:
            _check_range(name, meta, v)
        return items
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f'{name}: expected a number, got {value!r}')
    value = int(value) if isinstance(default, int) else float(value)
    if isinstance(default, int) and value != int(value):
        raise ParameterError(f'{name}: expected an integer, got {value!r}')
    _check_range(name, meta, value)
    return value


def _check_length(name, meta, value):
    limit = meta.get('max_items', MAX_ITEMS)
    if len(value) > limit:
        raise ParameterError(f'{name}: {len(value)} values, at most {limit}')


def _check_range(name, meta, value):
    if not math.isfinite(value):
        raise ParameterError(f'{name}: {value!r} is not finite')
    low, high, unit = meta.get('low'), meta.get('high'), meta.get('unit', '')
    shown = f'{value:g} {unit}' if unit else f'{value:g}'
    if low is not None and value < low:
        raise ParameterError(f'{name}: {shown} is below the minimum {low:g}')
    if high is not None and value > high:
        raise ParameterError(f'{name}: {shown} is above the maximum {high:g}')


@dataclasses.dataclass(frozen=True)
class Params:
    """Base of every parameter set: validates each field after construction."""

    def __post_init__(self):
        for spec in dataclasses.fields(self):
            value = _coerce(spec.name, spec, getattr(self, spec.name))
            object.__setattr__(self, spec.name, value)
        self.check()

    def check(self):
        """Cross-field checks of a subclass; raise ParameterError with the reason."""

    @classmethod
    def from_dict(cls, values: Mapping[str, Any] = None, strict=True):
        """
        Build a parameter set from a mapping, rejecting unknown names when ``strict``.

        Parameters
        ----------
        values : mapping of str to value
            Field values; missing fields keep their defaults.
        strict : bool
            Raise on names that are not fields (listing the valid ones).

        """
        values = dict(values or {})
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - names)
        if unknown and strict:
            raise ParameterError(
                f'unknown parameter(s) {", ".join(unknown)}; valid: {", ".join(sorted(names))}')
        return cls(**{k: v for k, v in values.items() if k in names})

    def check_tightening(self, new):
        """
        Refuse a runtime change that loosens a safety limit (it needs a restart).

        Parameters
        ----------
        new : Params
            The set that would replace this one (same class).

        Raises
        ------
        ParameterError
            Naming the limit, its present and requested values.

        """
        for name, _, meta in self.specs():
            kind = meta.get('safety')
            if not kind:
                continue
            old, value = getattr(self, name), getattr(new, name)
            unlimited = kind == 'upper0'
            old_bound = math.inf if unlimited and old == 0 else old
            new_bound = math.inf if unlimited and value == 0 else value
            if new_bound > old_bound:
                unit = meta.get('unit', '')
                shown = 'unlimited (0)' if new_bound == math.inf else f'{value:g} {unit}'
                raise ParameterError(
                    f'{name}: a safety limit can only be tightened while running '
                    f'({old:g} {unit} -> {shown}); loosening it needs a restart')

    def replace(self, **changes):
        """Return a validated copy with ``changes`` applied."""
        return type(self).from_dict({**self.as_dict(), **changes})

    def as_dict(self):
        """Return the fields as a plain dict (arrays as lists)."""
        out = {}
        for spec in dataclasses.fields(self):
            value = getattr(self, spec.name)
            out[spec.name] = list(value) if isinstance(value, tuple) else value
        return out

    @classmethod
    def specs(cls):
        """Yield ``(name, default, metadata)`` of every field, for docs and descriptors."""
        for spec in dataclasses.fields(cls):
            default = (spec.default if spec.default is not dataclasses.MISSING
                       else spec.default_factory())
            yield spec.name, default, dict(spec.metadata)


def lookup(registry, name, kind):
    """
    Return ``registry[name]`` or raise a ParameterError that lists the valid names.

    Parameters
    ----------
    registry : dict
        One of the explicit registries (plants, laws, estimators, disturbances).
    name : str
        The requested entry.
    kind : str
        What the registry holds, for the error message.

    """
    try:
        return registry[name]
    except KeyError:
        raise ParameterError(
            f'unknown {kind} {name!r}; valid: {", ".join(sorted(registry))}') from None
