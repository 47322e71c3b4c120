"""
Loop timing seen in a bag: servo periods and command latencies from the recorded times.

* period from stamps: consecutive ``joint_states`` header stamps (the driver's time base: exactly
  one period in lockstep, the sample clock in realtime);
* period as received: consecutive receive times of ``joint_states`` at the recorder (the real
  loop rate, with DDS and scheduling jitter);
* command latency: receive time of the ``joint_command`` answering a sample minus the receive
  time of that sample, both at the recorder, matched by stamp (one clock, no offset);
* real-time factor: stamp time over receive time per block of samples (in lockstep the speed of
  the simulation, which the host sets; the figure shows it instead of a latency there).
"""

from dataclasses import dataclass, field
import math
from typing import Dict

from friction_drive_axis.analysis.recorded import RecordedRun
from friction_drive_axis.timebase import NS_PER_S
import numpy as np

#: samples per block of the real-time factor
BLOCK = 1000


@dataclass(frozen=True)
class RecordedTiming:
    """Per-sample durations [s] of a run (empty arrays when the topics are missing)."""

    period_stamp_s: np.ndarray
    period_received_s: np.ndarray
    latency_s: np.ndarray
    #: stamp time over receive time per block of :data:`BLOCK` samples (lockstep: the speed of
    #: the simulation against the wall clock, which the host sets)
    realtime_factor: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @staticmethod
    def stats(values: np.ndarray) -> Dict[str, float]:
        """Return count, mean, p50, p99, p99.9 and max of durations [s]."""
        if len(values) == 0:
            return {'count': 0, 'mean_s': math.nan, 'p50_s': math.nan, 'p99_s': math.nan,
                    'p999_s': math.nan, 'max_s': math.nan}
        p50, p99, p999 = np.percentile(values, [50.0, 99.0, 99.9])
        return {'count': int(len(values)), 'mean_s': float(np.mean(values)),
                'p50_s': float(p50), 'p99_s': float(p99), 'p999_s': float(p999),
                'max_s': float(np.max(values))}

    def summary(self) -> Dict[str, Dict[str, float]]:
        """Return :meth:`stats` of the three series."""
        return {'period_stamp': self.stats(self.period_stamp_s),
                'period_received': self.stats(self.period_received_s),
                'command_latency': self.stats(self.latency_s)}


def loop_timing(run: RecordedRun) -> RecordedTiming:
    """Compute the loop timing of a recorded run (negative steps, i.e. restarts, dropped)."""
    js, jc = run.joint_states, run.joint_command
    d_stamp = np.diff(js.stamp_ns)
    d_log = np.diff(js.log_ns)
    keep = d_stamp > 0
    period_stamp = d_stamp[keep] / NS_PER_S
    period_log = d_log[keep & (d_log >= 0)] / NS_PER_S
    latency = np.zeros(0)
    if len(jc) and len(js):
        _, i, j = np.intersect1d(js.stamp_ns, jc.stamp_ns, assume_unique=False,
                                 return_indices=True)
        latency = (jc.log_ns[j] - js.log_ns[i]) / NS_PER_S
    factor = np.zeros(0)
    if len(js) > BLOCK:
        ends = np.arange(0, len(js), BLOCK)
        d_sim, d_wall = np.diff(js.stamp_ns[ends]), np.diff(js.log_ns[ends])
        ok = (d_sim > 0) & (d_wall > 0)
        factor = d_sim[ok] / d_wall[ok]
    return RecordedTiming(period_stamp, period_log, latency, factor)
