"""Encoder noise and quantisation."""

from friction_drive_axis.core.plant.encoder import Encoder
import numpy as np


def test_noise_free_encoder_rounds_to_counts():
    enc = Encoder(0.0, 1e-9, seed=1)
    assert enc.counts(0.0) == 0
    assert enc.counts(1.49e-9) == 1
    assert enc.counts(1.5e-9) == 2
    assert enc.counts(-1.5e-9) == -2
    assert enc.position_m(enc.counts(7.2e-9)) == 7 * 1e-9


def test_noise_statistics_and_one_draw_per_sample():
    enc = Encoder(2.67e-9, 1e-12, seed=3)
    samples = np.array([enc.counts(0.0) * 1e-12 for _ in range(20000)])
    assert abs(samples.std() - 2.67e-9) < 0.05 * 2.67e-9
    assert abs(samples.mean()) < 4 * 2.67e-9 / np.sqrt(20000)
    # the stream is the generator's standard normal sequence, one draw per sample
    ref = np.random.default_rng(3).standard_normal(20000) * 2.67e-9
    np.testing.assert_array_equal(samples, np.round(ref / 1e-12) * 1e-12)


def test_seeds_reproduce_and_differ():
    def run(seed):
        enc = Encoder(2.67e-9, 1e-9, seed)
        return [enc.counts(0.0) for _ in range(5000)]
    assert run(1) == run(1)
    assert run(1) != run(2)
