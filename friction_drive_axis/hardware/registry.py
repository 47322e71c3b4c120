"""
The lazy registry of axis backends: a backend's module is imported only when asked for.

``make_backend('sim', ...)`` never imports python-can; the CAN backend (and the CANopen one,
with the canopen library) is imported only when asked for (python-can's
``can/interfaces/__init__.py`` BACKENDS pattern).
"""

from importlib import import_module
from typing import Dict, Tuple

from friction_drive_axis.core.config.driver import DriverConfig
from friction_drive_axis.core.config.shared import SharedConfig
from friction_drive_axis.errors import ConfigurationError

#: backend name -> (module, class)
BACKENDS: Dict[str, Tuple[str, str]] = {
    'sim': ('friction_drive_axis.hardware.sim_backend', 'SimBackend'),
    'can': ('friction_drive_axis.hardware.can.backend', 'CanBackend'),
    'canopen': ('friction_drive_axis.hardware.cia402.backend', 'CanopenBackend'),
}


def make_backend(shared: SharedConfig, driver: DriverConfig):
    """
    Build the backend ``driver.backend`` names (not yet opened).

    :raises ConfigurationError: for an unknown backend name.
    """
    try:
        module, cls = BACKENDS[driver.backend]
    except KeyError:
        raise ConfigurationError('backend', driver.backend,
                                 'one of ' + ', '.join(sorted(BACKENDS))) from None
    return getattr(import_module(module), cls)(shared, driver)
