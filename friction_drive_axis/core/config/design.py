"""Contact geometry and design targets of the paper's design procedure (eqs. 1-9)."""

from dataclasses import dataclass

from friction_drive_axis.core.config.schema import param, Section


@dataclass(frozen=True)
class DesignConfig(Section):
    """Contact geometry and design targets of the paper's design procedure (eqs. 1-9)."""

    young_modulus_pa: float = param(210e9, 'Young modulus of roller and bar', unit='Pa',
                                    low=1e6, high=1e13)
    poisson_ratio: float = param(0.3, 'Poisson ratio', low=0.0, high=0.5)
    friction_coefficient: float = param(0.15, 'Contact friction coefficient mu_g', low=1e-3,
                                        high=2.0)
    effective_radius_m: float = param(0.01, 'Effective radius of curvature of a contact',
                                      unit='m', low=1e-5, high=10.0)
    preload_n: float = param(370.0, 'Normal preload P_z per contact', unit='N', low=1e-3,
                             high=1e6)
    contacts: int = param(2, 'Number of contact points sharing the drive force', low=1,
                          high=16)
    geometry_factor: float = param(2.0, 'Mindlin geometry factor Phi', low=0.1, high=10.0)
    hertz_pressure_max_pa: float = param(4.0e9, 'Admissible Hertz pressure (60-70 HRC steel)',
                                         unit='Pa', low=1e6, high=1e11)
    disturbance_force_n: float = param(1.0, 'Disturbance force F_delta of eq. (1)', unit='N',
                                       low=0.0, high=1e5)
    required_resolution_m: float = param(25e-9, 'Required resolution Delta_P', unit='m',
                                         low=1e-12, high=1e-3)
    rotary_encoder_bits: int = param(12, 'Rotary encoder resolution (paper: 12 bit)',
                                     unit='bit', low=1, high=32)
    twist_angle_deg: float = param(0.0, 'Angle of an angular (twist) drive; 0 = conventional',
                                   unit='deg', low=0.0, high=89.0)
    error_budget_m: float = param(1e-9, 'Allowed deformation delta_k of eq. (9)', unit='m',
                                  low=1e-12, high=1e-3)
    servo_factor: float = param(1.0, 'f(tau_sys, tau_servo) of eqs. (8)-(9)', low=1e-3,
                                high=1e3)
