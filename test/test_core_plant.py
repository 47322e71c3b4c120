"""The simulated friction drive: exact linear part, reproducibility, numerics that converge."""

import functools
import math

from friction_drive_axis.core.config.axis import AxisConfig
from friction_drive_axis.core.config.params_file import with_overrides
from friction_drive_axis.core.config.plant import PlantConfig
from friction_drive_axis.core.config.schema import from_flat
from friction_drive_axis.core.config.shared import SharedConfig
from friction_drive_axis.core.plant.model import FrictionDrivePlant, plant_matrices
from friction_drive_axis.core.simulation.closed_loop import simulate
from friction_drive_axis.core.steps.plans import make_plan, step_sizes
import numpy as np
import pytest
from scipy.integrate import solve_ivp

NOISE_FREE = {'shared.encoder.preset': 'custom', 'shared.encoder.noise_std_m': 0.0,
              'shared.encoder.resolution_m': 1e-15, 'shared.dac_bits': 24}


def frictionless(**plant):
    return from_flat(PlantConfig, {'friction.model': 'none', **plant})


def test_one_period_matches_a_tight_ode_solution():
    cfg = frictionless()
    plant = FrictionDrivePlant(cfg, SharedConfig())
    force = 3.0
    plant.apply(force)
    a, b = plant_matrices(cfg)
    i_dac = plant.dac.current_a(plant.dac.code(force))
    sol = solve_ivp(lambda t, z: a @ z + b @ [i_dac, 0.0], (0.0, plant.dt_s), np.zeros(5),
                    method='DOP853', rtol=1e-12, atol=1e-20)
    np.testing.assert_allclose(plant._state, sol.y[:, -1], rtol=1e-7, atol=1e-18)


def test_rigid_body_limit_under_constant_force():
    cfg = frictionless(viscous_damping_n_s_per_m=0.0)
    plant = FrictionDrivePlant(cfg, SharedConfig())
    force = plant.dac.applied_force_n(1.0)
    for _ in range(2000):
        plant.apply(1.0)
    m_eq = cfg.carriage_mass_kg + cfg.rotor_mass_kg
    t = plant.time_s
    # the current loop lags by tau_i, the contact deflects by F/K: both negligible here
    expected = force / m_eq * 0.5 * t ** 2
    assert plant.position_m == pytest.approx(expected, rel=2e-3)
    assert plant.applied_force_n == force


def test_current_loop_time_constant():
    cfg = frictionless()
    plant = FrictionDrivePlant(cfg, SharedConfig(rate_hz=20000.0))
    plant.apply(10.0)  # one 50 us period
    tau = 1.0 / (2.0 * math.pi * cfg.current_bandwidth_hz)
    i_dac = plant.dac.current_a(plant.dac.code(10.0))
    assert plant._state[4] == pytest.approx(i_dac * (1.0 - math.exp(-50e-6 / tau)), rel=1e-9)


def test_periodic_load_drives_the_free_carriage():
    cfg = frictionless(viscous_damping_n_s_per_m=0.0, **{'load.amplitude_n': 1.0,
                                                         'load.frequency_hz': 5.0})
    plant = FrictionDrivePlant(cfg, SharedConfig())
    for _ in range(400):
        plant.apply(0.0)
    m_eq = cfg.carriage_mass_kg + cfg.rotor_mass_kg
    w, t = 2.0 * math.pi * 5.0, plant.time_s
    expected = -(1.0 / m_eq) * (t / w - math.sin(w * t) / w ** 2)
    assert plant.position_m == pytest.approx(expected, rel=5e-3)


def test_same_seed_is_bit_identical_and_seeds_differ():
    def run(seed):
        plant = FrictionDrivePlant(from_flat(PlantConfig, {'seed': seed}), SharedConfig())
        out = []
        for k in range(3000):
            out.append(plant.output())
            plant.apply(0.02 * math.sin(k / 50.0))
        return out
    assert run(7) == run(7)
    assert run(7) != run(8)


def test_sub_step_convergence_in_closed_loop():
    """Noise-free, the default sub-step (250 us) agrees with a 5 us one to 0.02 nm."""
    plan = make_plan(step_sizes('reverse', 25e-9, 3), 0.3, start_s=0.1)
    runs = []
    for h in (5e-6, PlantConfig().substep_max_s):
        cfg = with_overrides(AxisConfig(), {**NOISE_FREE, 'driver.plant.substep_max_s': h})
        runs.append(simulate(cfg, plan).x_true_m)
    assert np.max(np.abs(runs[0] - runs[1])) < 0.02e-9
    assert np.ptp(runs[0]) > 20e-9  # the steps did happen


@functools.lru_cache(maxsize=None)
def _ring(substep):
    """Peak-to-peak position at 1 s and at 4 s after a 2 ms push of 0.5 N, force zero after."""
    plant = FrictionDrivePlant(from_flat(PlantConfig, {'substep_max_s': substep}),
                               SharedConfig())
    xs = []
    for k in range(8000):
        plant.apply(0.5 if k < 4 else 0.0)
        xs.append(plant.position_m)
    return np.ptp(xs[2000:2400]), np.ptp(xs[7600:])


@pytest.mark.parametrize('h', [PlantConfig().substep_max_s, 100e-6])
def test_free_carriage_rings_down_as_with_tiny_sub_steps(h):
    """
    A free carriage on the pre-rolling spring (~70 Hz, barely damped) must ring *down*.

    Holding the friction force over a sub-step (first order) delays it by h/2, which at 100 us
    kept a 100 nm oscillation alive indefinitely; the trapezoidal coupling does not.
    """
    late_ref = _ring(10e-6)
    late = _ring(h)
    assert late[1] < 0.25 * late[0]  # decays
    assert late[1] == pytest.approx(late_ref[1], rel=0.2)


def test_substep_count_follows_the_rate():
    assert FrictionDrivePlant(PlantConfig(), SharedConfig()).substeps == 2
    assert FrictionDrivePlant(PlantConfig(), SharedConfig(rate_hz=10000.0)).substeps == 1
