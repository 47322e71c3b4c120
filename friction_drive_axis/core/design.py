"""
The paper's design procedure (section 4, eqs. 1-9) as plain functions, and a report.

Symbols follow the paper: E Young's modulus, eta (nu) Poisson's ratio, mu_g friction coefficient,
a contact radius, P_z normal preload and P_x tangential force per contact, Phi the geometry factor
of Mindlin's formula. Everything is SI.

Eq. (9) is checked twice: against the contact stiffness K_T, as the paper does, and against the
stiffness that holds the carriage *at rest*, the pre-rolling stiffness sigma0 of the friction
(2 N/um against 110 N/um): one DAC code moves a carriage at rest by ``Delta_F / sigma0``, and
when eq. (9) fails against sigma0 (``K_min > sigma0``) PID + IMC hunts between DAC codes -- a
limit cycle, a true peak-to-peak above 2 nm at rest with a noise-free encoder (12 and 14 bits
here; 16 bits holds; ``test_core_design.py`` checks the verdict against ``simulate``).

Two readings of the paper are made explicit:

* eq. (6) prints ``R = Delta_P Delta_Phi``; dimensionally the roller radius whose encoder step
  ``Delta_Phi`` [rad] moves the surface by the required resolution ``Delta_P`` is
  ``R = Delta_P / Delta_Phi`` -- that is what is computed;
* eq. (8)'s ``f(tau_sys, tau_servo)`` is left open by the paper; it is the ``servo_factor``
  input (1 = no benefit from the servo loop, the conservative choice).
"""

from dataclasses import asdict, dataclass
import math
from typing import Dict, List, Tuple

from friction_drive_axis.core.config.axis import AxisConfig
from friction_drive_axis.core.config.design import DesignConfig


def disturbance_error_m(force_n: float, stiffness_n_per_m: float) -> float:
    """Eq. (1): error ``delta_K = F_delta / K_T`` a disturbance force causes."""
    return force_n / stiffness_n_per_m


def effective_modulus_pa(young_modulus_pa: float, poisson_ratio: float) -> float:
    """Contact modulus E* of two bodies of the same material, ``E / (2 (1 - nu^2))``."""
    return young_modulus_pa / (2.0 * (1.0 - poisson_ratio ** 2))


def hertz_radius_m(preload_n: float, effective_radius_m: float, young_modulus_pa: float,
                   poisson_ratio: float) -> float:
    """Hertz radius of a circular contact, ``a = (3 P R / (4 E*))^(1/3)``."""
    e_star = effective_modulus_pa(young_modulus_pa, poisson_ratio)
    return (3.0 * preload_n * effective_radius_m / (4.0 * e_star)) ** (1.0 / 3.0)


def hertz_pressures_pa(preload_n: float, radius_a_m: float,
                       radius_b_m: float = math.nan) -> Tuple[float, float]:
    """
    Eq. (5): mean pressure ``P_z / (pi a b)`` and the Hertz peak (1.5 times the mean).

    :param radius_b_m: second semi-axis; a circular contact (b = a) when nan.
    """
    b = radius_a_m if math.isnan(radius_b_m) else radius_b_m
    mean = preload_n / (math.pi * radius_a_m * b)
    return mean, 1.5 * mean


def mindlin_softening(tangential_n: float, friction_coefficient: float,
                      preload_n: float) -> float:
    """Mindlin's softening factor ``(1 - P_x / (mu_g P_z))^(1/3)``; 0 at gross slip."""
    ratio = tangential_n / (friction_coefficient * preload_n)
    return (1.0 - ratio) ** (1.0 / 3.0) if ratio < 1.0 else 0.0


def mindlin_stiffness_n_per_m(young_modulus_pa: float, poisson_ratio: float, radius_a_m: float,
                              geometry_factor: float, tangential_n: float = 0.0,
                              friction_coefficient: float = 1.0,
                              preload_n: float = math.inf) -> float:
    """Eq. (2): one contact's stiffness ``4 E a / ((2 - eta)(1 + eta) Phi)`` x softening."""
    base = 4.0 * young_modulus_pa * radius_a_m / (
        (2.0 - poisson_ratio) * (1.0 + poisson_ratio) * geometry_factor)
    return base * mindlin_softening(tangential_n, friction_coefficient, preload_n)


def stick_radius_m(radius_a_m: float, tangential_n: float, friction_coefficient: float,
                   preload_n: float) -> float:
    """Radius a_0 of the stick zone, from eq. (4): ``a_0 = a (1 - T / (mu_g P_z))^(1/3)``."""
    return radius_a_m * mindlin_softening(tangential_n, friction_coefficient, preload_n)


def shear_stress_pa(rho_m: float, radius_a_m: float, stick_a0_m: float,
                    friction_coefficient: float, preload_n: float) -> float:
    """Eq. (3): Cattaneo-Mindlin tangential stress at distance ``rho`` from the centre."""
    if rho_m >= radius_a_m:
        return 0.0
    q = 1.5 * friction_coefficient * preload_n / (math.pi * radius_a_m ** 2)
    tau = q * math.sqrt(1.0 - (rho_m / radius_a_m) ** 2)
    if rho_m < stick_a0_m:
        tau -= q * (stick_a0_m / radius_a_m) * math.sqrt(1.0 - (rho_m / stick_a0_m) ** 2)
    return tau


def reaction_force_n(radius_a_m: float, stick_a0_m: float, friction_coefficient: float,
                     preload_n: float) -> float:
    """Eq. (4): ``T_x = mu_g P_z (1 - a_0^3 / a^3)``."""
    return friction_coefficient * preload_n * (1.0 - (stick_a0_m / radius_a_m) ** 3)


def roller_radius_for_resolution_m(required_resolution_m: float,
                                   encoder_step_rad: float) -> float:
    """Eq. (6), read dimensionally: ``R = Delta_P / Delta_Phi``."""
    return required_resolution_m / encoder_step_rad


def tau_sys_s(mass_kg: float, stiffness_n_per_m: float) -> float:
    """Eq. (7): system time constant ``2 pi sqrt(M / K)``."""
    return 2.0 * math.pi * math.sqrt(mass_kg / stiffness_n_per_m)


def dac_force_increment_n(force_max_n: float, bits: int, servo_factor: float = 1.0) -> float:
    """Eq. (8): ``Delta_F = F_max / (2^N f)``."""
    return force_max_n / (2 ** bits * servo_factor)


def minimum_stiffness_n_per_m(force_max_n: float, bits: int, error_m: float,
                              servo_factor: float = 1.0) -> float:
    """Eq. (9): ``K > F_max / (2^N delta_k f)``."""
    return force_max_n / (2 ** bits * error_m * servo_factor)


#: a true peak-to-peak at rest above this is a limit cycle (the design verdict's criterion)
LIMIT_CYCLE_PP_M = 2e-9


def dac_limit_cycle_expected(config: AxisConfig) -> bool:
    """
    Tell whether eq. (9) fails against the pre-rolling stiffness sigma0 (a DAC limit cycle).

    ``K_min = 2 F_max / (2^N delta_k f) > sigma0``; False without pre-rolling friction.
    """
    plant, d = config.driver.plant, config.design
    if plant.friction.model == 'none':
        return False
    k_min = minimum_stiffness_n_per_m(2.0 * config.shared.force_max_n, config.shared.dac_bits,
                                      d.error_budget_m, d.servo_factor)
    return k_min > plant.friction.initial_stiffness_n_per_m


def travel_per_revolution_m(roller_radius_m: float, twist_angle_deg: float = 0.0) -> float:
    """Lead of the drive: ``pi D`` (conventional) or ``pi D tan(theta)`` (angular drive)."""
    lead = math.pi * 2.0 * roller_radius_m
    return lead * math.tan(math.radians(twist_angle_deg)) if twist_angle_deg else lead


@dataclass(frozen=True)
class DesignRow:
    """One line of the design report."""

    equation: str
    name: str
    value: float
    unit: str
    note: str = ''


def design_report(config: AxisConfig) -> List[DesignRow]:
    """
    Evaluate eqs. (1)-(9) for the configured axis.

    Contact geometry and the design targets come from the ``design`` section; mass, roller,
    stiffness, servo rate and DAC from the same sections the simulator uses.
    """
    d: DesignConfig = config.design
    plant, shared = config.driver.plant, config.shared
    f_max = shared.force_max_n
    a = hertz_radius_m(d.preload_n, d.effective_radius_m, d.young_modulus_pa, d.poisson_ratio)
    p_mean, p0 = hertz_pressures_pa(d.preload_n, a)
    k1 = mindlin_stiffness_n_per_m(d.young_modulus_pa, d.poisson_ratio, a, d.geometry_factor)
    k_total = d.contacts * k1
    px_max = f_max / d.contacts
    soft_1n = mindlin_softening(1.0 / d.contacts, d.friction_coefficient, d.preload_n)
    soft_max = mindlin_softening(px_max, d.friction_coefficient, d.preload_n)
    a0 = stick_radius_m(a, px_max, d.friction_coefficient, d.preload_n)
    t_x = reaction_force_n(a, a0, d.friction_coefficient, d.preload_n)
    tau_center = shear_stress_pa(0.0, a, a0, d.friction_coefficient, d.preload_n)
    tau_edge = shear_stress_pa(0.5 * (a + a0), a, a0, d.friction_coefficient, d.preload_n)
    step_rad = 2.0 * math.pi / 2 ** d.rotary_encoder_bits
    tau = tau_sys_s(plant.carriage_mass_kg, plant.contact_stiffness_n_per_m)
    lead = travel_per_revolution_m(plant.roller_radius_m, d.twist_angle_deg)
    # eqs. (8)/(9) divide the DAC's force range by 2^N; this DAC is bipolar (+-F_max), so its
    # range is 2 F_max and Delta_F (f = 1) is exactly one code of ForceDac
    f_range = 2.0 * f_max
    k_min = minimum_stiffness_n_per_m(f_range, shared.dac_bits, d.error_budget_m,
                                      d.servo_factor)
    return [
        DesignRow('1', 'disturbance error F_delta / K_T',
                  disturbance_error_m(d.disturbance_force_n, plant.contact_stiffness_n_per_m),
                  'm', f'F_delta = {d.disturbance_force_n:g} N on the configured K_T'),
        DesignRow('2', 'Mindlin stiffness per contact', k1, 'N/m', f'Phi = {d.geometry_factor:g}'),
        DesignRow('2', 'Mindlin stiffness, all contacts', k_total, 'N/m',
                  f'{d.contacts} contacts; plant uses {plant.contact_stiffness_n_per_m:.4g}'),
        DesignRow('2', 'softening factor at 1 N', soft_1n, '', ''),
        DesignRow('2', 'softening factor at F_max', soft_max, '', f'F_max = {f_max:g} N'),
        DesignRow('2', 'stiffness at F_max', k_total * soft_max, 'N/m', ''),
        DesignRow('3', 'shear stress at the centre (F_max)', tau_center, 'Pa', ''),
        DesignRow('3', 'shear stress mid slip annulus (F_max)', tau_edge, 'Pa', ''),
        DesignRow('4', 'stick radius a_0 at F_max', a0, 'm', ''),
        DesignRow('4', 'reaction force T_x (check = P_x)', t_x, 'N',
                  f'P_x = {px_max:g} N per contact'),
        DesignRow('4', 'traction limit mu P_z x contacts', d.friction_coefficient * d.preload_n
                  * d.contacts, 'N', 'must exceed F_max'),
        DesignRow('5', 'Hertz contact radius a', a, 'm', f'P_z = {d.preload_n:g} N'),
        DesignRow('5', 'mean contact pressure P_z / (pi a b)', p_mean, 'Pa', ''),
        DesignRow('5', 'peak Hertz pressure', p0, 'Pa',
                  'OK' if p0 < d.hertz_pressure_max_pa else 'ABOVE the admissible pressure'),
        DesignRow('6', 'roller radius for the resolution', roller_radius_for_resolution_m(
            d.required_resolution_m, step_rad), 'm',
            f'{d.rotary_encoder_bits}-bit rotary encoder, Delta_P = '
            f'{d.required_resolution_m:g} m'),
        DesignRow('6', 'surface step of the rotary encoder', plant.roller_radius_m * step_rad,
                  'm', f'r = {plant.roller_radius_m:g} m'),
        DesignRow('7', 'tau_sys = 2 pi sqrt(M / K)', tau, 's', ''),
        DesignRow('7', 'servo period', shared.dt_s, 's',
                  f'tau_sys / T_servo = {tau / shared.dt_s:.2f} (must be > 1)'),
        DesignRow('8', 'DAC force increment', dac_force_increment_n(
            f_range, shared.dac_bits, d.servo_factor), 'N', f'N = {shared.dac_bits} bit over '
            f'+-{f_max:g} N, f = {d.servo_factor:g}'),
        DesignRow('9', 'minimum stiffness', k_min, 'N/m',
                  f'delta_k = {d.error_budget_m:g} m; configured K_T '
                  f'{"meets" if plant.contact_stiffness_n_per_m > k_min else "FAILS"} it'),
        *_at_rest_rows(config, k_min, f_range),
        DesignRow('-', 'travel per revolution', lead, 'm',
                  'pi D tan(theta)' if d.twist_angle_deg else 'pi D'),
    ]


def _at_rest_rows(config: AxisConfig, k_min: float, f_range: float) -> List[DesignRow]:
    """Eq. (9) against the stiffness at rest (sigma0), with the simulator's verdict."""
    friction = config.driver.plant.friction
    if friction.model == 'none':
        return [DesignRow('9', 'minimum stiffness vs sigma0 at rest', k_min, 'N/m',
                          'no pre-rolling friction configured: not checked')]
    sigma0 = friction.initial_stiffness_n_per_m
    step = dac_force_increment_n(f_range, config.shared.dac_bits, config.design.servo_factor)
    verdict = ('FAILS it: expect a DAC limit cycle of PID + IMC at rest (true peak-to-peak '
               f'> {LIMIT_CYCLE_PP_M * 1e9:g} nm)' if dac_limit_cycle_expected(config) else
               'meets it: no DAC limit cycle expected')
    return [DesignRow('9', 'minimum stiffness vs sigma0 at rest', k_min, 'N/m',
                      f'at rest sigma0 = {sigma0:.3g} N/m holds the carriage: {verdict}'),
            DesignRow('9', 'carriage move per DAC code at rest', step / sigma0, 'm',
                      'Delta_F / sigma0 (on the pre-rolling spring)')]


def report_as_dict(rows: List[DesignRow]) -> List[Dict[str, object]]:
    """Return the report rows as JSON-ready dicts."""
    return [asdict(r) for r in rows]
