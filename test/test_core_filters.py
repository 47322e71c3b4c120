"""Per-sample second-order sections against scipy's sosfilt."""

from friction_drive_axis.core.control.filters import butterworth_lowpass, SosFilter
import numpy as np
import pytest
from scipy.signal import butter, sosfilt


@pytest.mark.parametrize('order', [1, 2, 4])
def test_matches_sosfilt(order):
    x = np.random.default_rng(0).standard_normal(2000)
    f = butterworth_lowpass(order, 300.0, 2000.0)
    y = [f(v) for v in x]
    ref = sosfilt(butter(order, 300.0, output='sos', fs=2000.0), x)
    np.testing.assert_allclose(y, ref, rtol=1e-12, atol=1e-14)


def test_reset_to_steady_state_and_dc_gain():
    f = butterworth_lowpass(2, 100.0, 2000.0)
    assert f.dc_gain == pytest.approx(1.0)
    f.reset(3.0)
    assert [f(3.0) for _ in range(5)] == pytest.approx([3.0] * 5)


def test_cutoff_outside_nyquist_is_rejected():
    with pytest.raises(ValueError):
        butterworth_lowpass(2, 1000.0, 2000.0)
    with pytest.raises(ValueError):
        SosFilter([[1.0, 0.0, 0.0, 2.0, 0.0, 0.0]])
