"""
The contract every axis backend fulfils, as a mixin of tests (python-can's back2back pattern).

A backend's test module subclasses :class:`BackendContract` and implements ``make_backend``
(and optionally ``make_silent_backend`` for the timeout test); pytest then runs the same tests
against the simulated backend and the CAN backend.
"""

import math
from typing import Any, Optional, Sequence

from friction_drive_axis.core.config.driver import DriverConfig
from friction_drive_axis.core.config.schema import from_flat
from friction_drive_axis.core.config.shared import SharedConfig
from friction_drive_axis.core.plant.model import FrictionDrivePlant
from friction_drive_axis.errors import BackendError, BackendStateError, BackendTimeoutError
from friction_drive_axis.hardware.backend import AxisBackend, Feedback
import pytest

WATCHDOG_S = 0.05
FORCE_LIMIT_N = 5.0


def contract_configs(**driver_overrides: Any):
    """Return (shared, driver) configs for the contract tests."""
    flat = {'watchdog_timeout_s': WATCHDOG_S, 'lockstep_watchdog_timeout_s': WATCHDOG_S,
            'force_limit_n': FORCE_LIMIT_N}
    flat.update(driver_overrides)
    return SharedConfig(), from_flat(DriverConfig, flat)


def assert_follows_the_plant(backend: AxisBackend, plant: FrictionDrivePlant,
                             forces: Sequence[float]) -> None:
    """
    Drive an open, enabled backend and a bare plant alike; assert the same samples throughout.

    The backend is closed and re-opened at tick 100, estopped, reset and re-enabled at tick 200:
    none of it reseeds the noise stream, so every read equals the plant's output.
    """
    for k, f in enumerate(forces):
        if k == 100:
            backend.close()
            backend.open()
            backend.enable()
        if k == 200:
            backend.estop()
            backend.reset_fault()
            backend.enable()
        fb = backend.read()
        assert fb.counts == plant.output_counts()
        assert fb.position_m == plant.output()
        assert fb.tick == plant.tick
        assert backend.write_command(f, 0.0) == backend.dac.applied_force_n(f)
        plant.apply(f)
    assert backend.read().position_m == plant.output()


class BackendContract:
    """Tests every backend must pass; subclasses provide the factories."""

    def make_backend(self, **driver_overrides: Any) -> AxisBackend:
        """Return a new, closed backend built from ``contract_configs(**driver_overrides)``."""
        raise NotImplementedError

    def make_silent_backend(self) -> Optional[AxisBackend]:
        """Return a backend whose device never answers, or None if it cannot time out."""
        return None

    @pytest.fixture
    def backend(self):
        b = self.make_backend()
        yield b
        b.close()

    def test_open_close_twice(self, backend):
        backend.open()
        backend.open()
        assert backend.is_open
        backend.read()
        backend.close()
        backend.close()
        assert not backend.is_open
        backend.open()
        assert isinstance(backend.read(), Feedback)
        backend.close()

    def test_closed_backend_refuses_io(self, backend):
        with pytest.raises(BackendStateError):
            backend.read()
        with pytest.raises(BackendStateError):
            backend.write_command(0.0, 0.0)
        with pytest.raises(BackendStateError):
            backend.enable()

    def test_disabled_output_is_zero(self, backend):
        backend.open()
        assert not backend.enabled
        assert backend.write_command(1.0, 0.0) == 0.0
        assert backend.read().applied_force_n == 0.0

    def test_enable_applies_quantised_force(self, backend):
        backend.open()
        backend.enable()
        applied = backend.write_command(1.0, 0.0)
        assert applied == backend.dac.applied_force_n(1.0)
        assert abs(applied - 1.0) <= backend.dac.lsb_n / 2.0
        assert backend.read().applied_force_n == applied

    def test_clamping(self, backend):
        backend.open()
        backend.enable()
        applied = backend.write_command(100.0, 0.0)
        assert applied == backend.dac.applied_force_n(FORCE_LIMIT_N)
        applied = backend.write_command(-100.0, 0.0)
        assert applied == backend.dac.applied_force_n(-FORCE_LIMIT_N)
        assert backend.counters['clamped'] == 2

    def test_ticks_advance_one_per_command(self, backend):
        backend.open()
        first = backend.read().tick
        for _ in range(3):
            backend.write_command(0.0, 0.0)
        assert backend.read().tick == first + 3

    def test_watchdog_arms_at_enable_and_trips(self, backend):
        backend.open()
        backend.enable(5.0)
        assert not backend.check_watchdog(5.0 + 0.5 * WATCHDOG_S)
        assert backend.check_watchdog(5.0 + 1.5 * WATCHDOG_S), 'armed at enable, no command'
        assert backend.fault == 'watchdog'
        backend.reset_fault()
        backend.enable(5.0, first_command_s=10 * WATCHDOG_S)  # a longer wait for the first
        assert not backend.check_watchdog(5.0 + 5 * WATCHDOG_S)
        assert backend.check_watchdog(5.0 + 11 * WATCHDOG_S)
        backend.reset_fault()
        backend.enable()
        assert not backend.check_watchdog(100.0), 'enable without a time: armed at a command'
        backend.feed_watchdog(10.0)
        backend.write_command(1.0, 10.0)
        assert not backend.check_watchdog(10.0 + 0.5 * WATCHDOG_S)
        assert backend.check_watchdog(10.0 + 1.5 * WATCHDOG_S)
        assert backend.fault == 'watchdog'
        assert not backend.enabled
        assert backend.write_command(1.0, 10.1) == 0.0
        assert backend.counters['watchdog_trips'] == 3

    def test_watchdog_trips_inside_write(self, backend):
        backend.open()
        backend.enable()
        backend.feed_watchdog(0.0)
        assert backend.write_command(1.0, 0.0) != 0.0
        assert backend.write_command(1.0, 2.0 * WATCHDOG_S) == 0.0
        assert backend.fault == 'watchdog'

    def test_estop_latches_until_reset(self, backend):
        backend.open()
        backend.enable()
        backend.estop()
        assert backend.fault == 'estop' and not backend.enabled
        assert backend.write_command(1.0, 0.0) == 0.0
        with pytest.raises(BackendStateError):
            backend.enable()
        backend.reset_fault()
        assert backend.fault is None and not backend.enabled
        backend.enable()
        assert backend.write_command(1.0, 0.0) != 0.0

    def test_non_finite_command_faults(self, backend):
        backend.open()
        backend.enable()
        assert backend.write_command(math.nan, 0.0) == 0.0
        assert backend.fault == 'non-finite command'

    def test_set_zero_refused_while_enabled(self, backend):
        backend.open()
        for _ in range(5):
            backend.write_command(0.0, 0.0)
        backend.set_zero()
        assert backend.read().position_m == 0.0
        backend.enable()
        with pytest.raises(BackendStateError):
            backend.set_zero()

    def test_diagnostics_report_state(self, backend):
        backend.open()
        backend.enable()
        backend.write_command(100.0, 0.0)
        d = backend.diagnostics()
        assert d['backend'] == backend.name
        assert d['enabled'] == 'True'
        assert d['clamped'] == '1'
        assert all(isinstance(v, str) for v in d.values())

    def test_timeout(self):
        silent = self.make_silent_backend()
        if silent is None:
            pytest.skip('this backend cannot time out')
        try:
            silent.open()
            with pytest.raises(BackendTimeoutError):
                silent.read()
            assert isinstance(BackendTimeoutError('x'), BackendError)
        finally:
            silent.close()
