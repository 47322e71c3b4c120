"""
One exception tree for the whole package.

Every class mixes in the builtin it refines, so callers that only know Python's exceptions
(``ValueError``, ``TimeoutError``) still catch ours. A leaf of the package: it imports nothing
from it. Backends wrap their transport errors at the
boundary with ``raise BackendError(...) from err``.
"""

from typing import Any


class AxisError(Exception):
    """Base class of every error raised by friction_drive_axis."""


class ConfigurationError(AxisError, ValueError):
    """
    A configuration value is invalid.

    :param field: dotted name of the offending field, e.g. ``imc.cutoff_hz``.
    :param value: the rejected value.
    :param allowed: human-readable description of the allowed values or range.
    """

    def __init__(self, field: str, value: Any, allowed: str) -> None:
        self.field = field
        self.value = value
        self.allowed = allowed
        super().__init__(f'{field} = {value!r} is invalid: allowed {allowed}')


class CommandRejectedError(AxisError, ValueError):
    """A motion command was refused before anything moved (limits, busy, non-finite)."""


class MessageError(AxisError, ValueError):
    """A serialized message is malformed: not CDR, truncated, or missing a field."""


class BackendError(AxisError, RuntimeError):
    """The hardware backend failed (transport error, bad frame, fault)."""


class BackendTimeoutError(BackendError, TimeoutError):
    """The hardware backend did not answer in time."""


class BackendStateError(BackendError):
    """An operation is not allowed in the backend's current state (closed, faulted)."""


class BagError(AxisError, ValueError):
    """A bag file cannot be read: empty, not MCAP, or not a ros2 profile bag."""
