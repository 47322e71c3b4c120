"""The CiA 402 power state machine on literal controlword / statusword values (both sides)."""

from friction_drive_axis.hardware.cia402 import state_machine as sm
from friction_drive_axis.hardware.cia402.state_machine import (DeviceStateMachine,
                                                               next_controlword, State, state_of)
import pytest


@pytest.mark.parametrize('sw, state', [
    (0x0000, State.NOT_READY_TO_SWITCH_ON), (0x0250, State.SWITCH_ON_DISABLED),
    (0x0240, State.SWITCH_ON_DISABLED), (0x0231, State.READY_TO_SWITCH_ON),
    (0x0233, State.SWITCHED_ON), (0x0237, State.OPERATION_ENABLED),
    (0x1237, State.OPERATION_ENABLED), (0x0217, State.QUICK_STOP_ACTIVE),
    (0x021F, State.FAULT_REACTION_ACTIVE), (0x0218, State.FAULT), (0x0208, State.FAULT),
    (0x02B3, State.SWITCHED_ON)])     # warning bit 7 does not change the state
def test_statusword_decodes_by_the_cia402_masks(sw, state):
    assert state_of(sw) is state


def test_an_invalid_statusword_is_no_state():
    assert state_of(0x0001) is None   # ready to switch on without switch on disabled clear


# (start, controlword, end, transition numbers of the CiA 402 diagram)
TABLE = [
    (State.SWITCH_ON_DISABLED, 0x0006, State.READY_TO_SWITCH_ON, [2]),
    (State.READY_TO_SWITCH_ON, 0x0007, State.SWITCHED_ON, [3]),
    (State.READY_TO_SWITCH_ON, 0x000F, State.OPERATION_ENABLED, [3, 4]),
    (State.SWITCHED_ON, 0x000F, State.OPERATION_ENABLED, [4]),
    (State.OPERATION_ENABLED, 0x0007, State.SWITCHED_ON, [5]),
    (State.SWITCHED_ON, 0x0006, State.READY_TO_SWITCH_ON, [6]),
    (State.READY_TO_SWITCH_ON, 0x0000, State.SWITCH_ON_DISABLED, [7]),
    (State.READY_TO_SWITCH_ON, 0x0002, State.SWITCH_ON_DISABLED, [7]),
    (State.OPERATION_ENABLED, 0x0006, State.READY_TO_SWITCH_ON, [8]),
    (State.OPERATION_ENABLED, 0x0000, State.SWITCH_ON_DISABLED, [9]),
    (State.SWITCHED_ON, 0x0000, State.SWITCH_ON_DISABLED, [10]),
    (State.SWITCHED_ON, 0x0002, State.SWITCH_ON_DISABLED, [10]),
    (State.OPERATION_ENABLED, 0x0002, State.QUICK_STOP_ACTIVE, [11]),
    (State.QUICK_STOP_ACTIVE, 0x0000, State.SWITCH_ON_DISABLED, [12]),
    (State.FAULT, 0x0080, State.SWITCH_ON_DISABLED, [15]),
    (State.SWITCH_ON_DISABLED, 0x000F, State.SWITCH_ON_DISABLED, []),   # no shortcut
    (State.SWITCHED_ON, 0x0086, State.SWITCHED_ON, []),                 # bit 7 outside fault
    (State.OPERATION_ENABLED, 0x000F, State.OPERATION_ENABLED, []),     # already there
]


def _machine_in(state: State, quick_stop_option: int = 2) -> DeviceStateMachine:
    m = DeviceStateMachine(quick_stop_option)
    m.initialised()
    words = {State.SWITCH_ON_DISABLED: [], State.READY_TO_SWITCH_ON: [0x0006],
             State.SWITCHED_ON: [0x0006, 0x0007], State.FAULT: [],
             State.OPERATION_ENABLED: [0x0006, 0x0007, 0x000F],
             State.QUICK_STOP_ACTIVE: [0x0006, 0x0007, 0x000F, 0x0002]}[state]
    for cw in words:
        m.controlword(cw)
    if state is State.FAULT:
        m.fault()
    m.transitions.clear()
    assert m.state is state
    return m


@pytest.mark.parametrize('start, cw, end, numbers', TABLE)
def test_transition_table_on_literal_words(start, cw, end, numbers):
    m = _machine_in(start)
    assert m.controlword(cw) is end
    assert [n for n, _, _ in m.transitions] == numbers
    assert m.statusword == sm.STATUSWORD[end]
    assert state_of(m.statusword) is end


def test_literal_statuswords_of_the_simulated_drive():
    assert sm.STATUSWORD == {
        State.NOT_READY_TO_SWITCH_ON: 0x0000, State.SWITCH_ON_DISABLED: 0x0250,
        State.READY_TO_SWITCH_ON: 0x0231, State.SWITCHED_ON: 0x0233,
        State.OPERATION_ENABLED: 0x1237, State.QUICK_STOP_ACTIVE: 0x0217,
        State.FAULT_REACTION_ACTIVE: 0x021F, State.FAULT: 0x0218}
    assert (sm.CW_SHUTDOWN, sm.CW_SWITCH_ON, sm.CW_ENABLE_OPERATION, sm.CW_DISABLE_OPERATION,
            sm.CW_DISABLE_VOLTAGE, sm.CW_QUICK_STOP, sm.CW_FAULT_RESET) == (
        0x0006, 0x0007, 0x000F, 0x0007, 0x0000, 0x0002, 0x0080)


def test_power_up_is_transition_1_and_torque_only_in_operation_enabled():
    m = DeviceStateMachine()
    assert m.statusword == 0x0000 and not m.torque_enabled
    m.initialised()
    assert m.transitions == [(1, State.NOT_READY_TO_SWITCH_ON, State.SWITCH_ON_DISABLED)]
    assert m.statusword == 0x0250
    for cw in (0x0006, 0x0007):
        m.controlword(cw)
        assert not m.torque_enabled
    m.controlword(0x000F)
    assert m.torque_enabled and m.statusword == 0x1237


def test_quick_stop_option_code_0x605a():
    m = _machine_in(State.QUICK_STOP_ACTIVE, quick_stop_option=6)   # stay in quick stop
    m.quick_stop_done()
    assert m.state is State.QUICK_STOP_ACTIVE
    assert m.controlword(0x000F) is State.OPERATION_ENABLED          # transition 16
    m = _machine_in(State.QUICK_STOP_ACTIVE, quick_stop_option=2)
    assert m.controlword(0x000F) is State.QUICK_STOP_ACTIVE          # no 16 with 1..4
    m.quick_stop_done()
    assert m.state is State.SWITCH_ON_DISABLED and m.transitions[-1][0] == 12
    m = _machine_in(State.OPERATION_ENABLED, quick_stop_option=0)
    assert m.controlword(0x0002) is State.SWITCH_ON_DISABLED         # 11 then 12 at once
    assert [n for n, _, _ in m.transitions] == [11, 12]


def test_fault_reset_needs_a_rising_edge_and_fault_is_entered_from_any_state():
    m = _machine_in(State.OPERATION_ENABLED)
    m.fault()
    assert [n for n, _, _ in m.transitions] == [13, 14] and m.statusword == 0x0218
    assert m.controlword(0x000F) is State.FAULT                      # no command in fault
    m.controlword(0x0080)
    assert m.state is State.SWITCH_ON_DISABLED
    m.fault()
    m.controlword(0x0080)   # bit 7 still high: no edge
    assert m.state is State.FAULT
    m.controlword(0x0000)
    m.controlword(0x0080)
    assert m.state is State.SWITCH_ON_DISABLED


def test_a_drive_that_refuses_enable_stays_switched_on():
    m = _machine_in(State.READY_TO_SWITCH_ON)
    m.refuse_enable = True
    assert m.controlword(0x000F) is State.SWITCHED_ON and m.statusword == 0x0233


@pytest.mark.parametrize('start', [State.SWITCH_ON_DISABLED, State.READY_TO_SWITCH_ON,
                                   State.SWITCHED_ON, State.QUICK_STOP_ACTIVE, State.FAULT,
                                   State.OPERATION_ENABLED])
@pytest.mark.parametrize('target', [State.OPERATION_ENABLED, State.SWITCHED_ON,
                                    State.SWITCH_ON_DISABLED])
def test_the_master_path_reaches_each_target_from_each_state(start, target):
    m = _machine_in(start)
    previous = 0x0080 if start is State.FAULT else 0
    words = []
    for _ in range(6):
        cw = next_controlword(state_of(m.statusword), target, previous)
        if cw is None:
            break
        words.append(cw)
        m.controlword(cw)
        previous = cw
    assert m.state is target, words


def test_the_master_path_on_literal_words():
    # from fault: reset edge, shutdown, switch on, enable operation
    assert next_controlword(State.FAULT, State.OPERATION_ENABLED, 0x0000) == 0x0080
    assert next_controlword(State.FAULT, State.OPERATION_ENABLED, 0x0080) == 0x0000
    assert next_controlword(State.SWITCH_ON_DISABLED) == 0x0006
    assert next_controlword(State.READY_TO_SWITCH_ON) == 0x0007
    assert next_controlword(State.SWITCHED_ON) == 0x000F
    assert next_controlword(State.QUICK_STOP_ACTIVE) == 0x0000
    assert next_controlword(State.OPERATION_ENABLED, State.SWITCHED_ON) == 0x0007
    for waiting in (State.FAULT_REACTION_ACTIVE, State.NOT_READY_TO_SWITCH_ON, None):
        assert next_controlword(waiting) is None
    with pytest.raises(ValueError):
        next_controlword(State.SWITCHED_ON, State.FAULT)
