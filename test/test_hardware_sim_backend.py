"""The simulated backend: the backend contract, plus what only the simulation can show."""

from backend_contract import assert_follows_the_plant, BackendContract, contract_configs
from friction_drive_axis.core.config.driver import DriverConfig
from friction_drive_axis.core.config.schema import from_flat
from friction_drive_axis.core.config.shared import SharedConfig
from friction_drive_axis.core.plant.model import FrictionDrivePlant
from friction_drive_axis.errors import ConfigurationError
from friction_drive_axis.hardware.registry import make_backend
from friction_drive_axis.hardware.sim_backend import SimBackend
import pytest


class TestSimBackendContract(BackendContract):

    def make_backend(self, **driver_overrides):
        return SimBackend(*contract_configs(**driver_overrides))


def test_registry_builds_sim_without_python_can():
    import sys
    before = 'can' in sys.modules
    backend = make_backend(SharedConfig(), DriverConfig())
    assert isinstance(backend, SimBackend)
    assert ('can' in sys.modules) == before


def test_registry_rejects_unknown_backend():
    bogus = DriverConfig()
    object.__setattr__(bogus, 'backend', 'serial')
    with pytest.raises(ConfigurationError, match='backend'):
        make_backend(SharedConfig(), bogus)


def test_backend_equals_plant_and_noise_stream_survives_reopen():
    """Re-open, disable, fault and reset never reseed: the same draws as the bare plant."""
    shared = SharedConfig()
    driver = from_flat(DriverConfig, {'force_limit_n': 30.0})
    plant = FrictionDrivePlant(driver.plant, shared)
    backend = SimBackend(shared, driver)
    backend.open()
    backend.enable()
    assert_follows_the_plant(backend, plant, [0.01 * ((k * 7) % 11 - 5) for k in range(400)])


def test_velocity_is_backward_difference():
    backend = SimBackend(*contract_configs())
    backend.open()
    backend.enable()
    a = backend.read()
    backend.write_command(5.0, 0.0)
    b = backend.read()
    assert b.velocity_m_s == (b.position_m - a.position_m) / backend.shared.dt_s


def test_the_true_state_comes_with_each_sample_unless_switched_off():
    shared = SharedConfig()
    backend = SimBackend(shared, from_flat(DriverConfig, {}))
    assert not backend.publishes_truth  # decided at open
    backend.open()
    backend.enable()
    assert backend.publishes_truth
    for force in (3.0, -1.0, 0.5):
        fb = backend.read()
        plant = backend.plant
        assert fb.truth.position_m == plant.position_m  # no zero offset yet
        assert (fb.truth.velocity_m_s, fb.truth.friction_n) == (plant.velocity_m_s,
                                                                plant.friction_force_n)
        backend.write_command(force, 0.0)
    backend.disable()
    backend.set_zero()
    fb = backend.read()
    assert fb.truth.position_m == backend.plant.position_m - backend.zero_offset_m  # its frame
    assert abs(fb.truth.position_m - fb.position_m) < 20e-9
    quiet = SimBackend(shared, from_flat(DriverConfig, {'publish_true_state': False}))
    quiet.open()
    assert not quiet.publishes_truth and quiet.read().truth is None
