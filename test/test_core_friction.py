"""The Dahl pre-rolling element: closed form against a fine integration of its ODE."""

import math

from friction_drive_axis.core.config.plant import FrictionConfig
from friction_drive_axis.core.plant.friction import DahlFriction, make_friction, NoFriction
import numpy as np
import pytest


def integrate(f0, x_path, sigma0, fr, n, steps=20000):
    """Integrate dF/dx = sigma0 |1 - sgn(dx) F / Fr|^n along a path with tiny Euler steps."""
    f = f0
    for a, b in zip(x_path[:-1], x_path[1:]):
        h = (b - a) / steps
        s = math.copysign(1.0, h)
        for _ in range(steps):
            f += sigma0 * max(1.0 - s * f / fr, 0.0) ** n * h
    return f


@pytest.mark.parametrize('n', [1.0, 0.5, 2.0])
def test_closed_form_matches_the_ode_over_a_reversing_path(n):
    sigma0, fr = 2e6, 2.0
    path = [0.0, 0.6e-6, 0.1e-6, 0.9e-6]
    dahl = DahlFriction(fr, sigma0, n)
    forces = []
    for a, b in zip(path[:-1], path[1:]):
        dahl.advance(b - a)
        forces.append(dahl.force_n)
    ref = []
    f = 0.0
    for a, b in zip(path[:-1], path[1:]):
        f = integrate(f, [a, b], sigma0, fr, n, steps=20000)
        ref.append(f)
    np.testing.assert_allclose(forces, ref, rtol=2e-4, atol=1e-6)


def test_increment_size_does_not_matter_for_monotone_motion():
    one = DahlFriction(2.0, 2e6)
    many = DahlFriction(2.0, 2e6)
    one.advance(3e-7)
    for _ in range(300):
        many.advance(1e-9)
    assert one.force_n == pytest.approx(many.force_n, rel=1e-12)


def test_saturates_at_rolling_resistance_and_stiffness_doubles_after_reversal():
    dahl = DahlFriction(2.0, 2e6)
    assert dahl.local_stiffness_n_per_m(+1.0) == 2e6
    dahl.advance(50e-6)
    assert dahl.force_n == pytest.approx(2.0, abs=1e-12)
    assert dahl.local_stiffness_n_per_m(+1.0) == pytest.approx(0.0, abs=1e-6)
    assert dahl.local_stiffness_n_per_m(-1.0) == pytest.approx(4e6)
    dahl.reset()
    assert dahl.force_n == 0.0


def test_small_displacement_is_a_linear_spring():
    dahl = DahlFriction(2.0, 2e6)
    dahl.advance(1e-9)
    assert dahl.force_n == pytest.approx(2e6 * 1e-9, rel=1e-3)


def test_factory():
    assert isinstance(make_friction(FrictionConfig(model='none')), NoFriction)
    d = make_friction(FrictionConfig(rolling_resistance_n=3.0))
    assert isinstance(d, DahlFriction) and d.rolling_resistance_n == 3.0
    assert NoFriction().advance(1.0) == 0.0
