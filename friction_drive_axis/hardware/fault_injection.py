"""
Fault injection into a simulated device: one mechanism that every simulated device offers.

A simulated device (the CiA 402 drive of :mod:`~friction_drive_axis.hardware.cia402.sim_drive`;
the DBC I/O module can offer the same) lists the faults it simulates as a :class:`FaultMenu` of
:class:`InjectableFault`: a name, what it does, how its value is parsed (a parse error is the
refusal's reason) and what injecting it does. Its backend hands the menu out
(:meth:`~friction_drive_axis.hardware.backend.AxisBackend.fault_menu`); the driver's
``sim.fault`` parameter (``'NAME [VALUE]'``) goes through
:meth:`~friction_drive_axis.hardware.backend.AxisBackend.check_fault` when it is set (a refusal
carries the reason) and :meth:`~friction_drive_axis.hardware.backend.AxisBackend.inject_fault`
once accepted, and at start-up before the backend opens (so a device can fail its start-up).
A backend without a simulated device has no menu and refuses every fault but ``''``.
"""

from dataclasses import dataclass
from typing import Any, Callable, Dict, Sequence

from friction_drive_axis.errors import ConfigurationError

#: the parameter that carries a fault to inject (named in refusals)
FAULT_PARAMETER = 'sim.fault'


@dataclass(frozen=True)
class InjectableFault:
    """
    One fault a simulated device can simulate.

    :param name: what ``sim.fault`` calls it (a lower-case identifier).
    :param usage: the value it takes, for people (``'CODE'``, ``'N'``, ``''`` for none).
    :param description: what the device does when it is injected.
    :param parse: value text -> value; raises ValueError with the reason.
    :param inject: applies the parsed value to the device.
    """

    name: str
    usage: str
    description: str
    parse: Callable[[str], Any]
    inject: Callable[[Any], None]


class FaultMenu:
    """
    The faults one simulated device offers, checked and injected by name.

    :param device: the device's name, for refusals.
    :param faults: what it can simulate.
    :param heal: called for ``''`` (no fault): the device ends what it can end by itself.
    """

    def __init__(self, device: str, faults: Sequence[InjectableFault],
                 heal: Callable[[], None]) -> None:
        self.device = device
        self.faults: Dict[str, InjectableFault] = {f.name: f for f in faults}
        self._heal = heal

    def describe(self) -> str:
        """Return the faults as ``'name VALUE, name, ...'`` for people."""
        return ', '.join(f'{f.name} {f.usage}'.strip() for f in self.faults.values())

    def check(self, name: str, value: str) -> Any:
        """
        Parse a fault's value; return it.

        :raises ConfigurationError: an unknown fault, or a value it cannot take.
        """
        text = f'{name} {value}'.strip()
        if not name:
            return None
        fault = self.faults.get(name)
        if fault is None:
            raise ConfigurationError(FAULT_PARAMETER, text,
                                     f"one of the {self.device}'s faults: {self.describe()}")
        try:
            return fault.parse(value)
        except ValueError as err:
            raise ConfigurationError(FAULT_PARAMETER, text,
                                     f'{fault.name} {fault.usage}'.strip() + f' ({err})'
                                     ) from None

    def inject(self, name: str, value: str) -> None:
        """
        Inject a fault (``name`` ``''``: heal).

        :raises ConfigurationError: as :meth:`check`.
        """
        parsed = self.check(name, value)
        if not name:
            self._heal()
        else:
            self.faults[name].inject(parsed)


def no_value(text: str) -> None:
    """Parse the value of a fault that takes none."""
    if text:
        raise ValueError(f'takes no value, got {text!r}')


def integer(low: int, high: int) -> Callable[[str], int]:
    """Return a parser of an integer in ``[low, high]`` (decimal, or hex with ``0x``)."""
    def parse(text: str) -> int:
        try:
            value = int(text, 0)
        except ValueError:
            raise ValueError(f'an integer in [{low:#x}, {high:#x}], got {text!r}') from None
        if not low <= value <= high:
            raise ValueError(f'an integer in [{low:#x}, {high:#x}], got {text!r}')
        return value
    return parse
