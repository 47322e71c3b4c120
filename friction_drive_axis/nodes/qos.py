"""
The QoS profiles of the axis topics: one place, so publishers and subscribers always match.

Why these choices (2 kHz servo loop, Fast DDS):

* ``joint_states`` / ``joint_command`` (:data:`LOOP_QOS`): reliable, volatile, keep-last
  :data:`LOOP_DEPTH` = 10000 samples (5 s at 2 kHz). A reliable keep-last writer overwrites what
  a reader has not acknowledged once its history is full, so the depth is how long a reader may
  stall without losing samples: a keep-last-10 queue loses them after 5 ms; the loop partner is
  covered by the watchdog and the stale timeout anyway, but the sequencer and a recorder must
  see every sample of a step window on a loaded host (0.3-0.8 s stalls are seen on 2 cores).
  Keep-all is not used on the writer side: a reliable keep-all writer *blocks* when a reader
  stops acknowledging, which would stall the driver's servo cycle on a dead subscriber. In
  lockstep only one sample is in flight per tick for the loop partner, so the depth costs
  nothing there (publishing costs the same at depth 10, 1000 or 10000).
* ``setpoint`` (:data:`SETPOINT_QOS`): reliable, keep-all, transient-local. Set-points are few,
  published ahead of their effective time, and none may be lost; a controller started (or
  restarted) after the sequencer still receives the plan.
* ``enabled`` (:data:`ENABLED_QOS`): reliable, transient-local, depth 1: a latched state, so a
  late joiner learns whether the output is enabled at once.
* ``controller_state`` (:data:`RECORD_QOS`): reliable keep-last 10000, like the loop topics, so a
  recorder with a deep queue gets every sample.
* ``~/sim/true_state`` (:data:`TRUE_STATE_QOS`): the same, for the same reason: one sample per
  tick that an analysis pairs with the joint_states sample of the same stamp.
* ``/clock`` (:data:`CLOCK_QOS`): reliable keep-last 100 on the writer; it matches both the
  best-effort depth-1 readers of rclpy's and rclcpp's ``use_sim_time`` and a reliable recorder.
* ``step_events`` (:data:`STEP_EVENTS_QOS`): reliable, transient-local, keep-last 1000: a late
  joiner (a recorder, the campaign client) still gets every event of a run.
* ``/diagnostics`` (:data:`DIAGNOSTICS_QOS`): reliable keep-last 10, as diagnostic_updater does.
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

#: history depth of the per-tick topics: 5 s at 2 kHz
LOOP_DEPTH = 10000


def _reliable(depth: int, latched: bool = False, keep_all: bool = False) -> QoSProfile:
    """Return a reliable profile: keep-last ``depth`` (or keep-all), volatile or latched."""
    return QoSProfile(history=HistoryPolicy.KEEP_ALL if keep_all else HistoryPolicy.KEEP_LAST,
                      depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
                      else DurabilityPolicy.VOLATILE)


#: joint_states and joint_command (see the module docstring)
LOOP_QOS = _reliable(LOOP_DEPTH)
#: controller_state: every sample, for recorders
RECORD_QOS = LOOP_QOS
#: ~/sim/true_state of a simulated backend: every sample, for recorders
TRUE_STATE_QOS = LOOP_QOS
#: setpoint: nothing lost, late joiners get the plan
SETPOINT_QOS = _reliable(1, latched=True, keep_all=True)
#: enabled: a latched state
ENABLED_QOS = _reliable(1, latched=True)
#: /clock from a lockstep driver
CLOCK_QOS = _reliable(100)
#: step_events: every event kept for late joiners (a recorder, an analysis client)
STEP_EVENTS_QOS = _reliable(1000, latched=True)
#: /diagnostics
DIAGNOSTICS_QOS = _reliable(10)
#: a reader that must see every sample of a loop topic (tests, benches, recorders)
DEEP_READER_QOS = _reliable(1, keep_all=True)
