"""
ROS parameters generated from the core's configuration schema.

A node owns the shared section (``rate_hz``, ``encoder.preset``, ...) plus its own section
(``pid.kp_n_per_m``, ...). Every leaf is declared with a ``ParameterDescriptor``: description
with unit, ``floating_point_range`` / ``integer_range`` from the schema (rclpy enforces them),
allowed strings in ``additional_constraints``, ``read_only`` where the schema says so.

Live changes are validated in the on-set callback by the same core code that validates a
parameters file (type, range, cross-field rules such as the IMC cut-off below a quarter of the
servo rate); a rejection carries the core's reason. Accepted changes are handed to the node in
the post-set callback as a new, validated configuration; the node applies it at a sample
boundary.
"""

import re
from typing import Any, Callable, Dict, List, Optional, Set, Tuple, Type

from friction_drive_axis.core.config.params_file import SHARED_PARAMETER_NAMES
from friction_drive_axis.core.config.schema import from_flat, LeafInfo, leaves, Section, StrTuple
from friction_drive_axis.core.config.shared import SharedConfig
from friction_drive_axis.errors import ConfigurationError
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
from rclpy.exceptions import ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter

_TYPES = {float: ParameterType.PARAMETER_DOUBLE, int: ParameterType.PARAMETER_INTEGER,
          bool: ParameterType.PARAMETER_BOOL, str: ParameterType.PARAMETER_STRING,
          tuple: ParameterType.PARAMETER_DOUBLE_ARRAY,
          StrTuple: ParameterType.PARAMETER_STRING_ARRAY}
_ARRAYS = {tuple: Parameter.Type.DOUBLE_ARRAY, StrTuple: Parameter.Type.STRING_ARRAY}

Check = Callable[[SharedConfig, Section], None]
#: a decimal number as text (what a user meant as a float)
_NUMBER = re.compile(r'^(?P<mantissa>[+-]?(\d+\.?\d*|\.\d+))([eE](?P<exponent>[+-]?\d+))?$')


def descriptor(leaf: LeafInfo) -> ParameterDescriptor:
    """Return the ParameterDescriptor of one schema leaf."""
    spec = leaf.spec
    text = spec.description + (f' [{spec.unit}]' if spec.unit else '')
    d = ParameterDescriptor(name=leaf.name, type=_TYPES[leaf.value_type], description=text,
                            read_only=spec.read_only)
    if spec.choices is not None:
        d.additional_constraints = 'one of: ' + ', '.join(spec.choices)
    elif spec.low is not None and spec.high is not None:
        if leaf.value_type is float:
            d.floating_point_range = [FloatingPointRange(
                from_value=float(spec.low), to_value=float(spec.high), step=0.0)]
        elif leaf.value_type is int:
            d.integer_range = [IntegerRange(from_value=int(spec.low), to_value=int(spec.high),
                                            step=1)]
        else:
            d.additional_constraints = f'each element in [{spec.low!r}, {spec.high!r}]'
    return d


class NodeConfig:
    """
    The shared section and one node section, declared as parameters and kept validated.

    :param node: the node to declare on.
    :param section: the node's own section class (e.g. ``ControllerConfig``).
    :param check: cross-field rule over (shared, section), raising ConfigurationError.
    """

    def __init__(self, node: Node, section: Type[Section], check: Optional[Check] = None
                 ) -> None:
        self._node = node
        self._section_cls = section
        self._check = check
        self._shared_leaves = list(leaves(SharedConfig))
        self._own_leaves = list(leaves(section))
        self._names = {leaf.name for leaf in self._shared_leaves + self._own_leaves}
        self._listeners: List[Callable[[SharedConfig, Section], None]] = []
        #: read-only arrays declared empty: refused here (their descriptor cannot say it)
        self._fixed_empty: Set[str] = set()
        for leaf in self._shared_leaves + self._own_leaves:
            if leaf.value_type in _ARRAYS and not leaf.default:
                self._declare_empty_array(leaf)
            else:
                default = list(leaf.default) if leaf.value_type in _ARRAYS else leaf.default
                node.declare_parameter(leaf.name, default, descriptor(leaf))
        self.shared, self.section = self._build({})
        self._float_leaves = {leaf.name for leaf in self._shared_leaves + self._own_leaves
                              if leaf.value_type is float}
        self._mistyped: Dict[str, str] = {}
        node.add_pre_set_parameters_callback(self._pre_set)
        node.add_on_set_parameters_callback(self._on_set)
        node.add_post_set_parameters_callback(self._post_set)

    def _declare_empty_array(self, leaf: LeafInfo) -> None:
        # rclpy types an empty list as a byte array, and a parameter declared by its type alone
        # stays uninitialised: getting it raises, which fails every get_parameters call that
        # names it (ros2 param dump, a recorder storing the node's parameters). So: declare
        # it by type, writable, and set the typed empty value unless an override gave one
        kind = _ARRAYS[leaf.value_type]
        desc = descriptor(leaf)
        if desc.read_only:
            desc.read_only = False
            self._fixed_empty.add(leaf.name)
        self._node.declare_parameter(leaf.name, kind, desc)
        try:
            self._node.get_parameter(leaf.name)
        except ParameterUninitializedException:
            self._node.set_parameters([Parameter(leaf.name, kind, [])])

    def _current(self, leaf: LeafInfo) -> Any:
        value = self._node.get_parameter(leaf.name).value
        return tuple(value) if leaf.value_type in _ARRAYS else value

    def _build(self, changes: Dict[str, Any]) -> Tuple[SharedConfig, Section]:
        def values(group: List[LeafInfo]) -> Dict[str, Any]:
            out = {}
            for leaf in group:
                v = changes[leaf.name] if leaf.name in changes else self._current(leaf)
                out[leaf.name] = tuple(v) if leaf.value_type in _ARRAYS and v is not None else v
            return out
        shared = from_flat(SharedConfig, values(self._shared_leaves))
        own = from_flat(self._section_cls, values(self._own_leaves))
        if self._check is not None:
            self._check(shared, own)
        return shared, own

    def _pre_set(self, params: List[Parameter]) -> List[Parameter]:
        # rclpy refuses a value of another type than declared before any callback can say
        # more ("Wrong parameter type"): a float parameter given an integer (`1`) or a string
        # that YAML 1.1 does not read as a float (`2.0e5`) passes here as its float, noted,
        # and the on-set callback refuses it saying what to write
        self._mistyped = {}  # per call (another callback may have refused the previous one)
        out = []
        for p in params:
            hint = float_hint(p) if p.name in self._float_leaves else None
            if hint is not None:
                self._mistyped[p.name] = hint
                p = Parameter(p.name, Parameter.Type.DOUBLE, float(p.value))
            out.append(p)
        return out

    def _on_set(self, params: List[Parameter]) -> SetParametersResult:
        mistyped = [self._mistyped.pop(p.name) for p in params if p.name in self._mistyped]
        if mistyped:
            return SetParametersResult(successful=False, reason='; '.join(mistyped))
        fixed = [p.name for p in params if p.name in self._fixed_empty]
        if fixed:
            return SetParametersResult(successful=False, reason='read-only parameter(s): '
                                       + ', '.join(fixed))
        changes = {p.name: p.value for p in params if p.name in self._names}
        if not changes:
            return SetParametersResult(successful=True)
        try:
            self._build(changes)
        except ConfigurationError as err:
            return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def _post_set(self, params: List[Parameter]) -> None:
        if not any(p.name in self._names for p in params):
            return
        self.shared, self.section = self._build({})
        for listener in self._listeners:
            listener(self.shared, self.section)

    def on_change(self, listener: Callable[[SharedConfig, Section], None]) -> None:
        """Call ``listener(shared, section)`` after every accepted change."""
        self._listeners.append(listener)

    def parameter_values(self) -> Dict[str, Any]:
        """Return every owned parameter's current value (for records and diagnostics)."""
        return {leaf.name: self._current(leaf)
                for leaf in self._shared_leaves + self._own_leaves}


def float_hint(param: Parameter) -> Optional[str]:
    """
    Return what to write for a floating-point parameter given as another type, or None.

    ``ros2 param set`` reads its value with YAML 1.1: ``1`` is an integer, ``2.0e5`` a string
    (a float exponent needs its sign there: ``2.0e+5``).
    """
    value = param.value
    if param.type_ == Parameter.Type.INTEGER:
        return (f'{param.name} is a floating-point parameter: write {value}.0 (YAML reads '
                f'{value} as an integer)')
    if param.type_ == Parameter.Type.STRING:
        m = _NUMBER.match(value.strip())
        if m is None:
            return None
        mantissa = m['mantissa'] if '.' in m['mantissa'] else m['mantissa'] + '.0'
        exponent = m['exponent'] or ''
        if exponent and exponent[0] not in '+-':
            exponent = '+' + exponent
        fixed = mantissa + (f'e{exponent}' if exponent else '')
        why = ': an exponent needs a decimal point and its sign' if exponent else ''
        return (f'{param.name} is a floating-point parameter: write {fixed} (YAML reads '
                f'{value} as a string{why})')
    return None


def refuse_shared_changes(params: List[Parameter]) -> SetParametersResult:
    """Refuse a change of the shared section's parameters (an on-set parameters callback)."""
    fixed = [p.name for p in params if p.name in SHARED_PARAMETER_NAMES]
    if fixed:
        return SetParametersResult(
            successful=False, reason=f'{", ".join(fixed)}: shared by every node, fixed at '
            'start-up; change the parameters file and restart')
    return SetParametersResult(successful=True)
