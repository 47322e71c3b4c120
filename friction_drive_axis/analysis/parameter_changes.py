"""
Live parameter changes of a recorded run, applied to the configuration stored in the bag.

The bag's configuration record holds every node's parameters when the recorder first saw it;
``ros2 param set`` during the run (new gains, another IMC cut-off, other metric settings) shows
up on ``/parameter_events``, which the recorder records too. Each change is placed on the
recorder's receive clock (``log_ns``), the clock the recorded ``joint_states`` samples also
carry, so it is compared with a plan's start on one clock whatever the driver's time base.
A plan is re-simulated and measured with the parameters in effect when its first step was
commanded. The mode parameters (``imc.enabled``, the friction model's switches: ``MODE_KEYS``)
are left out: the controller mode of each step is known per step.
"""

from dataclasses import dataclass
from typing import Any, List, Optional, Sequence, Tuple

from friction_drive_axis.core.config.axis import AxisConfig
from friction_drive_axis.core.config.controller import MODE_KEYS
from friction_drive_axis.core.config.params_file import (NODE_SECTIONS, SHARED_PARAMETER_NAMES,
                                                         with_overrides)
from friction_drive_axis.errors import ConfigurationError

#: parameters whose changes the analysis already follows step by step
FOLLOWED_PER_STEP = MODE_KEYS

#: rcl_interfaces/msg/ParameterType: the field of ParameterValue each type is held in
_VALUE_FIELDS = {1: 'bool_value', 2: 'integer_value', 3: 'double_value', 4: 'string_value',
                 5: 'byte_array_value', 6: 'bool_array_value', 7: 'integer_array_value',
                 8: 'double_array_value', 9: 'string_array_value'}


@dataclass(frozen=True)
class ParameterChange:
    """One changed parameter of one node, as ``/parameter_events`` reported it."""

    log_ns: int      # receive time on the recorder's clock
    node: str        # fully qualified node name
    name: str
    value: Any


def parameter_value(value: Any) -> Any:
    """Return the Python value of a decoded ``rcl_interfaces/msg/ParameterValue``."""
    name = _VALUE_FIELDS.get(int(value.type))
    if name is None:
        return None
    v = getattr(value, name)
    return tuple(v) if name.endswith('_array_value') else v


def changes_of_event(msg: Any, log_ns: int) -> List[ParameterChange]:
    """Return the changed parameters of one decoded ``rcl_interfaces/msg/ParameterEvent``."""
    return [ParameterChange(log_ns, msg.node, p.name, parameter_value(p.value))
            for p in msg.changed_parameters]


def override_key(namespace: str, change: ParameterChange) -> Optional[str]:
    """Return the dotted config key a change overrides (None: not one the analysis uses)."""
    ns, _, node = change.node.rpartition('/')
    if (ns or '/') != namespace or node not in NODE_SECTIONS:
        return None
    if change.name in SHARED_PARAMETER_NAMES or change.name in FOLLOWED_PER_STEP:
        return None  # shared ones are fixed at start-up (refused by every node)
    return f'{NODE_SECTIONS[node]}.{change.name}'


def relevant_changes(namespace: str, changes: Sequence[ParameterChange]
                     ) -> List[Tuple[ParameterChange, str]]:
    """Return the changes of the axis's nodes that alter the analysis, with their config keys."""
    out = []
    for change in sorted(changes, key=lambda c: c.log_ns):
        key = override_key(namespace, change)
        if key is not None:
            out.append((change, key))
    return out


def config_at(base: AxisConfig, changes: Sequence[Tuple[ParameterChange, str]], log_ns: int,
              notes: List[str]) -> AxisConfig:
    """
    Return ``base`` with every change received up to ``log_ns`` applied, in order.

    A change the schema refuses (a node would have refused it too) is skipped with a note.
    """
    config = base
    for change, key in changes:
        if change.log_ns > log_ns:
            break
        try:
            config = with_overrides(config, {key: change.value})
        except ConfigurationError as err:
            text = (f'parameter change {change.node} {change.name} = {change.value!r} '
                    f'skipped: {err}')
            if text not in notes:
                notes.append(text)
    return config
