"""The backend contract suite against the CANopen backend with the simulated CiA 402 drive."""

from backend_contract import BackendContract, contract_configs
from canopen_helpers import canopen_flat
from friction_drive_axis.hardware.cia402.backend import CanopenBackend


class TestCanopenBackendContract(BackendContract):
    """Lockstep CANopen backend; the simulated drive answers in-process on the virtual bus."""

    def make_backend(self, **driver_overrides):
        flat = canopen_flat()
        flat.update(driver_overrides)
        return CanopenBackend(*contract_configs(**flat))

    def make_silent_backend(self):
        """Return a backend whose drive goes silent at NMT start: no SDO answer, no TPDO."""
        # the SDO set-up at open must be answered before the drive goes silent: a timeout with
        # room for a loaded host (0.05 s failed at load 17); closing the silent drive waits it
        # out once per SDO
        backend = CanopenBackend(*contract_configs(**canopen_flat(sdo_timeout_s=1.0)))
        backend.drive.mute_at_start = True
        return backend
