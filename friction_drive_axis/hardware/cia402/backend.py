"""
The ``canopen`` backend: a CiA 402 servo drive in cyclic synchronous torque (mode 10).

What each backend call does on the drive (by SDO unless said; the lifecycle mapping the
lifecycle driver will use is in brackets):

=====================  ========================================================================
``open()``             [configure] connect, NMT pre-operational, identity, settings, PDO
                       mapping written and read back, state machine to switched on, NMT start
``enable()``           [activate] enable operation 0x000F (from fault: reset edge 0x0080, then
                       0x0006, 0x0007, 0x000F), confirmed by the statusword
``disable()``          [deactivate] disable operation 0x0007 (switched on: no torque)
``reset_fault()``      fault reset edge 0x0080, then 0x0006, 0x0007: switched on again
``trip()``, estop,     the drive's quick stop 0x0002 at once (0x605A decides how it stops:
watchdog, travel       the simulated drive brakes at its max torque 0x6072 against the motion
limit                  it senses until standstill, then switch on disabled), and in every RPDO
                       until enabled again; while it shows quick stop active the applied
                       force reported is its torque actual 0x6077
``close()``            [cleanup] 0x0007, NMT pre-operational, disconnect
each tick              ``write_command``: RPDO1 (controlword, target code), then the SYNC;
                       ``read``: the TPDO1 answering it (lockstep: waited for; realtime: the
                       latest) with statusword, position actual 0x6064 (counts), 0x6077
=====================  ========================================================================

The first read after open (no SYNC sent yet) samples 0x6064 and 0x6041 by SDO, so opening,
enabling and a fault reset never advance the drive: with the simulated drive a lockstep run
reproduces the ``sim`` backend bit for bit (integer counts and target codes both ways) when the
target's step equals the DAC model's (:mod:`.scaling` refuses anything else).

Faults, each latched with its reason (output zero by quick stop) and counted as ``canopen_*``:
an EMCY (``drive EMCY 0x2310 (...)``, the code in diagnostics), the statusword's fault bit
(0x603F read by SDO), the drive leaving operation enabled, lost SYNC answers (lockstep:
``BackendTimeoutError`` per read, trip after ``stale_periods``; realtime: SYNCs without an
answer), heartbeat loss or an NMT state change, and at ``open()`` an SDO abort or timeout
(``BackendError``, the backend stays closed). A drive that refuses operation enabled trips
``enable refused: ...``. Lateness of the in-process simulated drive (its thread starved on a
loaded machine) is not silence: the wait goes on, at most ``open_timeout_s`` per read.
"""

import logging
import math
import queue
import time
from typing import Dict, Optional, Tuple

import can
import canopen

from friction_drive_axis.core.config.driver import DriverConfig
from friction_drive_axis.core.config.shared import SharedConfig
from friction_drive_axis.core.plant.model import FrictionDrivePlant
from friction_drive_axis.errors import BackendError, BackendTimeoutError, ConfigurationError
from friction_drive_axis.hardware.backend import AxisBackend, WAIT_SLICE_S
from friction_drive_axis.hardware.braking import DeviceQuickStop, QuickStop
from friction_drive_axis.hardware.can.layout import frame_bits_worst_case
from friction_drive_axis.hardware.cia402.drive_link import DriveLink, interpolation_period
from friction_drive_axis.hardware.cia402.scaling import (force_resolution, per_mille_force_n,
                                                         TargetScaling)
from friction_drive_axis.hardware.cia402.sim_drive import SimulatedDrive402
from friction_drive_axis.hardware.cia402.state_machine import (CW_DISABLE_OPERATION,
                                                               CW_ENABLE_OPERATION, CW_QUICK_STOP,
                                                               State, state_of)
from friction_drive_axis.hardware.cia402.supervision import DriveSupervisor
from friction_drive_axis.hardware.fault_injection import FaultMenu
from friction_drive_axis.share import config_path

_LOG = logging.getLogger(__name__)
#: the EDS of the simulated drive, in the package's config/
SHIPPED_EDS = 'cia402_cst.eds'
#: the sample (counts, statusword, torque actual per mille) the backend holds
Sample = Tuple[int, int, int]


class CanopenBackend(AxisBackend):
    """
    One axis behind a CiA 402 drive in CST (or the simulated one on the virtual bus).

    :param shared: servo rate, clock mode, DAC model (must equal the drive's step), encoder.
    :param driver: force limit, watchdog, ``canopen.*`` and (simulated drive) ``plant.*``.
    :raises ConfigurationError: a drive step that differs from the DAC model, a simulated drive
        on a bus other than ``virtual``, a cycle the bus cannot carry, or a period 0x60C2
        cannot state.
    """

    name = 'canopen'

    def __init__(self, shared: SharedConfig, driver: DriverConfig) -> None:
        super().__init__(shared, driver)
        cfg = self.config = driver.canopen
        if cfg.simulated_drive and cfg.interface != 'virtual':
            raise ConfigurationError('canopen.simulated_drive', True,
                                     "false unless canopen.interface is 'virtual' (the "
                                     'simulated drive runs in-process)')
        if cfg.target == 'torque':
            self.scaling = TargetScaling.per_mille(cfg.rated_torque_mnm, cfg.roller_radius_m)
        else:
            self.scaling = TargetScaling.current(cfg.target_index, cfg.target_subindex,
                                                 cfg.target_type, cfg.target_unit_a,
                                                 shared.force_constant_n_per_a)
        self.scaling.check_against(self.dac)
        self.resolution = force_resolution(self.scaling, self.dac,
                                           driver.plant.contact_stiffness_n_per_m)
        (_LOG.warning if self.resolution.coarse else _LOG.info)(
            'canopen backend: %s', self.resolution.statement)
        interpolation_period(shared.dt_s)   # 0x60C2 must be able to state the period
        self.lockstep = shared.clock_mode == 'lockstep'
        self._driver_sync = cfg.sync_source == 'driver'
        eds = cfg.eds_file or str(config_path(SHIPPED_EDS))
        self.link = DriveLink(cfg, eds, self.scaling)
        rx_bytes = 2 + self.scaling.bits // 8
        tx_bytes = 6 + 2 * cfg.map_torque_actual
        #: worst-case (bit-stuffed) share of the bus SYNC + RPDO1 + TPDO1 take per period
        self.bus_load = shared.rate_hz / cfg.bitrate * sum(
            frame_bits_worst_case(n) for n in (0, rx_bytes, tx_bytes))
        if self.bus_load > 1.0 and cfg.interface != 'virtual':
            raise ConfigurationError('canopen.bitrate', cfg.bitrate,
                                     f'enough for SYNC, RPDO and TPDO each period at '
                                     f'{shared.rate_hz:g} Hz (worst case '
                                     f'{100.0 * self.bus_load:.0f} % of the bus)')
        self.drive: Optional[SimulatedDrive402] = None
        if cfg.simulated_drive:
            self.drive = SimulatedDrive402(
                eds, cfg.node_id, FrictionDrivePlant(driver.plant, shared),
                fine_unit_a=cfg.target_unit_a, channel=cfg.channel, interface=cfg.interface)
        self._counts_m = shared.encoder.effective[1]
        self._stale_s = cfg.stale_periods * shared.dt_s
        self._last_fresh_s = time.monotonic()
        self._tick = 0                      # SYNCs sent (realtime periodic: TPDOs received)
        self._pending = 0                   # SYNCs not yet answered
        self._syncs_sent = 0                # what the simulated drive must have taken
        self._answers_base = self._tpdos_base = 0
        self._timeouts = 0
        self._code = 0                      # target code of the last RPDO
        self._cw = CW_DISABLE_OPERATION     # controlword of the RPDOs while not enabled
        self._sample: Optional[Sample] = None
        #: what the drive reports on its own (EMCY, heartbeat, statusword), checked each read
        self.supervisor = DriveSupervisor(self.link, cfg, self.counters, self.trip,
                                          lambda: self.fault, lambda: self.enabled)

    # -- lifecycle: open = configure, enable = activate ----------------------------------------
    def _open(self) -> None:
        link = self.link
        link.connect()
        try:
            self._start_drive()
        except BackendError:
            link.disconnect()
            raise
        self._sample = None
        self._pending = self._timeouts = 0
        self._syncs_sent = self.drive.syncs_done if self.drive is not None else 0
        self._answers_base = link.answers
        self._tpdos_base = self.drive.tpdos_sent if self.drive is not None else 0
        self.supervisor.reopen()
        self._last_fresh_s = time.monotonic()
        try:
            link.configure(self.shared.dt_s, self.lockstep)
            link.walk(State.SWITCHED_ON, 0)
            self._cw = CW_DISABLE_OPERATION
            link.start(None if self._driver_sync else self.shared.dt_s)
        except (BackendError, ConfigurationError):
            self._close()
            raise

    def _start_drive(self) -> None:
        """Boot the simulated drive, if there is one (its errors become BackendError)."""
        drive = self.drive
        try:
            if drive is not None:
                drive.start()
        except (can.CanError, OSError, ValueError) as err:
            raise BackendError(f'cannot start the simulated CiA 402 drive: {err}') from err

    def _close(self) -> None:
        self.link.disconnect()
        if self.drive is not None:
            self.drive.stop()
        self.link.drain()

    def _enable(self) -> None:
        """Enable operation (transition 4; through fault reset, 2 and 3 when needed)."""
        sw = self.link.walk(State.OPERATION_ENABLED, self._cw)
        if self._sample is not None:
            self._sample = (self._sample[0], sw, self._sample[2])
        self._cw = CW_ENABLE_OPERATION

    def _disable(self) -> None:
        """Disable operation (transition 5): no torque, the power stage stays ready."""
        self._cw = CW_DISABLE_OPERATION
        if self.is_open and self.fault is None:
            try:
                self.link.walk(State.SWITCHED_ON, CW_ENABLE_OPERATION)
            except BackendError as err:
                self.trip(f'disable: {err}')

    def _reset_fault(self) -> None:
        """Fault reset (transition 15) and back to switched on, as after open."""
        previous, self._cw = self._cw, CW_DISABLE_OPERATION
        try:
            sw = self.link.walk(State.SWITCHED_ON, previous)
        except BackendError as err:
            self.trip(f'fault reset: {err}')
            return
        if self._sample is not None:
            self._sample = (self._sample[0], sw, self._sample[2])

    def _stop_output(self) -> None:
        """Zero the torque now: quick stop on a fault, disable operation otherwise (SDO)."""
        self._code = 0
        self._cw = CW_QUICK_STOP if self.fault is not None else CW_DISABLE_OPERATION
        if self.link.network is None:
            return
        try:
            self.link.write(0x6040, None, self._cw)
        except BackendError:
            self.counters['canopen_stop_errors'] += 1

    def fault_menu(self) -> Optional[FaultMenu]:
        """Return the simulated drive's faults (None with a real drive)."""
        return self.drive.faults() if self.drive is not None else None

    def _knows_truth(self) -> bool:
        return self.drive is not None

    def _truth(self) -> Tuple[float, float, float]:
        # the simulated drive's plant, as the DBC backend reads its simulated module's
        plant = self.drive.plant
        return plant.position_m, plant.velocity_m_s, plant.friction_force_n

    # -- the tick ------------------------------------------------------------------------------
    def _write_command(self, force_n: float) -> float:
        code = self.dac.code(force_n) if self.enabled else 0
        self._code = code
        try:
            self.link.send_cycle(CW_ENABLE_OPERATION if self.enabled else self._cw, code,
                                 self._driver_sync)
        except can.CanError as err:
            self.counters['canopen_bus_errors'] += 1
            self.trip('CAN bus error')
            raise BackendError(f'CAN send failed: {err}') from err
        if self._driver_sync:
            self._tick += 1
            self._pending += 1
            self._syncs_sent += 1
        return self.dac.force_n(code)

    def _read(self):
        self.supervisor.check_async()
        if self._sample is None and not self._pending:
            self._sample = self._sample_by_sdo()
        elif self.lockstep:
            self._await_answers()
        else:
            self._take_latest()
        counts, sw, torque = self._sample
        self.supervisor.check_emcy()   # one that came before this TPDO names the fault first
        self.supervisor.check_statusword(sw)
        state = state_of(sw)
        if state is State.OPERATION_ENABLED:
            applied = self.dac.force_n(self._code)
        elif state is State.QUICK_STOP_ACTIVE:   # the drive brakes on its own: what it reports
            cfg = self.config
            applied = (per_mille_force_n(torque, cfg.rated_torque_mnm, cfg.roller_radius_m)
                       if cfg.map_torque_actual else math.nan)
        else:
            applied = 0.0
        return counts, self._tick, applied, counts * self._counts_m

    def _sample_by_sdo(self) -> Sample:
        counts = self.link.read(0x6064)
        sample = counts, self.link.read(0x6041), 0
        self._last_fresh_s = time.monotonic()
        return sample

    def _decode(self, data: bytes) -> Sample:
        values = dict(zip(self.link.tx_indices, self.link.tx_struct.unpack(data)))
        return values[0x6064], values[0x6041], values.get(0x6077, 0)

    def _await_answers(self) -> None:
        """Wait for the TPDO of every SYNC sent (in order; a late one is an older sample)."""
        cfg = self.config
        grace = cfg.open_timeout_s
        while self._pending:
            try:
                data = self._get_sliced(cfg.feedback_timeout_s)
            except queue.Empty:
                if not self.link.rx.empty():
                    continue    # it came as the wait timed out (this thread woke late)
                if grace > 0.0 and self._drive_late():
                    self.counters['canopen_drive_late'] += 1
                    grace -= cfg.feedback_timeout_s
                    continue
                self._pending = 0
                self._stale(f'no TPDO within {cfg.feedback_timeout_s!r} s of the SYNC')
            self._pending -= 1
            self._sample = self._decode(data)
        self._timeouts = 0

    def _get_sliced(self, timeout_s: float) -> bytes:
        """
        Take the next TPDO within ``timeout_s``, serving the driver between slices.

        :raises queue.Empty: none came.
        :raises BackendStateError: the driver latched a fault meanwhile (an estop).
        """
        deadline = time.monotonic() + timeout_s
        while True:
            left = deadline - time.monotonic()
            try:
                return self.link.rx.get(timeout=max(0.0, min(left, WAIT_SLICE_S)))
            except queue.Empty:
                if left <= WAIT_SLICE_S:
                    raise
            self.serve_wait()

    def _drive_late(self) -> bool:
        """Tell whether the in-process simulated drive has not yet handled what was sent."""
        d = self.drive
        return d is not None and d.running and (
            d.syncs_done < self._syncs_sent
            or d.tpdos_sent - self._tpdos_base > self.link.answers - self._answers_base)

    def _take_latest(self) -> None:
        """
        Realtime: take every TPDO queued, keep the latest; stale after ``stale_periods``.

        Staleness is wall time since the last answer (a burst of catch-up cycles sends SYNCs
        faster than any drive answers them); a simulated drive that has not yet taken the
        SYNCs sent is late, not silent (at most ``open_timeout_s`` more).
        """
        fresh = False
        while True:
            try:
                data = self.link.rx.get_nowait()
            except queue.Empty:
                break
            self._sample = self._decode(data)
            fresh = True
            if not self._driver_sync:
                self._tick += 1
        now = time.monotonic()
        if fresh:
            self._pending = self._timeouts = 0
            self._last_fresh_s = now
            return
        self.counters['canopen_stale_reads'] += 1
        age = now - self._last_fresh_s
        if age <= self._stale_s or (self._driver_sync and not self._pending):
            return
        if age <= self._stale_s + self.config.open_timeout_s and self._drive_late():
            self.counters['canopen_drive_late'] += 1
            return
        self._stale(f'no TPDO for {age * 1e3:.1f} ms', trip=True)

    def _stale(self, why: str, trip: bool = False) -> None:
        """Count a read without its answer; trip after ``stale_periods`` reads (or if ``trip``)."""
        self.counters['canopen_feedback_timeouts'] += 1
        self._timeouts += 1
        if (trip or self._timeouts >= self.config.stale_periods) and self.fault is None:
            self.trip('drive not answering SYNC')
        raise BackendTimeoutError(f'CANopen feedback stale: {why}')

    def quick_stop(self) -> QuickStop:
        """
        Return the drive's own quick stop (the fault latched at once).

        The trip's quick stop command 0x0002 makes the drive stop the motor it senses as its
        quick stop option code 0x605A says.
        """
        return DeviceQuickStop()

    # -- diagnostics ---------------------------------------------------------------------------
    def _diagnostics(self) -> Dict[str, str]:
        cfg, s = self.config, self._sample
        state = state_of(s[1]) if s else None
        _, nmt = self.link.heartbeat
        out = {'canopen_node_id': str(cfg.node_id), 'canopen_interface': cfg.interface,
               'canopen_channel': cfg.channel, 'canopen_bitrate': str(cfg.bitrate),
               'canopen_drive': 'simulated' if self.drive is not None else 'external',
               'canopen_sync_source': cfg.sync_source,
               'canopen_target': f'0x{self.scaling.index:04X}',
               'canopen_force_per_code_n': repr(self.scaling.force_per_code_n),
               'canopen_force_resolution': self.resolution.statement,
               'canopen_bus_load_worst_case': f'{self.bus_load:.3f}',
               'canopen_statusword': f'0x{s[1]:04X}' if s else '',
               'canopen_state': state.value if state else '',
               'canopen_torque_actual_n': repr(per_mille_force_n(
                   s[2], cfg.rated_torque_mnm, cfg.roller_radius_m)) if s else '',
               'canopen_error_code': f'0x{self.supervisor.drive_error_code:04X}',
               'canopen_last_emcy': self.supervisor.last_emcy,
               'canopen_nmt': canopen.nmt.NMT_STATES.get(nmt, '') if nmt is not None else '',
               'canopen_not_written': ' '.join(self.link.skipped)}
        if self.drive is not None:
            out.update({f'canopen_drive_{k}': str(v)
                        for k, v in sorted(self.drive.counters.items())})
        return out
