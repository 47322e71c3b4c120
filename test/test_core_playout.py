"""The command playout of a realtime loop: a fixed delay, late commands paid back, none lost."""

from friction_drive_axis.core.control.playout import CATCHUP_PERIODS, CommandPlayout
import pytest

LIMIT_N = 30.0


def run(playout: CommandPlayout, forces, arrival, periods):
    """
    Drive a playout as the driver does; command k answers state k and arrives at ``arrival[k]``.

    :returns: the force applied over each period.
    """
    applied = []
    for j in range(periods):
        for k, a in enumerate(arrival):
            if a == j:
                playout.received(k, forces[k])
        applied.append(playout.force(LIMIT_N))
        playout.sent(j)
    return applied


def test_each_period_applies_the_answer_to_the_state_delay_periods_back():
    forces = [0.5, -1.0, 2.0, 0.25, 3.0, -0.5]
    for delay in (1, 2, 3):
        playout = CommandPlayout(delay)
        applied = run(playout, forces, [k + 1 for k in range(len(forces))], len(forces))
        assert applied == [0.0] * delay + forces[:len(forces) - delay]
        assert playout.counters['missing'] == 0
        assert playout.counters['on_time'] == len(forces) - delay


def test_a_command_later_than_the_delay_is_held_then_paid_back():
    forces = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0]
    arrival = [k + 1 for k in range(len(forces))]
    arrival[3] = 6  # three periods late with delay 1: FIFO holds 4 and 5 back too
    arrival[4] = arrival[5] = 6
    playout = CommandPlayout(1)
    applied = run(playout, forces, arrival, 9)
    # periods 4, 5: command 3 is missing, command 2 (the newest) is held; at period 6 commands
    # 3..5 arrived: 5 is applied, 3 is paid back once (4 - 3 = +1 per missing period, twice)
    assert applied[:4] == [0.0, 1.0, 2.0, 3.0]
    assert applied[4:6] == [3.0, 3.0]
    assert playout.counters['missing'] == 2 and playout.counters['paid_back'] == 2
    assert applied[6] == 6.0 + (4.0 - 3.0) + (5.0 - 3.0)
    assert applied[7:] == [7.0, 8.0]
    # the impulse the controller intended is delivered: the sums agree
    assert sum(applied) == pytest.approx(sum(forces))


def test_a_command_that_never_arrives_is_dropped_after_the_catchup_window():
    playout = CommandPlayout(2)
    forces = [1.0] * 20
    arrival = [k + 1 for k in range(20)]
    arrival[5] = 10_000  # lost
    applied = run(playout, forces, arrival, 7 + CATCHUP_PERIODS + 2)
    assert playout.counters['missing'] == 1
    assert playout.counters['never_arrived'] == 1 and playout.counters['paid_back'] == 0
    assert applied[7] == 1.0  # held in its place: the same force
    assert playout.received(0, 5.0) is False  # long gone: unknown, never applied
    assert playout.counters['unknown'] == 1


def test_the_force_is_clamped_and_reset_forgets_everything():
    playout = CommandPlayout(1)
    playout.sent(0)
    assert playout.received(0, 100.0)
    assert playout.force(LIMIT_N) == LIMIT_N
    playout.sent(1)
    playout.received(1, -100.0)
    assert playout.force(LIMIT_N) == -LIMIT_N
    playout.reset()
    assert playout.force(LIMIT_N) == 0.0
    assert playout.received(1, 1.0) is False  # a state from before the reset
    playout.sent(2)
    assert playout.force(LIMIT_N) == 0.0  # nothing answered state 2: the newest (none) held
    with pytest.raises(ValueError):
        CommandPlayout(0)
