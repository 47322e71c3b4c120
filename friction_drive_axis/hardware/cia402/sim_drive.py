"""
A simulated CiA 402 servo drive in cyclic synchronous torque: canopen's LocalNode + the plant.

It runs in-process on python-can's ``virtual`` bus with its own ``canopen.Network`` (so its
callbacks run in that network's notifier thread) and behaves as a CST drive does:

* object dictionary from the shipped EDS (``config/cia402_cst.eds``); canopen's SDO server, with
  live values for 0x6041, 0x6064, 0x6077, 0x6061, 0x603F and 0x1001 (read callback) and checks of
  the controlword, the mode (CST only) and the PDO mapping (write callback; raising
  ``SdoAbortedError`` there makes canopen's server send the abort);
* canopen's NMT slave: boot-up, heartbeat from 0x1017; on NMT start the drive reads its PDO
  configuration back from its own dictionary (canopen's LocalNode does not follow SDO writes);
* on each SYNC, when operational: apply the controlword and target of a synchronous RPDO
  received since the last SYNC, advance the plant one period (torque in operation enabled only),
  then send every synchronous TPDO with the values after that period: the answer to this SYNC;
* a fault sends the EMCY (error code and error register), sets 0x603F / 0x1001 and the fault
  state; a fault reset sends the EMCY "error reset";
* in quick stop active it brakes at its max torque 0x6072 on the motion its position feedback
  senses until standstill, then disables as 0x605A says (:mod:`.sim_quick_stop`).

Target codes become plant DAC codes through the drive's own units: 0x6071 per mille of 0x6076
through the plant's roller radius, the manufacturer object 0x2000 in ``fine_unit_a`` per code;
a code that is not a whole DAC code is counted (``inexact_current``). Faults it simulates are
offered as a :class:`~friction_drive_axis.hardware.fault_injection.FaultMenu` (:meth:`faults`).
"""

from collections import Counter
import struct
import threading
from typing import Dict, List, Optional, Tuple

import canopen
from canopen.objectdictionary import ODVariable
from canopen.sdo import SdoAbortedError

from friction_drive_axis.core.plant.model import FrictionDrivePlant
from friction_drive_axis.hardware.cia402 import pdo_layout
from friction_drive_axis.hardware.cia402.sim_quick_stop import SimulatedQuickStop
from friction_drive_axis.hardware.cia402.state_machine import DeviceStateMachine, MODE_CST, State
from friction_drive_axis.hardware.fault_injection import (FaultMenu, InjectableFault, integer,
                                                          no_value)

#: CiA 301 error register bits by the error code's first hex digit (0x1001)
_ERROR_REGISTER = {0x2: 0x02, 0x3: 0x04, 0x4: 0x08, 0x8: 0x10, 0xF: 0x80}
#: SDO abort codes (CiA 301) the drive sends
ABORT_VALUE_RANGE = 0x06090030
ABORT_NOT_MAPPABLE = 0x06040041
ABORT_PDO_LENGTH = 0x06040042
#: EMCY code of a PDO not processed because of its length (CiA 301)
EMCY_PDO_LENGTH = 0x8210
FINE_TARGET = 0x2000


def _round(x: float) -> int:
    return int(x + 0.5) if x >= 0.0 else -int(0.5 - x)


class SimulatedDrive402:
    """
    The plant behind a CiA 402 CST drive on a python-can bus.

    :param eds: path of the drive's EDS.
    :param node_id: its node ID.
    :param plant: the simulated axis (kept across stop/start: its noise stream is never
        reseeded).
    :param fine_unit_a: current of one code of the manufacturer object 0x2000 [A].
    :param channel: python-can channel; ``interface`` its interface (``virtual``).
    """

    def __init__(self, eds: str, node_id: int, plant: FrictionDrivePlant, *,
                 fine_unit_a: float, channel: str, interface: str = 'virtual') -> None:
        self.od = canopen.import_od(eds, node_id)
        self.node_id = node_id
        self.plant = plant
        self.roller_radius_m = plant.config.roller_radius_m
        self.fine_unit_a = fine_unit_a
        self.channel = channel
        self.interface = interface
        self.sm = DeviceStateMachine(self.od[0x605A].default)
        self.counters: Counter = Counter()
        self.node = canopen.LocalNode(node_id, self.od)
        self.node.add_read_callback(self._on_read)
        self.node.add_write_callback(self._on_write)
        self.network: Optional[canopen.Network] = None
        self._lock = threading.RLock()
        self.mode = 0
        self.error_code = 0
        self.error_register = 0
        self._target = 0            # code of the target object in the last RPDO
        self._target_index = 0x6071
        self._code = 0              # plant DAC code applied over the last period
        self._silent = 0
        self._muted = False
        self._heartbeat_stopped = False
        #: fault injection: go silent (no SDO answers, no TPDOs) on NMT start
        self.mute_at_start = False
        self._aborts: Dict[Tuple[int, int], int] = {}
        self._sync_rx: List[Tuple[object, struct.Struct, List[int]]] = []
        self._sync_tx: List[Tuple[int, struct.Struct, List[int]]] = []
        self._counts_before = 0     # position actual at the last SYNC
        #: the braking in quick stop active (:mod:`.sim_quick_stop`)
        self.quick_stop = SimulatedQuickStop(self.sm, plant.encoder.resolution_m, plant.dt_s,
                                             self.counters)
        #: SYNCs the drive's thread has finished (the master's grace for a starved thread)
        self.syncs_done = 0
        self.tpdos_sent = 0

    # -- lifecycle -----------------------------------------------------------------------------
    @property
    def running(self) -> bool:
        """Tell whether the drive is connected."""
        return self.network is not None

    def start(self) -> None:
        """Connect, boot (boot-up message, self-test) and enter pre-operational (idempotent)."""
        if self.network is not None:
            return
        net = canopen.Network()
        net.NOTIFIER_CYCLE = 0.05   # disconnect waits up to one cycle (default 1 s)
        net.connect(interface=self.interface, channel=self.channel, ignore_config=True)
        net[self.node_id] = self.node            # associate: SDO server + NMT slave subscribe
        sdo_rx = 0x600 + self.node_id
        net.unsubscribe(sdo_rx, self.node.sdo.on_request)
        net.subscribe(sdo_rx, self._on_sdo_request)  # so that a mute drive drops requests
        net.subscribe(self.node.sdo[0x1005].raw & 0x7FF, self._on_sync)
        net.subscribe(0, self._on_nmt)            # after the NMT slave's own handler
        self.network = net
        self.node.nmt.state = 'INITIALISING'      # sends the boot-up message
        with self._lock:
            self.sm.initialised()
        self.node.nmt.state = 'PRE-OPERATIONAL'   # starts the heartbeat (0x1017)

    def stop(self) -> None:
        """Stop the heartbeat and disconnect (idempotent)."""
        net = self.network
        if net is None:
            return
        self.node.nmt.stop_heartbeat()
        net.disconnect()
        sdo_rx = 0x600 + self.node_id   # LocalNode.remove_network expects its own callback back
        net.unsubscribe(sdo_rx, self._on_sdo_request)
        net.subscribe(sdo_rx, self.node.sdo.on_request)
        self.node.remove_network()
        self.network = None

    # -- fault injection -----------------------------------------------------------------------
    def faults(self) -> FaultMenu:
        """Return the faults this drive simulates (the driver's ``sim.fault``)."""
        code = integer(0x1000, 0xFFFF)
        return FaultMenu('simulated CiA 402 drive', [
            InjectableFault('emcy', 'CODE', 'fault state, 0x603F = CODE, EMCY sent', code,
                            lambda c: self.fault(c, emcy=True)),
            InjectableFault('fault_bit', 'CODE', 'fault state, 0x603F = CODE, no EMCY', code,
                            lambda c: self.fault(c, emcy=False)),
            InjectableFault('lost_sync', 'N', 'answer none of the next N SYNCs',
                            integer(1, 10**6), self.silence),
            InjectableFault('heartbeat_loss', '', 'the heartbeat producer stops', no_value,
                            lambda _: self.stop_heartbeat()),
            InjectableFault('sdo_abort', 'INDEX:SUB [ABORT]', 'abort every SDO write to the '
                            'object (ABORT default 0x06040041); at start-up it fails the '
                            'configuration', _parse_abort, lambda v: self.abort_sdo_write(*v)),
            InjectableFault('refuse_enable', '', 'stay switched on when told to enable '
                            'operation', no_value, lambda _: self._refuse(True)),
            InjectableFault('mute', '', 'answer nothing (no SDO, no TPDO); heartbeat goes on',
                            no_value, lambda _: self.mute(True)),
        ], self.heal)

    def fault(self, code: int, emcy: bool = True) -> None:
        """Fault the drive: fault state, 0x603F = ``code``, EMCY sent if ``emcy``, torque off."""
        with self._lock:
            self.sm.fault()
            self.error_code = code
            self.error_register = 0x01 | _ERROR_REGISTER.get(code >> 12, 0)
        self.counters['faults'] += 1
        if emcy and self.network is not None:
            self.node.emcy.send(code, self.error_register, b'\x00' * 5)

    def silence(self, syncs: int) -> None:
        """Answer none of the next ``syncs`` SYNCs (the plant keeps running; 0 ends it)."""
        with self._lock:
            self._silent = max(0, syncs)

    def mute(self, on: bool = True) -> None:
        """Answer nothing (no SDO responses, no TPDOs); the heartbeat is not affected."""
        self._muted = on

    def stop_heartbeat(self) -> None:
        """Stop the heartbeat producer (a drive whose CAN stack hangs)."""
        self.node.nmt.stop_heartbeat()
        self._heartbeat_stopped = True
        self.counters['heartbeat_stopped'] += 1

    def abort_sdo_write(self, index: int, subindex: int, code: int = ABORT_NOT_MAPPABLE) -> None:
        """Abort every SDO write to ``index:subindex`` with ``code``."""
        self._aborts[(index, subindex)] = code

    def _refuse(self, on: bool) -> None:
        with self._lock:
            self.sm.refuse_enable = on

    def heal(self) -> None:
        """End every injected condition but a latched drive fault (that needs a fault reset)."""
        self.silence(0)
        self.mute(False)
        self.mute_at_start = False
        self._aborts.clear()
        self._refuse(False)
        if self.network is not None and self._heartbeat_stopped:
            self.node.nmt.start_heartbeat(self.node.sdo[0x1017].raw)
        self._heartbeat_stopped = False

    # -- SDO server hooks ----------------------------------------------------------------------
    def _on_sdo_request(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if self._muted:
            self.counters['sdo_dropped'] += 1
            return
        self.node.sdo.on_request(can_id, data, timestamp)

    def _on_read(self, index: int, subindex: int, od) -> Optional[int]:
        with self._lock:
            return self._live(index)

    def _live(self, index: int) -> Optional[int]:
        if index == 0x6041:
            return self.sm.statusword
        if index == 0x6064:
            return self.plant.output_counts() + self._stored(0x607C)
        if index == 0x6077:
            return self._torque_actual()
        if index == 0x6061:
            return self.mode
        if index == 0x603F:
            return self.error_code
        if index == 0x1001:
            return self.error_register
        return None

    def _stored(self, index: int, subindex: int = 0) -> int:
        """Return a value of the drive's own dictionary (what the master wrote, or default)."""
        obj = self.od[index]
        var = obj if isinstance(obj, ODVariable) else obj[subindex]
        data = self.node.data_store.get(index, {}).get(var.subindex)
        return var.decode_raw(data) if data is not None else var.default

    def _on_write(self, index: int, subindex: int, od, data: bytes) -> None:
        code = self._aborts.get((index, subindex))
        if code is not None:
            self.counters['sdo_aborts'] += 1
            raise SdoAbortedError(code)
        if index == 0x6040:
            with self._lock:
                self._controlword(od.decode_raw(data))
        elif index == 0x6060:
            mode = od.decode_raw(data)
            if mode != MODE_CST:
                raise SdoAbortedError(ABORT_VALUE_RANGE)   # CST only
            self.mode = mode
        elif index == 0x605A:
            with self._lock:
                self.sm.quick_stop_option = od.decode_raw(data)
        elif 0x1600 <= index <= 0x17FF or 0x1A00 <= index <= 0x1BFF:
            self._check_mapping(index, subindex, od.decode_raw(data))

    def _check_mapping(self, index: int, subindex: int, value: int) -> None:
        if subindex:
            obj, sub = value >> 16, (value >> 8) & 0xFF
            if value and (obj not in self.od or not self._mappable(obj, sub)):
                raise SdoAbortedError(ABORT_NOT_MAPPABLE)
            return
        bits = sum(self._stored(index, s) & 0xFF for s in range(1, value + 1))
        if bits > 64:
            raise SdoAbortedError(ABORT_PDO_LENGTH)

    def _mappable(self, index: int, subindex: int) -> bool:
        obj = self.od[index]
        var = obj if isinstance(obj, ODVariable) else obj[subindex]
        return bool(var.pdo_mappable)

    def _controlword(self, cw: int) -> None:
        before = self.sm.state
        self.sm.controlword(cw)
        if before is State.FAULT and self.sm.state is State.SWITCH_ON_DISABLED:
            self.error_code = 0
            self.error_register = 0
            self.node.emcy.reset()                  # EMCY 0x0000: error reset

    # -- NMT and the cycle ---------------------------------------------------------------------
    def _on_nmt(self, can_id: int, data: bytearray, timestamp: float) -> None:
        _, node = struct.unpack_from('BB', data)
        if node not in (0, self.node_id) or self.node.nmt.state != 'OPERATIONAL':
            return
        self.node.rpdo.read()    # the mapping the master wrote, from the drive's own dictionary
        self.node.tpdo.read()
        sync_rx, sync_tx = [], []
        for m in self.node.rpdo.map.values():
            if not m.enabled:
                continue
            indices = [var.index for var in m]
            if FINE_TARGET in indices:
                self._target_index = FINE_TARGET
            elif 0x6071 in indices:
                self._target_index = 0x6071
            if m.trans_type is not None and m.trans_type <= 240:
                sync_rx.append((m, pdo_layout.layout(m), indices))
        for m in self.node.tpdo.map.values():
            if m.enabled and m.trans_type is not None and 1 <= m.trans_type <= 240:
                sync_tx.append((m.cob_id, pdo_layout.layout(m), [var.index for var in m]))
        with self._lock:
            self._sync_rx, self._sync_tx = sync_rx, sync_tx
        if self.mute_at_start:
            self._muted = True

    def _torque_actual(self) -> int:
        """Return the torque of the current DAC code, per mille of 0x6076."""
        torque_nm = self.plant.dac.force_n(self._code) * self.roller_radius_m
        return _round(torque_nm / (self._stored(0x6076) * 1e-3) * 1000.0)

    def _dac_code(self, target: int) -> int:
        """Return the plant's DAC code for a target code (exact when the units agree)."""
        dac = self.plant.dac
        if self._target_index == FINE_TARGET:
            code = target * self.fine_unit_a / dac.lsb_a
        else:
            force_n = target * self._stored(0x6076) * 1e-6 / self.roller_radius_m
            code = force_n / dac.lsb_n
        rounded = _round(code)
        if abs(code - rounded) > 1e-6:
            self.counters['inexact_current'] += 1
        return max(dac.code_min, min(dac.code_max, rounded))

    def _on_sync(self, can_id: int, data: bytearray, timestamp: float) -> None:
        try:
            self._cycle()
        finally:
            self.syncs_done += 1

    def _cycle(self) -> None:
        if self.node.nmt.state != 'OPERATIONAL' or self._muted:
            return
        with self._lock:
            self.counters['syncs'] += 1
            for m, layout, indices in self._sync_rx:
                if m.is_received:   # received since the last SYNC: applied at this one
                    m.is_received = False
                    self._apply_rpdo(m.data, layout, indices)
            counts = self.plant.output_counts()
            if self.sm.state is State.QUICK_STOP_ACTIVE:
                self._code = self.quick_stop.code(counts - self._counts_before,
                                                  self._brake_code())
            else:
                self.quick_stop.end()
                self._code = self._dac_code(self._target) if self.sm.torque_enabled else 0
            self._counts_before = counts
            self.plant.apply_code(self._code)
            if self._silent:
                self._silent -= 1
                self.counters['silenced'] += 1
                return
            for cob_id, layout, indices in self._sync_tx:
                values = [self._value(index) for index in indices]
                self.network.send_message(cob_id, layout.pack(*values))
                self.tpdos_sent += 1

    def _brake_code(self) -> int:
        """Return the DAC code of the max torque 0x6072 (per mille of 0x6076), positive."""
        torque_nm = self._stored(0x6072) * 1e-3 * self._stored(0x6076) * 1e-3
        dac = self.plant.dac
        return min(dac.code_max, -dac.code_min,
                   _round(torque_nm / self.roller_radius_m / dac.lsb_n))

    def _apply_rpdo(self, data: bytes, layout: struct.Struct, indices: List[int]) -> None:
        if len(data) < layout.size:
            self.counters['rpdo_length_errors'] += 1
            self.node.emcy.send(EMCY_PDO_LENGTH, 0x11)
            return
        for index, value in zip(indices, layout.unpack_from(data)):
            if index == 0x6040:
                self._controlword(value)
            elif index == self._target_index:
                self._target = value

    def _value(self, index: int) -> int:
        value = self._live(index)
        return value if value is not None else self._stored(index)


def _parse_abort(text: str) -> Tuple[int, int, int]:
    """Parse ``'INDEX:SUB [ABORT]'`` (hex with 0x, or decimal)."""
    obj, _, code = text.partition(' ')
    index, sep, sub = obj.partition(':')
    if not sep:
        raise ValueError(f'INDEX:SUB, got {text!r}')
    return (integer(0x1000, 0xFFFF)(index), integer(0, 255)(sub),
            integer(0x05000000, 0x08FFFFFF)(code.strip()) if code.strip()
            else ABORT_NOT_MAPPABLE)
