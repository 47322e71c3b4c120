"""The DAC quantiser shared by plant, controller model and CAN codec."""

import math

from friction_drive_axis.core.plant.actuator import ForceDac
import pytest


def test_lsb_and_range():
    dac = ForceDac(16, 3.0, 10.0)
    assert dac.lsb_a == 6.0 / 65536
    assert dac.lsb_n == dac.lsb_a * 10.0
    assert (dac.code_min, dac.code_max) == (-32768, 32767)
    assert dac.force_max_n == 30.0


def test_rounding_half_away_from_zero_and_symmetry():
    dac = ForceDac(12, 1.0, 1.0)
    lsb = dac.lsb_n
    assert dac.code(0.49 * lsb) == 0
    assert dac.code(0.5 * lsb) == 1
    assert dac.code(-0.5 * lsb) == -1
    assert dac.code(1.49 * lsb) == 1
    for f in (0.3, 0.77, 0.123456):
        assert dac.code(-f) == -dac.code(f)


def test_saturation_at_both_ends():
    dac = ForceDac(8, 2.0, 5.0)
    assert dac.code(1e9) == 127
    assert dac.code(-1e9) == -128
    assert dac.applied_force_n(10.0) == 127 * dac.lsb_n


def test_applied_force_error_is_within_half_an_lsb():
    dac = ForceDac(16, 3.0, 10.0)
    for f in [k * 0.0137 for k in range(-200, 200)]:
        assert abs(dac.applied_force_n(f) - f) <= dac.lsb_n / 2.0 + 1e-15


def test_non_finite_force_is_an_error():
    dac = ForceDac(16, 3.0, 10.0)
    with pytest.raises(ValueError):
        dac.code(math.nan)
