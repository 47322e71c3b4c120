"""Loop timing statistics: histogram percentiles, late cycles, command latency."""

import math

from friction_drive_axis.nodes.driver.loop_timing import CommandLatency, Histogram, LoopTiming
import numpy as np
import pytest


def test_histogram_percentiles_match_numpy_within_one_bin():
    rng = np.random.default_rng(1)
    values = rng.gamma(4.0, 125e-6, 20000)  # ~0.5 ms, a long tail
    hist = Histogram(resolution_s=1e-6, range_s=0.02)
    for v in values:
        hist.add(float(v))
    for q in (50.0, 99.0, 99.9):  # nearest-rank percentiles, within one 1 us bin
        expected = np.percentile(values, q, method='inverted_cdf')
        assert hist.percentile(q) == pytest.approx(expected, abs=1e-6)
    assert hist.percentile(100.0) == values.max() == hist.max_s
    assert hist.count == len(values) and hist.mean_s == pytest.approx(values.mean())


def test_histogram_overflow_and_empty():
    hist = Histogram(resolution_s=1e-6, range_s=1e-3)
    assert math.isnan(hist.percentile(50.0))
    for v in (1e-4, 2e-4, 0.5):
        hist.add(v)
    assert hist.percentile(99.0) == 0.5  # in the overflow bin: the exact maximum
    with pytest.raises(ValueError):
        Histogram(resolution_s=0.0)


def test_loop_timing_counts_late_cycles_and_windows():
    timing = LoopTiming(0.5e-3)
    t = 0.0
    for period in [0.5e-3] * 98 + [0.76e-3, 2e-3]:
        timing.cycle(t)
        t += period
    timing.cycle(t)
    assert timing.late == 2 and timing.total.count == 100
    assert timing.late_fraction == pytest.approx(0.02)
    window = timing.take_window()
    assert window['late'] == 2 and window['periods'] == 100
    assert window['period_p50_s'] == pytest.approx(0.5e-3, abs=1e-6)
    assert timing.take_window()['periods'] == 0 and timing.summary()['periods'] == 100
    timing.restart()
    assert timing.cycle(10.0) is None and timing.late == 2  # a pause is not a late cycle


def test_command_latency_matches_stamps():
    latency = CommandLatency(capacity=2)
    latency.sent(1, 0.0)
    latency.sent(2, 0.001)
    latency.sent(3, 0.002)  # evicts stamp 1
    assert latency.answered(2, 0.0013) == pytest.approx(0.0003)
    assert latency.answered(1, 0.003) is None and latency.unmatched == 1
    assert latency.answered(2, 0.004) is None  # answered once only
    assert latency.summary()['latencies'] == 1
