"""The paper's design procedure, eqs. (1)-(9), against hand values and consistency checks."""

import math

from friction_drive_axis.core import design
from friction_drive_axis.core.config.axis import AxisConfig
from friction_drive_axis.core.config.controller import CONTROLLER_MODES
import numpy as np
import pytest
from scipy.integrate import quad

E, NU, MU, RE, PZ = 210e9, 0.3, 0.15, 0.01, 370.0


def test_hertz_contact_of_the_reference_design():
    a = design.hertz_radius_m(PZ, RE, E, NU)
    assert a == pytest.approx(0.289e-3, rel=2e-3)
    mean, peak = design.hertz_pressures_pa(PZ, a)
    assert peak == pytest.approx(2.12e9, rel=3e-3) and peak == 1.5 * mean


def test_mindlin_stiffness_two_contacts_and_softening():
    a = design.hertz_radius_m(PZ, RE, E, NU)
    k = 2 * design.mindlin_stiffness_n_per_m(E, NU, a, 2.0)
    assert k == pytest.approx(109.7e6, rel=2e-3)
    assert design.mindlin_softening(0.5, MU, PZ) == pytest.approx(0.997, abs=5e-4)
    assert design.mindlin_softening(15.0, MU, PZ) == pytest.approx(0.90, abs=5e-3)
    assert design.mindlin_softening(MU * PZ, MU, PZ) == 0.0


def test_shear_stress_integrates_to_the_reaction_force():
    a = design.hertz_radius_m(PZ, RE, E, NU)
    px = 15.0
    a0 = design.stick_radius_m(a, px, MU, PZ)
    total, _ = quad(lambda r: design.shear_stress_pa(r, a, a0, MU, PZ) * 2.0 * math.pi * r,
                    0.0, a, points=[a0], limit=200)
    assert total == pytest.approx(design.reaction_force_n(a, a0, MU, PZ), rel=1e-6)
    assert design.reaction_force_n(a, a0, MU, PZ) == pytest.approx(px, rel=1e-9)


def test_time_constant_dac_and_minimum_stiffness():
    assert design.tau_sys_s(10.0, 110e6) == pytest.approx(1.894e-3, rel=1e-3)
    assert design.dac_force_increment_n(30.0, 16) == 30.0 / 65536
    k_min = design.minimum_stiffness_n_per_m(30.0, 16, 1e-9)
    assert k_min == pytest.approx(30.0 / 65536 / 1e-9)
    # eq. (9) is eq. (8) through eq. (1): the DAC increment on K_min deflects by delta_k
    assert design.disturbance_error_m(design.dac_force_increment_n(30.0, 16), k_min) == \
        pytest.approx(1e-9)


def test_roller_radius_and_lead():
    step = 2 * math.pi / 4096
    r = design.roller_radius_for_resolution_m(25e-9, step)
    assert r * step == pytest.approx(25e-9)
    assert design.travel_per_revolution_m(0.01) == pytest.approx(0.0628, rel=1e-3)
    assert design.travel_per_revolution_m(0.01, 10.0) == pytest.approx(
        0.0628318 * math.tan(math.radians(10.0)), rel=1e-5)


def test_report_uses_the_configured_axis():
    rows = design.design_report(AxisConfig())
    by_name = {r.name: r for r in rows}
    assert by_name['tau_sys = 2 pi sqrt(M / K)'].value == pytest.approx(1.894e-3, rel=1e-3)
    assert by_name['peak Hertz pressure'].note == 'OK'
    assert {r.equation for r in rows} >= {str(k) for k in range(1, 10)}
    assert all(np.isfinite(r.value) for r in rows)


def test_dac_increment_row_is_one_code_of_the_bipolar_dac():
    from friction_drive_axis.core.plant.actuator import ForceDac
    config = AxisConfig()
    shared = config.shared
    rows = {r.name: r for r in design.design_report(config)}
    dac = ForceDac(shared.dac_bits, shared.current_max_a, shared.force_constant_n_per_a)
    increment = rows['DAC force increment'].value
    assert increment * config.design.servo_factor == pytest.approx(dac.lsb_n, rel=1e-12)
    # eq. (9) through eq. (1): that increment on K_min deflects by the error budget
    assert increment / rows['minimum stiffness'].value == pytest.approx(
        config.design.error_budget_m, rel=1e-12)


@pytest.mark.parametrize('bits', [12, 14, 16])
def test_eq9_against_sigma0_matches_the_simulator(bits):
    """
    Eq. (9) against the stiffness at rest (sigma0) predicts what ``simulate`` shows.

    PID + IMC with a noise-free encoder, 2-3 s after a 25 nm step: a true peak-to-peak above
    2 nm is a DAC limit cycle (12 and 14 bits), below it none (16 bits). Against K_T alone
    eq. (9) passes at every one of these widths.
    """
    from friction_drive_axis.core.config.params_file import with_overrides
    from friction_drive_axis.core.simulation.closed_loop import simulate
    from friction_drive_axis.core.steps.plans import make_plan
    config = with_overrides(AxisConfig(), {
        **{f'controller.{k}': v for k, v in CONTROLLER_MODES['pid+imc'].items()},
        'shared.dac_bits': bits, 'shared.encoder.preset': 'custom',
        'shared.encoder.noise_std_m': 0.0, 'shared.encoder.resolution_m': 1e-12})
    rows = {r.name: r for r in design.design_report(config)}
    assert 'meets' in rows['minimum stiffness'].note  # K_T is no limit here
    expected = design.dac_limit_cycle_expected(config)
    assert ('FAILS' in rows['minimum stiffness vs sigma0 at rest'].note) == expected
    run = simulate(config, make_plan([25e-9], 3.0, start_s=0.2))
    at_rest = (run.t_s > 2.2) & (run.t_s <= 3.2)
    peak_to_peak = np.ptp(run.x_true_m[at_rest])
    assert (peak_to_peak > design.LIMIT_CYCLE_PP_M) == expected, peak_to_peak
    assert expected == (bits < 16)
