"""
Command playout of a realtime loop: which force acts over each servo period.

In ``clock_mode: realtime`` the command answering state k cannot act before period k+1; over
topics it arrives one, two or three periods after its state, at random. Applying "the newest
command that has arrived" turns that randomness into a random transport delay plus single-period
force impulses (a command held one period too long, the next one skipped), which PID + IMC
feels as a low-frequency wander (``doc/plant_model.md``, realtime). So the driver *plays out*
every command with one fixed delay D (``command_delay_samples``): over period j it applies the
command answering the state published D periods earlier. The loop then sees a constant delay;
a constant delay is harmless to PID + IMC (the phase margin is in ``core.control.tuning``).

A command that is later than D is *paid back*: the newest command that has arrived is held in
its place, and when the missing one arrives (within :data:`CATCHUP_PERIODS` periods) the
difference ``late - held`` is added to the next applied force, so the impulse the controller
intended acts one period later instead of being lost. One that never arrives in that window is
dropped and counted. The force actually applied goes back to the controller as the joint_states
effort, so the IMC's model (``imc.model_input: applied``) stays exact.

ROS-free and clock-free: the driver's ServoLoop and the offline ``simulate`` make the same calls
in the same order (:meth:`force`, then :meth:`sent` for the state of this period; :meth:`received`
for each command that arrived).
"""

from collections import Counter, deque
from typing import Deque, Dict, List, Tuple

#: a command later than the playout delay is paid back only within this many periods after it
#: was due (a stall is not)
CATCHUP_PERIODS = 4


class CommandPlayout:
    """
    The force to apply each period: the command answering the state ``delay`` periods back.

    :param delay_samples: D >= 1, periods from publishing a state to applying its answer.
    :param catchup_periods: how long after it was due a late command is still paid back.
    """

    def __init__(self, delay_samples: int, catchup_periods: int = CATCHUP_PERIODS) -> None:
        if delay_samples < 1:
            raise ValueError(f'delay_samples must be >= 1, got {delay_samples}')
        self.delay_samples = delay_samples
        self.catchup_periods = catchup_periods
        #: stamps of the states sent, oldest first (as far back as a command may still act)
        self._sent: Deque[int] = deque(maxlen=delay_samples + catchup_periods)
        self._received: Dict[int, float] = {}
        self._missing: List[Tuple[int, float]] = []  # (stamp due, force held instead)
        self._debt_n = 0.0
        self._newest_stamp = -1
        self._newest_n = 0.0
        #: on_time, missing (held instead), paid_back, never_arrived, unknown (no such state)
        self.counters: Counter = Counter()

    def reset(self) -> None:
        """Forget every state and command (on an enable change: nothing old may act)."""
        self._sent.clear()
        self._received.clear()
        self._missing.clear()
        self._debt_n = 0.0
        self._newest_stamp = -1
        self._newest_n = 0.0

    def sent(self, stamp_ns: int) -> None:
        """Note the state published this period (stamps increase)."""
        self._sent.append(stamp_ns)

    def received(self, stamp_ns: int, force_n: float) -> bool:
        """
        Take a command answering the state stamped ``stamp_ns``.

        :returns: False (and counted as ``unknown``) when no state with that stamp is recent
            enough to be answered.
        """
        if stamp_ns not in self._sent:
            self.counters['unknown'] += 1
            return False
        self._received[stamp_ns] = force_n
        if stamp_ns > self._newest_stamp:
            self._newest_stamp, self._newest_n = stamp_ns, force_n
        return True

    def force(self, limit_n: float) -> float:
        """
        Return the force for the period that starts now, clamped to ``+-limit_n`` [N].

        Call it before :meth:`sent` of this period's state: the command wanted is the answer to
        the state sent ``delay_samples`` calls of :meth:`sent` ago. Zero until that many states
        were sent (after a reset nothing answers yet).
        """
        sent = self._sent
        if len(sent) < self.delay_samples:
            return 0.0
        want = sent[-self.delay_samples]
        oldest = sent[0]
        received = self._received
        counters = self.counters
        if self._missing:
            still = []
            for stamp, held in self._missing:
                if stamp in received:
                    self._debt_n += received[stamp] - held
                    counters['paid_back'] += 1
                elif stamp > oldest:
                    still.append((stamp, held))
                else:
                    counters['never_arrived'] += 1
            self._missing = still
        if want in received:
            base = received[want]
            counters['on_time'] += 1
        else:
            base = self._newest_n
            self._missing.append((want, base))
            counters['missing'] += 1
        force = base + self._debt_n
        self._debt_n = 0.0
        if len(received) > len(sent):
            for stamp in [s for s in received if s < oldest]:
                del received[stamp]
        return limit_n if force > limit_n else -limit_n if force < -limit_n else force
