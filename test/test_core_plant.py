"""The simulated friction drive: exact linear part, reproducibility, numerics that converge."""

import math

from friction_drive_axis.core.config import AxisConfig, PlantConfig, SharedConfig
from friction_drive_axis.core.params_file import with_overrides
from friction_drive_axis.core.plans import make_plan, step_sizes
from friction_drive_axis.core.plant import FrictionDrivePlant, plant_matrices
from friction_drive_axis.core.schema import from_flat
from friction_drive_axis.core.simulation import simulate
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
    """Noise-free, the default sub-step (100 us) agrees with a 5 us one to 0.1 nm."""
    plan = make_plan(step_sizes('reverse', 25e-9, 3), 0.3, start_s=0.1)
    runs = []
    for h in (5e-6, 100e-6):
        cfg = with_overrides(AxisConfig(), {**NOISE_FREE, 'driver.plant.substep_max_s': h})
        runs.append(simulate(cfg, plan).x_true_m)
    assert np.max(np.abs(runs[0] - runs[1])) < 0.1e-9
    assert np.ptp(runs[0]) > 20e-9  # the steps did happen


def test_substep_count_follows_the_rate():
    assert FrictionDrivePlant(PlantConfig(), SharedConfig()).substeps == 5
    assert FrictionDrivePlant(PlantConfig(), SharedConfig(rate_hz=10000.0)).substeps == 1
