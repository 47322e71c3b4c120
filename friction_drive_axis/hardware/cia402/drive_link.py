"""
The master's link to one CiA 402 drive: the canopen library for everything but the cyclic path.

:class:`DriveLink` opens a ``canopen.Network`` (``ignore_config=True``: ROS parameters are the
only configuration) with a ``RemoteNode`` built from the EDS, and does the start-up the backend's
``open()`` needs, all over SDO and NMT: NMT pre-operational, the identity check (0x1000, 0x1018,
CST in 0x6502), the rated torque 0x6076 against ``canopen.rated_torque_mnm``, the drive settings
(mode 10, 0x605A, 0x6065, 0x607C, 0x1006, 0x60C2, 0x1017), the PDO mapping (written with
``pdo.save()``, read back and compared), the power state machine walked by SDO
(:meth:`DriveLink.walk`) and NMT start. An SDO abort or timeout becomes a
:class:`~friction_drive_axis.errors.BackendError` naming the object
(:meth:`DriveLink.sdo`); canopen's own exception does not say which object it was.

canopen runs every callback in its notifier thread, where an SDO request would wait for a
response only that thread can deliver; so the callbacks here only queue (TPDO payloads, EMCY
entries) or store (the last heartbeat, on the monotonic clock), and the backend acts on them in
its own thread. ``Network.disconnect`` waits up to ``NOTIFIER_CYCLE`` for the notifier (1 s by
default): it is set to 50 ms.
"""

from collections import deque
import queue
import struct
import time
from typing import Any, Callable, Deque, List, Optional, Tuple

import can
import canopen
from canopen.emcy import EmcyError
from canopen.sdo import SdoAbortedError, SdoCommunicationError

from friction_drive_axis.core.config.canopen import CanopenConfig
from friction_drive_axis.errors import BackendError, BackendTimeoutError, ConfigurationError
from friction_drive_axis.hardware.cia402 import pdo_layout
from friction_drive_axis.hardware.cia402.scaling import TargetScaling
from friction_drive_axis.hardware.cia402.state_machine import (MODE_CST, next_controlword, State,
                                                               state_of, SUPPORTED_MODE_CST)

#: NMT state the heartbeat reports in operational
NMT_OPERATIONAL = 5
#: how long :meth:`DriveLink.walk` waits between statusword reads of a slow transition [s]
_POLL_S = 0.001


def interpolation_period(period_s: float) -> Tuple[int, int]:
    """
    Return 0x60C2 (value, index) for a period: ``value * 10^index`` s, value an U8.

    :raises ConfigurationError: no index from -3 to -6 gives a whole value of at most 255.
    """
    for index in (-3, -4, -5, -6):
        value = period_s / 10.0 ** index
        if abs(value - round(value)) < 1e-6 and 1 <= round(value) <= 255:
            return round(value), index
    raise ConfigurationError('rate_hz', 1.0 / period_s,
                             'a period of 1..255 times 1 ms, 100 us, 10 us or 1 us (0x60C2)')


class DriveLink:
    """
    One drive on one CANopen network, as the master sees it.

    :param config: the ``canopen.*`` section.
    :param eds: path of the EDS/DCF.
    :param scaling: the target object the RPDO carries.
    """

    def __init__(self, config: CanopenConfig, eds: str, scaling: TargetScaling) -> None:
        self.config = config
        self.scaling = scaling
        self.od = canopen.import_od(eds, config.node_id)
        self.node = canopen.RemoteNode(config.node_id, self.od)
        self.node.sdo.RESPONSE_TIMEOUT = config.sdo_timeout_s
        self.node.emcy.add_callback(self._on_emcy)
        self.node.nmt.add_heartbeat_callback(self._on_heartbeat)
        self.network: Optional[canopen.Network] = None
        #: TPDO payloads, in arrival order (filled by the notifier thread)
        self.rx: 'queue.SimpleQueue[bytes]' = queue.SimpleQueue()
        #: EMCY entries not yet handled (filled by the notifier thread)
        self.emcy: Deque[EmcyError] = deque()
        #: (monotonic time, NMT state) of the last heartbeat (state None: none since open)
        self.heartbeat: Tuple[float, Optional[int]] = (time.monotonic(), None)
        #: TPDO payloads received since construction
        self.answers = 0
        self.rpdo_cob_id = 0
        self.rx_struct = struct.Struct('<H')
        self.tx_struct = struct.Struct('<H')
        #: the objects the TPDO carries, in order
        self.tx_indices: List[int] = []
        #: optional settings the EDS does not have (not written)
        self.skipped: List[str] = []

    # -- connection ----------------------------------------------------------------------------
    def connect(self) -> None:
        """
        Open the bus and attach the drive's node.

        :raises BackendError: the interface cannot be opened.
        """
        cfg = self.config
        net = canopen.Network()
        net.NOTIFIER_CYCLE = 0.05
        try:
            net.connect(interface=cfg.interface, channel=cfg.channel, bitrate=cfg.bitrate,
                        ignore_config=True)
        except (can.CanError, ImportError, OSError, ValueError, TypeError) as err:
            raise BackendError(f'cannot open CAN interface {cfg.interface!r} channel '
                               f'{cfg.channel!r}: {err}') from err
        net.add_node(self.node)
        self.network = net
        self.drain()
        self.emcy.clear()
        self.heartbeat = (time.monotonic(), None)

    def disconnect(self) -> None:
        """Stop a periodic SYNC, leave NMT operational and close the bus (idempotent)."""
        net = self.network
        if net is None:
            return
        net.sync.stop()
        try:
            self.node.nmt.state = 'PRE-OPERATIONAL'
        except can.CanError:
            pass
        net.disconnect()
        self.node.remove_network()
        self.network = None

    def drain(self) -> int:
        """Drop every queued TPDO payload; return how many."""
        n = 0
        while True:
            try:
                self.rx.get_nowait()
            except queue.Empty:
                return n
            n += 1

    # -- SDO -----------------------------------------------------------------------------------
    def sdo(self, what: str, fn: Callable[[], Any]) -> Any:
        """
        Run one SDO access; its failures become BackendError naming the object.

        :param what: e.g. ``'0x6041 read'``.
        :raises BackendTimeoutError: no SDO response.
        :raises BackendError: an SDO abort or a CAN error.
        """
        try:
            return fn()
        except SdoAbortedError as err:
            raise BackendError(f'drive refused {what}: SDO abort {err}') from err
        except SdoCommunicationError as err:
            raise BackendTimeoutError(f'no SDO answer for {what}: {err}') from err
        except can.CanError as err:
            raise BackendError(f'CAN error during {what}: {err}') from err

    def read(self, index: int, subindex: Optional[int] = None) -> int:
        """Return an object's value, read by SDO."""
        var = self.node.sdo[index] if subindex is None else self.node.sdo[index][subindex]
        return self.sdo(_name(index, subindex, 'read'), lambda: var.raw)

    def write(self, index: int, subindex: Optional[int], value: int) -> None:
        """Write an object's value by SDO."""
        var = self.node.sdo[index] if subindex is None else self.node.sdo[index][subindex]
        self.sdo(_name(index, subindex, 'write'), lambda: setattr(var, 'raw', value))

    # -- start-up ------------------------------------------------------------------------------
    def configure(self, period_s: float, lockstep: bool) -> None:
        """
        Pre-operational, identity, settings and PDO mapping (lifecycle *configure*, first half).

        :raises BackendError: an SDO abort or timeout, a foreign drive, a mapping that reads
            back otherwise.
        :raises ConfigurationError: a rated torque that differs from the drive's.
        """
        cfg = self.config
        self.node.nmt.state = 'PRE-OPERATIONAL'
        for index, sub in ((0x1000, None), (0x1018, 1), (0x1018, 2)):
            got, want = self.read(index, sub), self._default(index, sub)
            if got != want:
                raise BackendError(f'drive identity {_name(index, sub)}: {got:#x}, the EDS '
                                   f'says {want:#x}')
        if 0x6502 in self.od and not self.read(0x6502) & SUPPORTED_MODE_CST:
            raise BackendError('the drive does not support cyclic synchronous torque (0x6502 '
                               'bit 9)')
        rated = self.read(0x6076)
        if rated != cfg.rated_torque_mnm:
            raise ConfigurationError('canopen.rated_torque_mnm', cfg.rated_torque_mnm,
                                     f"{rated} (the drive's 0x6076)")
        value, exponent = interpolation_period(period_s)
        self.write(0x6060, None, MODE_CST)
        optional = [(0x605A, None, cfg.quick_stop_option),
                    (0x6065, None, cfg.following_error_window), (0x607C, None, cfg.home_offset),
                    (0x1006, None, 0 if lockstep else round(period_s * 1e6)),
                    (0x60C2, 1, value), (0x60C2, 2, exponent), (0x1017, None, cfg.heartbeat_ms)]
        self.skipped = []
        for index, sub, v in optional:
            if index in self.od:
                self.write(index, sub, v)
            else:
                self.skipped.append(f'0x{index:04X}')
        self._map_pdos()

    def _default(self, index: int, subindex: Optional[int]) -> int:
        obj = self.od[index] if subindex is None else self.od[index][subindex]
        return obj.default

    def wanted_maps(self) -> Tuple[List[Tuple[int, int, int]], List[Tuple[int, int, int]]]:
        """Return the (index, subindex, bits) of RPDO1 and TPDO1 as the backend needs them."""
        s = self.scaling
        rx = [(0x6040, 0, 16), (s.index, s.subindex, s.bits)]
        tx = [(0x6041, 0, 16), (0x6064, 0, 32)]
        if self.config.map_torque_actual:
            tx.append((0x6077, 0, 16))
        return rx, tx

    def _map_pdos(self) -> None:
        node, node_id = self.node, self.config.node_id
        rx, tx = self.wanted_maps()
        for maps, wanted, base in ((node.rpdo, rx, 0x200), (node.tpdo, tx, 0x180)):
            for n, m in maps.map.items():
                m.clear()
                m.cob_id = base + 0x100 * (n - 1) + node_id
                m.enabled = n == 1
                if n == 1:
                    for index, sub, _ in wanted:
                        m.add_variable(index, sub)
                    m.trans_type = 1            # synchronous, every SYNC
                    m.rtr_allowed = False
        self.sdo('PDO mapping', node.pdo.save)
        self.sdo('PDO mapping read-back', node.pdo.read)
        rpdo, tpdo = node.rpdo[1], node.tpdo[1]
        got_rx, got_tx = pdo_layout.entries(rpdo), pdo_layout.entries(tpdo)
        others = [m.name for maps in (node.rpdo, node.tpdo)
                  for n, m in maps.map.items() if n != 1 and m.enabled]
        if (got_rx, got_tx) != (rx, tx) or others or tpdo.trans_type != 1 \
                or not (tpdo.enabled and rpdo.enabled):
            raise BackendError(f'PDO mapping read back as RPDO1 {got_rx}, TPDO1 {got_tx}, '
                               f'also enabled {others}; wanted RPDO1 {rx}, TPDO1 {tx}')
        self.rpdo_cob_id = rpdo.cob_id
        self.rx_struct = pdo_layout.layout(rpdo)
        self.tx_struct = pdo_layout.layout(tpdo)
        self.tx_indices = [var.index for var in tpdo]
        self.network.subscribe(tpdo.cob_id, self._on_tpdo)

    def start(self, periodic_sync_s: Optional[float]) -> None:
        """
        Start the drive by NMT (the end of lifecycle *configure*).

        :param periodic_sync_s: start a periodic SYNC of this period [s] (None: the driver
            sends each SYNC).
        """
        self.node.nmt.state = 'OPERATIONAL'
        if periodic_sync_s is not None:
            self.network.sync.start(periodic_sync_s)

    def walk(self, target: State, previous_cw: int) -> int:
        """
        Drive the power state machine to ``target`` by SDO (controlword, statusword).

        :param previous_cw: the controlword the drive holds (a fault reset needs an edge).
        :returns: the statusword showing ``target``.
        :raises BackendError: not there within ``canopen.state_timeout_s``, or an SDO failure.
        """
        deadline = time.monotonic() + self.config.state_timeout_s
        previous = previous_cw
        while True:
            sw = self.read(0x6041)
            state = state_of(sw)
            if state is target:
                return sw
            if time.monotonic() > deadline:
                raise BackendError(f'drive did not reach {target.value}: statusword '
                                   f'0x{sw:04X} ({state.value if state else "invalid"})')
            cw = next_controlword(state, target, previous)
            if cw is not None and cw != previous:
                self.write(0x6040, None, cw)
                previous = cw
            else:
                time.sleep(_POLL_S)   # an automatic transition, or a slow drive

    # -- the cyclic path -----------------------------------------------------------------------
    def send_cycle(self, controlword: int, code: int, sync: bool) -> None:
        """
        Send RPDO1 (controlword, target code), then a SYNC if ``sync``.

        :raises can.CanError: the send failed (the backend wraps it).
        """
        net = self.network
        net.send_message(self.rpdo_cob_id, self.rx_struct.pack(controlword, code))
        if sync:
            net.sync.transmit()

    # -- notifier-thread callbacks: queue and store only ---------------------------------------
    def _on_tpdo(self, can_id: int, data: bytearray, timestamp: float) -> None:
        self.answers += 1
        self.rx.put(bytes(data))

    def _on_emcy(self, entry: EmcyError) -> None:
        self.emcy.append(entry)

    def _on_heartbeat(self, state: int) -> None:
        self.heartbeat = (time.monotonic(), state)


def _name(index: int, subindex: Optional[int], what: str = '') -> str:
    obj = f'0x{index:04X}' if subindex is None else f'0x{index:04X}:{subindex}'
    return f'{obj} {what}'.strip()
