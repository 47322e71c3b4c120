"""The IMC compensator: exact modelling error on the rigid plant, sign, warm-up, delay, clamp."""

from friction_drive_axis.core.config.controller import ImcConfig
from friction_drive_axis.core.control.imc import ImcCompensator
import numpy as np
import pytest

RATE = 2000.0
TS = 1.0 / RATE
M = 10.2


class RigidMass:
    """x'' = (u - d) / M under zero-order hold, advanced exactly."""

    def __init__(self, disturbance_n=0.0):
        self.x = self.v = 0.0
        self.d = disturbance_n

    def apply(self, u):
        a = (u - self.d) / M
        self.x += self.v * TS + 0.5 * a * TS * TS
        self.v += a * TS


@pytest.mark.parametrize('delay', [0, 1, 3])
def test_modelling_error_is_zero_on_the_rigid_plant(delay):
    imc = ImcCompensator(ImcConfig(enabled=False), RATE, M, delay)
    plant = RigidMass()
    imc.reset(0.0)
    rng = np.random.default_rng(1)
    queue = [0.0] * delay
    errors = []
    for k in range(400):
        imc.update(plant.x)
        if k > delay + 2:
            errors.append(imc.a_pred - imc.a_meas)
        u = float(rng.uniform(-1.0, 1.0))
        imc.record(u)
        queue.append(u)
        plant.apply(queue.pop(0))
    assert np.max(np.abs(errors)) < 1e-9 * np.max(np.abs([imc.a_pred, 1.0 / M]))


def test_estimate_converges_to_the_disturbance_and_compensation_cancels_it():
    imc = ImcCompensator(ImcConfig(enabled=True, cutoff_hz=200.0, warmup_s=0.0, limit_n=10.0),
                         RATE, M, 0)
    plant = RigidMass(disturbance_n=0.8)
    imc.reset(0.0)
    for k in range(400):
        u = imc.update(plant.x)
        imc.record(u)
        plant.apply(u)
        if k == 299:
            v_before = plant.v
    # eps > 0 (less acceleration than predicted) -> force added: the estimate is +0.8 N
    assert imc.estimate_n == pytest.approx(0.8, rel=1e-6)
    assert imc.compensation_n == imc.estimate_n
    # net force ~0: the carriage no longer accelerates (it keeps the speed of the transient)
    assert abs(plant.v - v_before) < 1e-9


def test_warm_up_holds_the_compensation_at_zero():
    imc = ImcCompensator(ImcConfig(enabled=True, warmup_s=0.01), RATE, M, 0)
    plant = RigidMass(disturbance_n=0.5)
    imc.reset(0.0)
    comps = []
    for _ in range(40):
        comps.append(imc.update(plant.x))
        imc.record(comps[-1])
        plant.apply(comps[-1])
    assert comps[:20] == [0.0] * 20 and not imc.warming_up
    assert all(c != 0.0 for c in comps[21:]) and imc.engaged


def test_disabled_observer_still_estimates():
    imc = ImcCompensator(ImcConfig(enabled=False, warmup_s=0.0), RATE, M, 0)
    plant = RigidMass(disturbance_n=0.3)
    imc.reset(0.0)
    for _ in range(400):
        assert imc.update(plant.x) == 0.0
        imc.record(0.0)
        plant.apply(0.0)
    assert imc.estimate_n == pytest.approx(0.3, rel=1e-3)
    assert imc.estimate_mean_n == pytest.approx(0.3, rel=0.2)


def test_estimate_is_clamped():
    imc = ImcCompensator(ImcConfig(enabled=True, limit_n=0.1, warmup_s=0.0), RATE, M, 0)
    plant = RigidMass(disturbance_n=5.0)
    imc.reset(0.0)
    for _ in range(200):
        u = imc.update(plant.x)
        imc.record(u)
        plant.apply(u)
    assert imc.estimate_n == 0.1
    assert 'cutoff=300 Hz' in repr(imc)
