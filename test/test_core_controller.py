"""The axis controller: bumpless hand-overs, resets and live reconfiguration on the plant."""

from friction_drive_axis.core.config.axis import AxisConfig
from friction_drive_axis.core.config.controller import CONTROLLER_MODES, ControllerConfig
from friction_drive_axis.core.config.params_file import with_overrides
from friction_drive_axis.core.config.schema import from_flat
from friction_drive_axis.core.control.controller import AxisController
from friction_drive_axis.core.plant.model import FrictionDrivePlant
from friction_drive_axis.interface import CONTROLLER_STATE_FIELDS as STATE_FIELDS
import numpy as np
import pytest

NOISE_FREE = {'shared.encoder.preset': 'custom', 'shared.encoder.noise_std_m': 0.0,
              'shared.encoder.resolution_m': 1e-15, 'shared.dac_bits': 24}


class Loop:
    """Controller on the plant in the lockstep order, recording the true position."""

    def __init__(self, imc: bool, **overrides):
        mode = CONTROLLER_MODES['pid+imc' if imc else 'pid']
        cfg = with_overrides(AxisConfig(), {**NOISE_FREE,
                                            **{f'controller.{k}': v for k, v in mode.items()},
                                            **overrides})
        self.plant = FrictionDrivePlant(cfg.driver.plant, cfg.shared)
        self.ctrl = AxisController(cfg.shared, cfg.controller)
        self.ctrl.reset(self.plant.output())
        self.x = []
        self.u = []

    def run(self, ticks: int, target: float):
        for _ in range(ticks):
            u = self.ctrl.update(self.plant.output(), target)
            self.plant.apply(u)
            self.x.append(self.plant.position_m)
            self.u.append(self.ctrl.applied_n)


def force_jump(loop, k):
    """Change of the applied force across sample k."""
    return abs(loop.u[k] - loop.u[k - 1])


def test_engaging_the_imc_while_holding_is_bumpless():
    loop = Loop(imc=False)
    loop.run(4000, 100e-9)  # PID alone: the integrator ends up holding the pre-rolling force
    held = loop.ctrl.pid.integral
    assert held > 0.1
    loop.ctrl.set_imc(True)
    loop.run(400, 100e-9)
    jump = force_jump(loop, 4000)
    assert jump < 0.005 * held
    assert abs(loop.ctrl.pid.integral) < 0.1 * held  # handed over to the IMC
    assert np.max(np.abs(np.array(loop.x[4000:]) - 100e-9)) < 2e-9


def test_disengaging_the_imc_is_bumpless():
    loop = Loop(imc=True)
    loop.run(2000, 200e-9)
    loop.ctrl.set_imc(False)
    loop.run(400, 200e-9)
    jump = force_jump(loop, 2000)
    assert jump < 0.02 * abs(loop.u[1999])
    assert np.max(np.abs(np.array(loop.x[2000:]) - 200e-9)) < 2.0e-9


def test_engaging_is_bumpless_when_the_held_force_exceeds_the_imc_clamp():
    loop = Loop(imc=False, **{'controller.imc.limit_n': 0.05})
    loop.run(4000, 100e-9)
    held = loop.ctrl.pid.integral
    assert held > 0.1  # above the clamp: the IMC can take over only 0.05 N of it
    loop.ctrl.set_imc(True)
    loop.run(400, 100e-9)
    assert force_jump(loop, 4000) < 0.005 * held
    assert loop.ctrl.pid.integral == pytest.approx(held - 0.05, abs=0.02 * held)
    assert np.max(np.abs(np.array(loop.x[4000:]) - 100e-9)) < 2e-9


@pytest.mark.parametrize('imc, warmup_s', [(False, 0.05), (True, 0.05), (True, 0.0)])
def test_reset_with_the_held_force_is_bumpless(imc, warmup_s):
    loop = Loop(imc=imc, **{'controller.imc.warmup_s': warmup_s})
    loop.run(4000, 100e-9)
    y = loop.plant.output()
    loop.ctrl.reset(y, loop.ctrl.held_force_n())
    assert loop.ctrl.target_m == y
    loop.run(400, y)
    jump = force_jump(loop, 4000)
    assert jump < 0.02 * abs(loop.u[3999])
    x = np.array(loop.x[4000:])
    assert np.max(np.abs(x - x[0])) < 2e-9


def test_reconfigure_keeps_state_and_is_bumpless():
    loop = Loop(imc=True)
    loop.run(1000, 50e-9)
    new = from_flat(ControllerConfig, {**CONTROLLER_MODES['pid+imc'], 'imc.cutoff_hz': 250.0,
                                       'pid.kp_n_per_m': 2.0e5})
    loop.ctrl.reconfigure(new)
    assert loop.ctrl.pid.config.kp_n_per_m == 2.0e5
    assert loop.ctrl.imc.config.cutoff_hz == 250.0 and not loop.ctrl.imc.warming_up
    loop.run(600, 50e-9)
    assert loop.ctrl.imc.engaged
    assert np.max(np.abs(np.array(loop.x[1000:]) - 50e-9)) < 2e-9


def test_state_snapshot_has_the_documented_layout():
    loop = Loop(imc=True)
    loop.run(200, 10e-9)
    state = loop.ctrl.state()
    assert tuple(state.__dataclass_fields__) == STATE_FIELDS
    assert state.target_m == 10e-9 and state.applied_n == loop.u[-1]
    assert state.output_n == pytest.approx(state.p_term_n + state.i_term_n + state.d_term_n
                                           + state.feedforward_n + state.imc_compensation_n)
