"""Helpers for the CANopen backend tests: configurations on private virtual channels."""

from typing import Any, Dict

from can_helpers import fresh_channel
from friction_drive_axis.core.config.driver import DriverConfig
from friction_drive_axis.core.config.schema import from_flat

#: the manufacturer target of the shipped EDS, one code of the default 16-bit DAC
FINE = {'target': 'manufacturer', 'target_index': 0x2000, 'target_type': 'int32',
        'target_unit_a': 3.0 / 32768}


def canopen_flat(**values: Any) -> Dict[str, Any]:
    """Return driver overrides for the CANopen backend on a fresh channel (``canopen.``)."""
    merged = dict(FINE)
    merged.update(values)
    flat = {'backend': 'canopen', 'canopen.channel': fresh_channel()}
    flat.update({f'canopen.{k}': v for k, v in merged.items()})
    return flat


def canopen_driver(base: DriverConfig = None, **values: Any) -> DriverConfig:
    """Return a DriverConfig for the CANopen backend with ``canopen.*`` overrides."""
    return from_flat(DriverConfig, canopen_flat(**values), base=base)
