"""
The simulated axis as a backend: the core plant behind the backend interface.

The plant is built once, with the backend: its noise generator is never reseeded by close/open,
disable/enable or fault resets, so a run is reproducible bit for bit for a seed.
"""

from friction_drive_axis.core.config.driver import DriverConfig
from friction_drive_axis.core.config.shared import SharedConfig
from friction_drive_axis.core.plant.model import FrictionDrivePlant
from friction_drive_axis.hardware.backend import AxisBackend


class SimBackend(AxisBackend):
    """
    The friction-drive plant (``doc/plant_model.md``), one servo period per command.

    :param shared: servo rate, DAC, encoder.
    :param driver: force limit, watchdog and ``plant.*``.
    """

    name = 'sim'

    def __init__(self, shared: SharedConfig, driver: DriverConfig) -> None:
        super().__init__(shared, driver)
        self.plant = FrictionDrivePlant(driver.plant, shared)

    def _open(self) -> None:
        pass

    def _close(self) -> None:
        pass

    def _read(self):
        p = self.plant
        return p.output_counts(), p.tick, p.applied_force_n, p.output()

    def _write_command(self, force_n: float) -> float:
        self.plant.apply(force_n)
        return self.plant.applied_force_n

    def _stop_output(self) -> None:
        # a simulated period is applied whole: the next write (disabled) applies zero
        pass

    def _diagnostics(self):
        return {'sim_time_s': repr(self.plant.time_s)}

    def _knows_truth(self) -> bool:
        return True

    def _truth(self):
        p = self.plant
        return p.position_m, p.velocity_m_s, p.friction_force_n
