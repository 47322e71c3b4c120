"""
Declarative parameter schema: typed, documented, range-checked frozen dataclasses.

A configuration section is a frozen dataclass deriving from :class:`Section` whose fields are
declared with :func:`param` (a leaf value with description, unit and range) or :func:`section`
(a nested section). The schema is the single source of truth for

* the ROS parameters a node declares (names, descriptors, ranges, read-only flags),
* the YAML parameters file (nested keys flatten to dotted ROS parameter names),
* validation: every instance checks its own fields on construction and then runs its
  cross-field ``check()``; errors are :class:`ConfigurationError` naming field, value and range.

ROS 2 parameters are statically typed, so the schema is too: an integer where a float is expected
is rejected with a message telling the user to write ``2000.0``.
"""

import dataclasses
from dataclasses import dataclass
import math
import typing
from typing import Any, Dict, Iterator, Mapping, Optional, Tuple, Type, TypeVar

from friction_drive_axis.errors import ConfigurationError

S = TypeVar('S', bound='Section')

_SPEC = 'fda_spec'
_SECTION = 'fda_section'


@dataclass(frozen=True)
class ParamSpec:
    """Description, unit and allowed values of one leaf parameter."""

    description: str
    unit: str = ''
    low: Optional[float] = None
    high: Optional[float] = None
    choices: Optional[Tuple[str, ...]] = None
    read_only: bool = False

    def allowed(self) -> str:
        """Return the allowed values as a short human-readable phrase."""
        if self.choices is not None:
            return 'one of ' + ', '.join(repr(c) for c in self.choices)
        if self.low is not None and self.high is not None:
            return f'[{self.low!r}, {self.high!r}]' + (f' {self.unit}' if self.unit else '')
        return 'any value of the declared type'


@dataclass(frozen=True)
class LeafInfo:
    """One flattened leaf of a schema: dotted name, Python type, default and spec."""

    name: str
    value_type: type
    default: Any
    spec: ParamSpec


def param(default: Any, description: str, *, unit: str = '', low: Optional[float] = None,
          high: Optional[float] = None, choices: Optional[Tuple[str, ...]] = None,
          read_only: bool = False) -> Any:
    """
    Declare a leaf parameter of a :class:`Section`.

    :param default: default value; its Python type must match the field annotation.
    :param description: one sentence for the ROS ParameterDescriptor and the README.
    :param unit: SI unit shown to people (the field name carries it too).
    :param low: inclusive lower bound for numbers (element-wise for tuples).
    :param high: inclusive upper bound for numbers (element-wise for tuples).
    :param choices: allowed strings for an enumerated string parameter.
    :param read_only: the node refuses to change it after start-up.
    """
    spec = ParamSpec(description, unit, low, high, choices, read_only)
    return dataclasses.field(default=default, metadata={_SPEC: spec})


def section(cls: Type['Section']) -> Any:
    """Declare a nested section; its leaves are named ``<field>.<leaf>``."""
    return dataclasses.field(default_factory=cls, metadata={_SECTION: True})


class StrTuple(tuple):
    """The Python type of a string-array leaf (a ROS string array): annotate with it."""


def _type_name(tp: type) -> str:
    return {float: 'a float', int: 'an integer', bool: 'a boolean', str: 'a string',
            StrTuple: 'a list of strings'}.get(tp, 'a list of floats')


def _check_type(name: str, tp: type, value: Any) -> Any:
    """Return ``value`` converted to the canonical type, or raise ConfigurationError."""
    if tp is float:
        if isinstance(value, float):
            return value
        if isinstance(value, int) and not isinstance(value, bool):
            raise ConfigurationError(name, value, f'a float (ROS 2 parameters are typed: write '
                                                  f'{float(value)!r})')
    elif tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    elif tp is bool:
        if isinstance(value, bool):
            return value
    elif tp is str:
        if isinstance(value, str):
            return value
    elif tp is StrTuple:
        if isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value):
            return StrTuple(value)
    else:  # tuple of floats (ROS double array)
        if isinstance(value, (list, tuple)) and all(
                isinstance(v, float) for v in value):
            return tuple(value)
    raise ConfigurationError(name, value, _type_name(tp))


def _check_range(name: str, value: Any, spec: ParamSpec) -> None:
    if spec.choices is not None and value not in spec.choices:
        raise ConfigurationError(name, value, spec.allowed())
    values = value if isinstance(value, tuple) else (value,)
    for v in values:
        if isinstance(v, float) and not math.isfinite(v):
            raise ConfigurationError(name, value, 'a finite number')
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            too_low = spec.low is not None and v < spec.low
            if too_low or (spec.high is not None and v > spec.high):
                raise ConfigurationError(name, value, spec.allowed())


def _fields(cls: type) -> Iterator[Tuple[dataclasses.Field, type]]:
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        if typing.get_origin(tp) is tuple:
            tp = tuple
        yield f, tp


@dataclass(frozen=True)
class Section:
    """Base class of configuration sections: validates fields on construction."""

    def __post_init__(self) -> None:
        """Check every leaf's type and range, then run the cross-field :meth:`check`."""
        for f, tp in _fields(type(self)):
            if f.metadata.get(_SECTION):
                continue
            value = _check_type(f.name, tp, getattr(self, f.name))
            object.__setattr__(self, f.name, value)
            _check_range(f.name, value, f.metadata[_SPEC])
        self.check()

    def check(self) -> None:
        """Cross-field validation; subclasses raise ConfigurationError naming the field."""

    def replace(self: S, **changes: Any) -> S:
        """Return a copy with ``changes`` applied (validated again)."""
        return dataclasses.replace(self, **changes)


def leaves(cls: Type[Section], prefix: str = '') -> Iterator[LeafInfo]:
    """Yield every leaf parameter of ``cls`` with its dotted name, in declaration order."""
    for f, tp in _fields(cls):
        name = prefix + f.name
        if f.metadata.get(_SECTION):
            yield from leaves(f.default_factory, name + '.')  # type: ignore[arg-type]
        else:
            yield LeafInfo(name, tp, f.default, f.metadata[_SPEC])


def to_flat(obj: Section, prefix: str = '') -> dict:
    """Flatten a section to ``{dotted_name: value}`` (tuples become lists, as in YAML)."""
    out = {}
    for f, _ in _fields(type(obj)):
        value = getattr(obj, f.name)
        if f.metadata.get(_SECTION):
            out.update(to_flat(value, prefix + f.name + '.'))
        else:
            out[prefix + f.name] = list(value) if isinstance(value, tuple) else value
    return out


def flatten_mapping(tree: Mapping[str, Any], prefix: str = '') -> dict:
    """Flatten nested YAML mappings to dotted names, as ROS 2 does for parameter files."""
    out = {}
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            out.update(flatten_mapping(value, name + '.'))
        else:
            out[name] = value
    return out


def from_flat(cls: Type[S], values: Mapping[str, Any], prefix: str = '',
              *, base: Optional[S] = None) -> S:
    """
    Build a section from dotted names, on top of ``base`` (defaults when None).

    :param cls: the section class.
    :param values: ``{dotted_name: value}``; every key must start with ``prefix`` and name a leaf.
    :param prefix: prefix used in error messages and stripped from the keys.
    :param base: values not given are taken from here.
    :raises ConfigurationError: for an unknown key, a wrong type or a value out of range.
    """
    known = {leaf.name for leaf in leaves(cls)}
    for key in values:
        if key[len(prefix):] not in known or not key.startswith(prefix):
            raise ConfigurationError(key, values[key], 'a known parameter (unknown key)')
    local = {key[len(prefix):]: value for key, value in values.items()}
    return _build(cls, local, '', prefix, base)


def _build(cls: Type[S], local: Mapping[str, Any], path: str, prefix: str,
           base: Optional[Section]) -> S:
    kwargs: Dict[str, Any] = {}
    for f, tp in _fields(cls):
        name = path + f.name
        current = getattr(base, f.name) if base is not None else None
        if f.metadata.get(_SECTION):
            kwargs[f.name] = _build(f.default_factory, local, name + '.', prefix,  # type: ignore
                                    current)
        elif name in local:
            kwargs[f.name] = _check_type(prefix + name, tp, local[name])
        elif base is not None:
            kwargs[f.name] = current
    try:
        return cls(**kwargs)
    except ConfigurationError as err:
        if err.field.startswith(prefix + path):
            raise
        raise ConfigurationError(prefix + path + err.field, err.value, err.allowed) from None


def _markdown_value(value: Any) -> str:
    if isinstance(value, tuple):
        return '[' + ', '.join(f'{v:g}' if isinstance(v, float) else str(v) for v in value) + ']'
    if isinstance(value, float):
        return f'{value:g}'
    if isinstance(value, str):
        return f'`{value}`' if value else "`''`"
    return str(value)


def markdown_table(cls: Type[Section], skip: Tuple[str, ...] = (), prefix: str = '') -> str:
    """
    Render the parameters of a section as a Markdown table (name, default, unit, range, text).

    :param cls: the section class.
    :param skip: name prefixes to leave out (a nested section documented elsewhere).
    :param prefix: prefix of the names as a node declares them (e.g. ``can.``).
    """
    rows = ['| parameter | default | unit | range | description |', '|---|---|---|---|---|']
    for leaf in leaves(cls):
        if leaf.name.startswith(skip):
            continue
        spec = leaf.spec
        if spec.choices is not None:
            allowed = ' \\| '.join(spec.choices)
        elif spec.low is not None and spec.high is not None:
            low, high = ((int(spec.low), int(spec.high)) if leaf.value_type is int
                         else (f'{spec.low:g}', f'{spec.high:g}'))
            allowed = f'{low} … {high}'
        else:
            allowed = ''
        text = spec.description + (' (read-only)' if spec.read_only else '')
        rows.append(f'| `{prefix}{leaf.name}` | {_markdown_value(leaf.default)} | {spec.unit} | '
                    f'{allowed} | {text} |')
    return '\n'.join(rows)
