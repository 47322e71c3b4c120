"""A whole parameters file: the shared section and one section per node."""

from dataclasses import dataclass

from friction_drive_axis.core.config.controller import check_controller, ControllerConfig
from friction_drive_axis.core.config.design import DesignConfig
from friction_drive_axis.core.config.driver import check_driver, DriverConfig
from friction_drive_axis.core.config.realtime import ContainerConfig
from friction_drive_axis.core.config.recorder import RecorderConfig
from friction_drive_axis.core.config.schema import Section, section
from friction_drive_axis.core.config.sequencer import SequencerConfig
from friction_drive_axis.core.config.shared import SharedConfig


@dataclass(frozen=True)
class AxisConfig(Section):
    """A whole parameters file: the shared section and one section per node."""

    shared: SharedConfig = section(SharedConfig)
    driver: DriverConfig = section(DriverConfig)
    controller: ControllerConfig = section(ControllerConfig)
    sequencer: SequencerConfig = section(SequencerConfig)
    recorder: RecorderConfig = section(RecorderConfig)
    container: ContainerConfig = section(ContainerConfig)
    design: DesignConfig = section(DesignConfig)

    def check(self) -> None:
        """Run the cross-section checks."""
        check_driver(self.shared, self.driver)
        check_controller(self.shared, self.controller)
