"""
Drive units <-> SI: the force of one target code, checked against the package's DAC model.

A CiA 402 target is an integer code: target torque 0x6071 is INT16 per mille of the motor rated
torque 0x6076 (mN m), so one code is ``rated torque / 1000 / roller radius`` at the carriage; a
manufacturer-specific current set-point is N bits in its own unit (``canopen.target_unit_a``
per code), so one code is ``unit * force_constant_n_per_a``. The package quantises every force
with :class:`~friction_drive_axis.core.plant.actuator.ForceDac` (plant, IMC model, backends
agree to the bit), so the backend is exact only when ``ForceDac.lsb_n`` equals the force of one
code and the DAC's code range fits the object's type: :meth:`TargetScaling.check_against`
refuses anything else, naming the DAC setting that would match (a DAC model that differs from
the drive would lie to the IMC about the force applied).

:func:`force_resolution` states what the scaling gives in the terms of the paper's design
procedure (``core/design.py``): the force increment of eq. (8) as an equivalent DAC resolution,
and the contact deformation one code causes (eq. (9) solved for delta_k). It is coarse below
:data:`ADVISED_DAC_BITS`: with a 12-bit DAC PID + IMC limit-cycles at several nm (the README's
IMC study; ``config/axis_sim.yaml``). Per mille of a 30 N rating is 30 mN, an 11-bit DAC.
"""

from dataclasses import dataclass
import math
from typing import Tuple

from friction_drive_axis.core.design import minimum_stiffness_n_per_m
from friction_drive_axis.core.plant.actuator import ForceDac
from friction_drive_axis.errors import ConfigurationError

#: target torque (CiA 402): INT16, per mille of the motor rated torque 0x6076
TARGET_TORQUE = 0x6071
#: the fewest DAC bits the axis needs for nm steps with PID + IMC
ADVISED_DAC_BITS = 14
#: CANopen integer types a target may have: name -> (data type code, bits, signed)
TARGET_TYPES = {'int16': (0x3, 16, True), 'int32': (0x4, 32, True)}


@dataclass(frozen=True)
class TargetScaling:
    """
    One drive target object and the force of one of its codes.

    :param index: object index (0x6071, or a manufacturer object such as 0x2000).
    :param subindex: its sub-index.
    :param type_name: its data type, a key of :data:`TARGET_TYPES`.
    :param force_per_code_n: force at the carriage per code [N].
    """

    index: int
    subindex: int
    type_name: str
    force_per_code_n: float

    @classmethod
    def per_mille(cls, rated_torque_mnm: int, roller_radius_m: float) -> 'TargetScaling':
        """Return the scaling of 0x6071: per mille of 0x6076 [mN m], force = torque / r."""
        rated_force_n = rated_torque_mnm * 1e-3 / roller_radius_m
        return cls(TARGET_TORQUE, 0, 'int16', rated_force_n / 1000.0)

    @classmethod
    def current(cls, index: int, subindex: int, type_name: str, ampere_per_code: float,
                force_constant_n_per_a: float) -> 'TargetScaling':
        """Return the scaling of a manufacturer current set-point in its own unit [A/code]."""
        return cls(index, subindex, type_name, ampere_per_code * force_constant_n_per_a)

    @property
    def bits(self) -> int:
        """Return the width of the object [bit]."""
        return TARGET_TYPES[self.type_name][1]

    @property
    def code_range(self) -> Tuple[int, int]:
        """Return the (min, max) code of the object's (signed) data type."""
        half = 1 << (self.bits - 1)
        return -half, half - 1

    def check_against(self, dac: ForceDac, rel_tol: float = 1e-9) -> None:
        """
        Refuse a scaling that differs from the DAC model the rest of the package uses.

        :raises ConfigurationError: a different step (naming the ``current_max_a`` and
            ``dac_bits`` that match it), or a DAC code range the object cannot carry.
        """
        step = self.force_per_code_n
        if abs(step / dac.lsb_n - 1.0) > rel_tol:
            bits = max(8, math.ceil(math.log2(2.0 * dac.force_max_n / step) - 1e-9))
            need_a = step / dac.force_constant_n_per_a * 2 ** (bits - 1)
            raise ConfigurationError(
                'current_max_a', dac.current_max_a,
                f'{need_a!r} A with dac_bits {bits} (+-{need_a * dac.force_constant_n_per_a:g} '
                f'N): the drive target 0x{self.index:04X} steps {step * 1e3:.6g} mN per code, '
                f'the DAC model {dac.lsb_n * 1e3:.6g} mN')
        low, high = self.code_range
        if dac.code_min < low or dac.code_max > high:
            raise ConfigurationError('dac_bits', dac.bits,
                                     f'<= {self.bits} (the {self.type_name} target '
                                     f'0x{self.index:04X} carries codes {low} .. {high})')


def per_mille_force_n(per_mille: int, rated_torque_mnm: int, roller_radius_m: float) -> float:
    """Return the force at the carriage of a per mille value of the rated torque (0x6077) [N]."""
    return per_mille * rated_torque_mnm * 1e-6 / roller_radius_m


@dataclass(frozen=True)
class ForceResolution:
    """What one target code is worth, in the terms of the design procedure (eqs. 8-9)."""

    force_per_code_n: float     # eq. (8): Delta_F
    equivalent_bits: float      # N with Delta_F = F_range / 2^N over the DAC's +-F_max
    deformation_m: float        # eq. (9) solved for delta_k: Delta_F / K_T
    stiffness_needed_n_per_m: float  # eq. (9): K for a 1 nm delta_k with this Delta_F
    coarse: bool                # fewer than ADVISED_DAC_BITS
    statement: str              # the sentence the backend logs and reports


def force_resolution(scaling: TargetScaling, dac: ForceDac,
                     contact_stiffness_n_per_m: float) -> ForceResolution:
    """
    State the force resolution a target gives, and whether it is coarser than the axis needs.

    :param scaling: the target and its force per code.
    :param dac: the DAC model (its full scale is the range the codes span).
    :param contact_stiffness_n_per_m: K_T of the axis (``plant.contact_stiffness_n_per_m``).
    """
    step = scaling.force_per_code_n
    f_range = 2.0 * dac.force_max_n
    bits = math.log2(f_range / step)    # eq. (8) solved for N: Delta_F = F_range / 2^N
    deformation = step / contact_stiffness_n_per_m
    stiffness = minimum_stiffness_n_per_m(f_range, bits, 1e-9)
    coarse = bits < ADVISED_DAC_BITS - 1e-9
    statement = (f'target 0x{scaling.index:04X}: one code is {step * 1e3:.4g} mN at the '
                 f'carriage (eq. 8: a {bits:.1f}-bit DAC over +-{dac.force_max_n:g} N; eq. 9: '
                 f'{deformation * 1e9:.3g} nm of contact deformation at K_T = '
                 f'{contact_stiffness_n_per_m * 1e-6:g} N/um)')
    if coarse:
        statement += (f'; coarser than the {ADVISED_DAC_BITS} bits nm steps need (PID + IMC '
                      'limit-cycles at several nm with 12 bits): use a finer manufacturer '
                      'current set-point (canopen.target: manufacturer)')
    return ForceResolution(step, bits, deformation, stiffness, coarse, statement)
