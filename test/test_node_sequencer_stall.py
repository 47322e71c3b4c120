"""
The sequencer's stall bound: sim time that does not advance, not merely missing samples.

Issue 13: a lockstep driver that waits for a command re-publishes its state every 0.2 s with
the same stamp, which kept a pending ``~/step_forward`` waiting forever; and a sequencer
paused for 1 s (SIGSTOP) aborted its run blaming the driver.
"""

from friction_drive_axis.nodes.sequencer.stall import StallWatch

PERIOD_S = 0.1


def run_checks(watch: StallWatch, start_s: float, end_s: float):
    """Call the check every period from ``start_s`` to ``end_s``; return the reasons seen."""
    reasons = []
    k = 0
    while start_s + k * PERIOD_S <= end_s:
        reasons.append(watch.check(start_s + k * PERIOD_S, PERIOD_S))
        k += 1
    return reasons


def test_republished_states_are_no_progress():
    watch = StallWatch(1.0)
    for k in range(10):
        watch.on_sample(k * 500_000, 0.001 * k)
    assert run_checks(watch, 0.0, 0.9) == [None] * 10
    # the driver waits: the same stamp again every 0.2 s
    t = 0.0
    reasons = []
    while t < 3.0:
        t += PERIOD_S
        if round(t / PERIOD_S) % 2 == 0:
            watch.on_sample(9 * 500_000, t)
        reasons.append(watch.check(t, PERIOD_S))
    stalled = [r for r in reasons if r is not None]
    assert stalled and 'sim time stalled' in stalled[0] and '4500000 ns' in stalled[0]
    assert reasons.index(stalled[0]) * PERIOD_S > 0.9 - 1e-9   # after the bound, not before


def test_silence_names_the_driver():
    watch = StallWatch(1.0)
    watch.on_sample(0, 0.0)
    reasons = run_checks(watch, 0.0, 1.5)
    assert reasons[-1] is not None and 'no joint_states' in reasons[-1]
    assert all(r is None for r in reasons[:10])


def test_a_paused_sequencer_does_not_blame_the_driver():
    watch = StallWatch(1.0)
    for k in range(10):
        watch.on_sample(k * 500_000, 0.1 * k)
        assert watch.check(0.1 * k, PERIOD_S) is None
    # SIGSTOP for 1.2 s: no check and no sample meanwhile; the first check after the pause
    # runs before the queued samples are taken
    assert watch.check(0.9 + 1.3, PERIOD_S) is None and watch.self_paused == 1
    watch.on_sample(10 * 500_000, 2.25)            # the backlog, then new samples
    assert run_checks(watch, 2.3, 3.0) == [None] * 8
