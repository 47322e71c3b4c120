"""The backend contract suite against the CAN backend on the virtual bus."""

from backend_contract import BackendContract, contract_configs
from can_helpers import can_flat
from friction_drive_axis.hardware.can.backend import CanBackend


class TestCanBackendContract(BackendContract):
    """Lockstep CAN backend with the simulated I/O module answering in-process."""

    def make_backend(self, **driver_overrides):
        flat = can_flat()
        flat.update(driver_overrides)
        return CanBackend(*contract_configs(**flat))

    def make_silent_backend(self):
        """Nothing answers on this channel: no simulated module, no other node."""
        flat = can_flat(simulated_device=False, open_timeout_s=0.05, feedback_timeout_s=0.02)
        return CanBackend(*contract_configs(**flat))
