"""
The CiA 402 power state machine, pure (no canopen, no python-can): both ends of it.

* :class:`DeviceStateMachine` is what a drive implements: controlword in, statusword out. The
  simulated drive runs it; the tests check it on literal controlword / statusword values.
* :func:`state_of` and :func:`next_controlword` are what the master needs: decode a
  statusword, and the controlword of the next step on the way to a target state.

Literal values (CiA 402 / IEC 61800-7-201). Statusword bits: 0 ready to switch on, 1 switched
on, 2 operation enabled, 3 fault, 4 voltage enabled, 5 quick stop (active low), 6 switch on
disabled, 7 warning, 9 remote, 12 (cyclic synchronous modes) the drive follows the command
value. Controlword commands (bits 0-3 and 7): shutdown 0x0006, switch on 0x0007, disable
operation 0x0007, enable operation 0x000F, disable voltage 0x0000, quick stop 0x0002, fault
reset a rising edge of 0x0080. The transition numbers are those of the CiA 402 state diagram.
"""

from enum import Enum
from typing import Dict, List, Optional, Tuple


class State(Enum):
    """The eight states of the CiA 402 power state machine."""

    NOT_READY_TO_SWITCH_ON = 'not ready to switch on'
    SWITCH_ON_DISABLED = 'switch on disabled'
    READY_TO_SWITCH_ON = 'ready to switch on'
    SWITCHED_ON = 'switched on'
    OPERATION_ENABLED = 'operation enabled'
    QUICK_STOP_ACTIVE = 'quick stop active'
    FAULT_REACTION_ACTIVE = 'fault reaction active'
    FAULT = 'fault'


# -- controlword commands ----------------------------------------------------------------------
CW_DISABLE_VOLTAGE = 0x0000   # xxxx xxxx 0xxx xx0x: transitions 7, 9, 10, 12
CW_QUICK_STOP = 0x0002        # xxxx xxxx 0xxx x01x: transitions 7, 10, 11
CW_SHUTDOWN = 0x0006          # xxxx xxxx 0xxx x110: transitions 2, 6, 8
CW_SWITCH_ON = 0x0007         # xxxx xxxx 0xxx 0111: transition 3
CW_DISABLE_OPERATION = 0x0007  # the same word: transition 5
CW_ENABLE_OPERATION = 0x000F  # xxxx xxxx 0xxx 1111: transitions 4, 16 (3 + 4 from ready)
CW_FAULT_RESET = 0x0080       # rising edge of bit 7: transition 15

# -- statusword --------------------------------------------------------------------------------
#: (mask, value) of each state
SW_MASKS: Dict[State, Tuple[int, int]] = {
    State.NOT_READY_TO_SWITCH_ON: (0x004F, 0x0000),
    State.SWITCH_ON_DISABLED: (0x004F, 0x0040),
    State.READY_TO_SWITCH_ON: (0x006F, 0x0021),
    State.SWITCHED_ON: (0x006F, 0x0023),
    State.OPERATION_ENABLED: (0x006F, 0x0027),
    State.QUICK_STOP_ACTIVE: (0x006F, 0x0007),
    State.FAULT_REACTION_ACTIVE: (0x004F, 0x000F),
    State.FAULT: (0x004F, 0x0008),
}
SW_WARNING = 0x0080
#: the word the simulated drive sends in each state (voltage present, remote, bit 12 in CS)
STATUSWORD: Dict[State, int] = {
    State.NOT_READY_TO_SWITCH_ON: 0x0000,
    State.SWITCH_ON_DISABLED: 0x0250,
    State.READY_TO_SWITCH_ON: 0x0231,
    State.SWITCHED_ON: 0x0233,
    State.OPERATION_ENABLED: 0x1237,
    State.QUICK_STOP_ACTIVE: 0x0217,
    State.FAULT_REACTION_ACTIVE: 0x021F,
    State.FAULT: 0x0218,
}

#: modes of operation 0x6060 / 0x6061: cyclic synchronous torque
MODE_CST = 10
#: supported drive modes 0x6502: the bit of cyclic synchronous torque
SUPPORTED_MODE_CST = 1 << 9
#: the power stage applies the target in this state only
TORQUE_STATES = (State.OPERATION_ENABLED,)
#: the states a fault shows as
FAULT_STATES = (State.FAULT, State.FAULT_REACTION_ACTIVE)


def state_of(statusword: int) -> Optional[State]:
    """Return the state a statusword shows (None: no valid pattern)."""
    for state, (mask, value) in SW_MASKS.items():
        if statusword & mask == value:
            return state
    return None


def command_of(controlword: int) -> str:
    """Name the device command of a controlword's bits 0-3 (bit 7 is the caller's)."""
    if not controlword & 0x2:
        return 'disable voltage'
    if not controlword & 0x4:
        return 'quick stop'
    if not controlword & 0x1:
        return 'shutdown'
    if not controlword & 0x8:
        return 'switch on'
    return 'enable operation'


_TOWARDS_ENABLED = {State.SWITCH_ON_DISABLED: CW_SHUTDOWN,
                    State.READY_TO_SWITCH_ON: CW_SWITCH_ON,
                    State.SWITCHED_ON: CW_ENABLE_OPERATION,
                    State.QUICK_STOP_ACTIVE: CW_DISABLE_VOLTAGE}


def next_controlword(state: Optional[State], target: State = State.OPERATION_ENABLED,
                     previous_cw: int = 0) -> Optional[int]:
    """
    Return the controlword of the next step from ``state`` towards ``target``.

    :param state: the drive's state (None: an invalid statusword).
    :param target: OPERATION_ENABLED, SWITCHED_ON (power stage ready, no torque) or
        SWITCH_ON_DISABLED.
    :param previous_cw: the controlword written last (a fault reset needs bit 7 low first).
    :returns: the controlword to write, or None: nothing to send (already there, or an
        automatic state: wait).
    :raises ValueError: another target state.
    """
    if target not in (State.OPERATION_ENABLED, State.SWITCHED_ON, State.SWITCH_ON_DISABLED):
        raise ValueError(f'unsupported target state {target}')
    if state is target or state in (None, State.NOT_READY_TO_SWITCH_ON,
                                    State.FAULT_REACTION_ACTIVE):
        return None
    if state is State.FAULT:
        # fault reset is an edge: bit 7 must have been 0 in the previous controlword
        return CW_DISABLE_VOLTAGE if previous_cw & CW_FAULT_RESET else CW_FAULT_RESET
    if target is State.SWITCH_ON_DISABLED:
        return CW_DISABLE_VOLTAGE
    if target is State.SWITCHED_ON and state is State.OPERATION_ENABLED:
        return CW_DISABLE_OPERATION
    if target is State.SWITCHED_ON and state is State.SWITCHED_ON:
        return None
    return _TOWARDS_ENABLED[state]


class DeviceStateMachine:
    """
    The drive's side: controlword writes move the state; the statusword reports it.

    :param quick_stop_option: 0x605A. 0: disable drive function (straight to switch on
        disabled); 1..4: stop, then switch on disabled; 5..8: stop and stay in quick stop
        active (enable operation resumes, transition 16). A torque drive stops by zeroing the
        torque for a period (:meth:`quick_stop_done`).
    """

    def __init__(self, quick_stop_option: int = 2) -> None:
        self.state = State.NOT_READY_TO_SWITCH_ON
        self.quick_stop_option = quick_stop_option
        #: fault injection: a drive that will not enter operation enabled
        self.refuse_enable = False
        self.warning = False
        #: (transition number, from, to), in order
        self.transitions: List[Tuple[int, State, State]] = []
        self._last_cw = 0

    @property
    def statusword(self) -> int:
        """Return the statusword of the current state."""
        return STATUSWORD[self.state] | (SW_WARNING if self.warning else 0)

    @property
    def torque_enabled(self) -> bool:
        """Tell whether the power stage applies the target (operation enabled only)."""
        return self.state in TORQUE_STATES

    def _go(self, number: int, to: State) -> None:
        self.transitions.append((number, self.state, to))
        self.state = to

    def initialised(self) -> None:
        """Self-test done (transition 1)."""
        if self.state is State.NOT_READY_TO_SWITCH_ON:
            self._go(1, State.SWITCH_ON_DISABLED)

    def fault(self) -> None:
        """Go through fault reaction active into the fault state, transitions 13 and 14."""
        if self.state not in FAULT_STATES:
            self._go(13, State.FAULT_REACTION_ACTIVE)
            self._go(14, State.FAULT)

    def quick_stop_done(self) -> None:
        """Leave quick stop once it has stopped the axis (transition 12, options 1..4)."""
        if self.state is State.QUICK_STOP_ACTIVE and self.quick_stop_option <= 4:
            self._go(12, State.SWITCH_ON_DISABLED)

    def controlword(self, cw: int) -> State:
        """Apply a controlword write; return the new state."""
        rising_reset = bool(cw & CW_FAULT_RESET) and not self._last_cw & CW_FAULT_RESET
        self._last_cw = cw
        state = self.state
        if state is State.FAULT:
            if rising_reset:
                self._go(15, State.SWITCH_ON_DISABLED)
        elif state not in (State.NOT_READY_TO_SWITCH_ON, State.FAULT_REACTION_ACTIVE) \
                and not cw & CW_FAULT_RESET:   # bit 7 set outside fault: no command
            self._command(state, command_of(cw))
        return self.state

    def _command(self, state: State, cmd: str) -> None:
        stop = cmd in ('disable voltage', 'quick stop')
        enable = cmd == 'enable operation' and not self.refuse_enable
        if state is State.SWITCH_ON_DISABLED:
            if cmd == 'shutdown':
                self._go(2, State.READY_TO_SWITCH_ON)
        elif state is State.READY_TO_SWITCH_ON:
            if stop:
                self._go(7, State.SWITCH_ON_DISABLED)
            elif cmd in ('switch on', 'enable operation'):
                self._go(3, State.SWITCHED_ON)
                if enable:
                    self._go(4, State.OPERATION_ENABLED)
        elif state is State.SWITCHED_ON:
            if stop:
                self._go(10, State.SWITCH_ON_DISABLED)
            elif cmd == 'shutdown':
                self._go(6, State.READY_TO_SWITCH_ON)
            elif enable:
                self._go(4, State.OPERATION_ENABLED)
        elif state is State.OPERATION_ENABLED:
            self._from_operation_enabled(cmd)
        elif state is State.QUICK_STOP_ACTIVE:
            if cmd == 'disable voltage':
                self._go(12, State.SWITCH_ON_DISABLED)
            elif enable and 5 <= self.quick_stop_option <= 8:
                self._go(16, State.OPERATION_ENABLED)

    def _from_operation_enabled(self, cmd: str) -> None:
        if cmd == 'disable voltage':
            self._go(9, State.SWITCH_ON_DISABLED)
        elif cmd == 'quick stop':
            self._go(11, State.QUICK_STOP_ACTIVE)
            if self.quick_stop_option == 0:
                self._go(12, State.SWITCH_ON_DISABLED)
        elif cmd == 'shutdown':
            self._go(8, State.READY_TO_SWITCH_ON)
        elif cmd == 'switch on':
            self._go(5, State.SWITCHED_ON)
