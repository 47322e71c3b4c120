"""Issue 18's controller modes: refusals, bumpless switching, bit-for-bit repeatability."""

import math

from friction_drive_axis.core.config.axis import AxisConfig
from friction_drive_axis.core.config.controller import CONTROLLER_MODES, ControllerConfig
from friction_drive_axis.core.config.params_file import with_overrides
from friction_drive_axis.core.config.schema import from_flat
from friction_drive_axis.core.control.controller import AxisController
from friction_drive_axis.core.control.rest_loop import analyse
from friction_drive_axis.core.plant.model import FrictionDrivePlant
from friction_drive_axis.core.simulation.closed_loop import simulate
from friction_drive_axis.core.simulation.study import frictionless, with_controller
from friction_drive_axis.core.steps.plans import make_plan, step_sizes
from friction_drive_axis.errors import ConfigurationError
import numpy as np
import pytest

NOISE_FREE = {'shared.encoder.preset': 'custom', 'shared.encoder.noise_std_m': 0.0,
              'shared.encoder.resolution_m': 1e-15, 'shared.dac_bits': 24}
#: the modes issue 18 added (besides PID and today's IMC)
NEW_MODES = ('pid+sched', 'ff+dob', 'ff+ki', 'pid+friction')


def mode(name):
    """Return the overrides of a named mode."""
    return {f'controller.{k}': v for k, v in CONTROLLER_MODES[name].items()}


class Loop:
    """Controller on the plant in the lockstep order."""

    def __init__(self, overrides, noise_free=True):
        cfg = with_overrides(AxisConfig(), {**(NOISE_FREE if noise_free else {}), **overrides})
        self.cfg = cfg
        self.plant = FrictionDrivePlant(cfg.driver.plant, cfg.shared)
        self.ctrl = AxisController(cfg.shared, cfg.controller)
        self.ctrl.reset(self.plant.output())
        self.x, self.u = [], []

    def run(self, ticks, target):
        for _ in range(ticks):
            u = self.ctrl.update(self.plant.output(), target, self.plant.applied_force_n)
            self.plant.apply(u)
            self.x.append(self.plant.position_m)
            self.u.append(self.plant.applied_force_n)

    def reconfigure(self, overrides):
        self.ctrl.reconfigure(with_overrides(self.cfg, overrides).controller)


def step_at(u, k):
    """Return (the output change at sample k, the largest change over the second before)."""
    du = np.abs(np.diff(np.asarray(u)))
    return float(du[k - 1]), float(np.max(du[k - 2001:k - 1]))


@pytest.mark.parametrize('key, value, imc, field', [
    ('controller.imc.rest_cutoff_hz', 600.0, True, 'imc.rest_cutoff_hz'),
    ('controller.friction.integral_gain_n_per_m_s', 3e9, False,
     'friction.integral_gain_n_per_m_s'),
    ('controller.friction.integral_gain_n_per_m_s', 2.1e9, True,
     'friction.integral_gain_n_per_m_s'),
])
def test_bad_values_are_refused_with_the_reason(key, value, imc, field):
    with pytest.raises(ConfigurationError) as err:
        with_overrides(AxisConfig(), {key: value, 'controller.imc.enabled': imc})
    assert field in str(err.value)
    loop = Loop(mode('pid+imc' if imc else 'pid'))
    with pytest.raises(ConfigurationError):  # refused live too, the running loop unchanged
        loop.reconfigure({key: value, 'controller.imc.enabled': imc})
    assert loop.ctrl.config == loop.cfg.controller


def test_schedule_hold_shorter_than_its_blend_and_out_of_range_values_are_refused():
    with pytest.raises(ConfigurationError, match='blend_up_s'):
        with_overrides(AxisConfig(), {'controller.imc.rest_cutoff_hz': 40.0,
                                      'controller.imc.move_hold_s': 0.001,
                                      'controller.imc.blend_up_s': 0.01})
    for bad in ({'friction.stiffness_n_per_m': 0.0}, {'friction.rolling_resistance_n': -1.0},
                {'imc.rest_cutoff_hz': -1.0}, {'friction.scale_velocity_m_s': 0.0}):
        with pytest.raises(ConfigurationError):
            from_flat(ControllerConfig, bad)


def test_engaging_the_imc_suspends_the_stiffness_integrator_bumplessly():
    loop = Loop(mode('pid+friction'))
    loop.run(3000, 25e-9)
    held = loop.ctrl.friction.stiffness_i_n
    assert held != 0.0
    loop.ctrl.set_imc(True)
    loop.run(2000, 25e-9)
    assert loop.ctrl.imc.engaged and loop.ctrl.friction.stiffness_i_n == 0.0
    jump, before = step_at(loop.u, 3000)
    assert jump <= before, (jump, before)
    loop.ctrl.set_imc(False)
    loop.run(2000, 25e-9)
    assert loop.ctrl.friction.stiffness_i_n != 0.0  # running again, from zero


@pytest.mark.parametrize('base, name', [('pid+imc', n) for n in NEW_MODES] + [
    ('pid', 'ff+ki'), ('pid', 'pid+friction'), ('pid+friction', 'ff+ki')])
def test_switching_a_mode_on_and_off_at_rest_is_bumpless(name, base):
    # (engaging an observer mode from a mode without the IMC is today's IMC hand-over, which
    # steps by ~1 mN when the axis still creeps: the slow mean of the applied force lags it)
    loop = Loop(mode(base))
    loop.run(3000, 50e-9)   # a step, then holding the pre-rolling force
    loop.reconfigure(mode(name))
    loop.run(3000, 50e-9)
    loop.reconfigure(mode(base))
    loop.run(2500, 50e-9)
    for k in (3000, 6000):
        jump, before = step_at(loop.u, k)
        assert jump <= before, (k, jump, before)
    if base == 'pid+imc':  # (PID alone is still creeping toward the target: no bump either)
        assert np.max(np.abs(np.array(loop.x[2500:]) - 50e-9)) < 1e-9


@pytest.mark.parametrize('name', NEW_MODES)
def test_switching_with_encoder_noise_respects_the_rule(name):
    loop = Loop(mode('pid+imc'), noise_free=False)
    loop.run(3000, 25e-9)
    loop.reconfigure(mode(name))
    loop.run(3000, 25e-9)
    loop.reconfigure(mode('pid+imc'))
    loop.run(2500, 25e-9)
    jump, before = step_at(loop.u, 3000)
    assert jump <= before, (jump, before)
    # back to the IMC, whose own noise is larger than a quiet mode's: the change at the
    # switch is no larger than the IMC's changes in the second after it (no step of its own;
    # the deterministic part is the noise-free test's)
    jump, _ = step_at(loop.u, 6000)
    after = float(np.max(np.abs(np.diff(np.asarray(loop.u[6000:8000])))))
    assert jump <= after, (jump, after)


def test_the_scheduled_hand_overs_have_no_deterministic_step():
    loop = Loop(mode('pid+sched'))
    for target in (0.0, 25e-9, 0.0, 25e-9):
        loop.run(2000, target)
    hold = round(loop.cfg.controller.imc.move_hold_s * 2000)
    for k0 in (2000, 4000, 6000):  # move -> rest, after the hold; the step itself is a move
        jump, before = step_at(loop.u, k0 + hold + 1)
        assert jump <= before, (k0, jump, before)


@pytest.mark.parametrize('name', NEW_MODES)
def test_every_mode_is_deterministic_bit_for_bit(name):
    cfg = with_controller(AxisConfig(), name)
    plan = make_plan(step_sizes('reverse', 25e-9, 2), 0.3, start_s=0.1)
    a, b = simulate(cfg, plan), simulate(cfg, plan)
    assert np.array_equal(a.x_true_m, b.x_true_m) and np.array_equal(a.applied_n, b.applied_n)


def t50(x, k0, x0, size):
    idx = np.flatnonzero((np.asarray(x[k0:]) - x0) / size >= 0.5)
    return idx[0] if idx.size else math.inf


def test_an_exact_feedforward_makes_the_friction_plant_follow_the_frictionless_loop():
    ff = Loop({**mode('pid'), 'controller.friction.feedforward': True})
    nom = Loop({**mode('pid'), 'driver.plant.friction.model': 'none'})
    pid = Loop(mode('pid'))
    for loop in (ff, nom, pid):
        loop.run(100, 0.0)
        loop.run(1000, 25e-9)
    t_ff, t_nom, t_pid = (t50(lp.x, 100, 0.0, 25e-9) for lp in (ff, nom, pid))
    assert abs(t_ff - t_nom) <= 1 and t_pid > t_nom + 100


def test_the_nominal_run_switches_the_friction_model_off():
    cfg = frictionless(with_controller(AxisConfig(), 'pid+friction'))
    fr = cfg.controller.friction
    assert cfg.driver.plant.friction.model == 'none'
    assert not fr.feedforward and fr.integral_gain_n_per_m_s == 0.0


def test_the_stiffness_integrator_rejects_a_constant_load_at_rest():
    results = {}
    for name in ('pid', 'pid+friction'):
        loop = Loop({**mode(name), 'driver.plant.load.amplitude_n': 0.0})
        loop.run(2000, 25e-9)
        ctrl = loop.ctrl
        results[name] = ctrl
    assert results['pid+friction'].friction.stiffness_i_n != 0.0
    assert results['pid'].friction.model is None


def test_noise_shaping_carries_the_quantisation_error():
    loop = Loop({**mode('pid'), 'controller.dac_noise_shaping': True}, noise_free=False)
    loop.run(500, 25e-9)
    shaper = loop.ctrl.shaper
    lsb = 2.0 * loop.ctrl.dac.force_max_n / 2 ** loop.cfg.shared.dac_bits
    assert 0.0 < abs(shaper.error_n) <= lsb


def test_the_stiffness_integrator_needs_the_pre_rolling_spring():
    cfg = with_controller(AxisConfig(), 'pid+friction')
    assert analyse(cfg, 2.0e6)['stable'] and analyse(cfg, 0.7 * 2.0e6)['stable']
    assert analyse(cfg, 2.0e6, delay_samples=1)['stable']  # a command one sample late
    assert not analyse(cfg, 0.0)['stable']
    assert analyse(with_controller(AxisConfig(), 'pid+imc'), 0.0)['stable']
