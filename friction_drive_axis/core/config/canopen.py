"""
Configuration of the ``canopen`` backend (the driver's ``canopen.*`` parameters).

A CiA 402 servo drive in cyclic synchronous torque (mode 10) over CANopen: its object
dictionary (an EDS or DCF file) and node ID, the bus, the target object and its scaling, the
drive settings the backend writes over SDO at start-up (quick stop option 0x605A, following
error window 0x6065, home offset 0x607C, producer heartbeat 0x1017) and the supervision
timeouts. Every value is read-only: the backend is built once, at start-up. The scaling is
checked against the DAC model by the backend (``hardware/cia402/scaling.py``), which refuses a
drive step that differs from it; :func:`check_canopen` checks what involves the shared section.
"""

from dataclasses import dataclass

from friction_drive_axis.core.config.schema import param, Section
from friction_drive_axis.core.config.shared import SharedConfig
from friction_drive_axis.errors import ConfigurationError

#: the manufacturer-specific range of a CANopen object dictionary (CiA 301)
MANUFACTURER_INDEX_MIN = 0x2000
MANUFACTURER_INDEX_MAX = 0x5FFF
#: the data types a target object may have (CANopen names)
TARGET_TYPES = ('int16', 'int32')


@dataclass(frozen=True)
class CanopenConfig(Section):
    """A CiA 402 drive in cyclic synchronous torque over CANopen (read-only: restart to change)."""

    eds_file: str = param('', "EDS or DCF file of the drive ('' = the shipped "
                          'config/cia402_cst.eds, the simulated drive)', read_only=True)
    node_id: int = param(5, 'CANopen node ID of the drive', low=1, high=127, read_only=True)
    interface: str = param('virtual', 'python-can interface (socketcan, pcan, kvaser, slcan, '
                           'virtual, ...)', read_only=True)
    channel: str = param('canopen0', "python-can channel (e.g. 'can0', 'PCAN_USBBUS1')",
                         read_only=True)
    bitrate: int = param(1000000, 'CAN bit rate', unit='bit/s', low=10000, high=1000000,
                         read_only=True)
    simulated_drive: bool = param(True, 'Start the simulated CiA 402 drive (canopen LocalNode '
                                  'with the plant behind it) in-process on the virtual bus',
                                  read_only=True)
    sync_source: str = param('driver', 'driver: the driver sends the SYNC after the RPDO each '
                             'servo period (lockstep and realtime); periodic: python-can '
                             'send_periodic at the servo rate (the kernel broadcast manager on '
                             'socketcan; realtime only)', choices=('driver', 'periodic'),
                             read_only=True)
    min_cycle_s: float = param(1e-3, "Shortest SYNC period the drive accepts (its manual's "
                               'minimum communication cycle); realtime rate_hz must not exceed '
                               'its inverse', unit='s', low=1e-5, high=1.0, read_only=True)
    target: str = param('torque', 'torque: target torque 0x6071 (INT16, per mille of the rated '
                        'torque 0x6076); manufacturer: the object target_index:target_subindex '
                        'in target_unit_a per code', choices=('torque', 'manufacturer'),
                        read_only=True)
    target_index: int = param(0x2000, 'Manufacturer target object index (0x2000..0x5FFF)',
                              low=MANUFACTURER_INDEX_MIN, high=MANUFACTURER_INDEX_MAX,
                              read_only=True)
    target_subindex: int = param(0, 'Manufacturer target object sub-index', low=0, high=255,
                                 read_only=True)
    target_type: str = param('int32', 'Data type of the manufacturer target object',
                             choices=TARGET_TYPES, read_only=True)
    target_unit_a: float = param(3.0 / 32768, 'Current of one code of the manufacturer target',
                                 unit='A', low=1e-9, high=10.0, read_only=True)
    rated_torque_mnm: int = param(300, "Motor rated torque 0x6076 (checked against the drive's "
                                  'value at start-up)', unit='mN m', low=1, high=10**9,
                                  read_only=True)
    roller_radius_m: float = param(0.01, 'Radius the motor torque acts through: force at the '
                                   'carriage = torque / roller_radius_m (0x6071 scaling)',
                                   unit='m', low=1e-4, high=1.0, read_only=True)
    map_torque_actual: bool = param(True, 'Map torque actual value 0x6077 into the TPDO '
                                    '(without it, use imc.model_input: command)',
                                    read_only=True)
    quick_stop_option: int = param(2, 'Quick stop option code 0x605A written at start-up '
                                   '(CiA 402: 0 disable drive, 1..4 stop then switch on '
                                   'disabled, 5..8 stop and stay in quick stop)', low=0, high=8,
                                   read_only=True)
    following_error_window: int = param(2**32 - 1, 'Following error window 0x6065 written at '
                                        'start-up (2^32-1 = off: CST has no position demand)',
                                        unit='increment', low=0, high=2**32 - 1,
                                        read_only=True)
    home_offset: int = param(0, 'Home offset 0x607C written at start-up (the drive adds it to '
                             'the position actual value)', unit='increment', low=-2**31,
                             high=2**31 - 1, read_only=True)
    heartbeat_ms: int = param(100, 'Producer heartbeat time 0x1017 written at start-up',
                              unit='ms', low=1, high=65535, read_only=True)
    heartbeat_timeout_s: float = param(0.5, 'Heartbeat consumer timeout: no heartbeat for this '
                                       'long faults the axis', unit='s', low=1e-3, high=60.0,
                                       read_only=True)
    sdo_timeout_s: float = param(0.3, 'Longest wait for an SDO response', unit='s', low=1e-3,
                                 high=10.0, read_only=True)
    feedback_timeout_s: float = param(0.05, 'Lockstep: longest wait for the TPDO answering '
                                      'the SYNC', unit='s', low=1e-4, high=1.0, read_only=True)
    open_timeout_s: float = param(1.0, 'Longest extra wait for a simulated drive that is late '
                                  '(its thread starved by a loaded machine), per read',
                                  unit='s', low=0.0, high=60.0, read_only=True)
    state_timeout_s: float = param(0.5, 'Longest wait for a CiA 402 state transition (enable, '
                                   'disable, fault reset)', unit='s', low=1e-3, high=60.0,
                                   read_only=True)
    stale_periods: int = param(3, 'Servo periods without the TPDO answer (lockstep: timed-out '
                               'reads; realtime: SYNCs) that fault the axis', low=1, high=10000,
                               read_only=True)

    def check(self) -> None:
        """Require an interface, a channel and a heartbeat timeout longer than its period."""
        for name in ('interface', 'channel'):
            if not getattr(self, name).strip():
                raise ConfigurationError(name, getattr(self, name), 'a non-empty name')
        period_s = self.heartbeat_ms * 1e-3
        if self.heartbeat_timeout_s <= period_s:
            raise ConfigurationError('heartbeat_timeout_s', self.heartbeat_timeout_s,
                                     f'> heartbeat_ms = {self.heartbeat_ms} ms (the consumer '
                                     'must allow for at least one period)')

    @property
    def cycle_limit_hz(self) -> float:
        """Return the highest servo rate the drive accepts, ``1 / min_cycle_s`` [Hz]."""
        return 1.0 / self.min_cycle_s


def check_canopen(shared: SharedConfig, canopen: CanopenConfig) -> None:
    """
    Cross-check the CANopen settings against the shared section.

    :param shared: servo rate and clock mode.
    :param canopen: the ``canopen.*`` section.
    :raises ConfigurationError: a realtime servo rate above the drive's shortest SYNC period, or
        a periodic SYNC under a lockstep clock (lockstep needs one SYNC per command).
    """
    if shared.clock_mode == 'lockstep' and canopen.sync_source != 'driver':
        raise ConfigurationError('canopen.sync_source', canopen.sync_source,
                                 "'driver' with clock_mode 'lockstep' (one SYNC per command)")
    if shared.clock_mode == 'realtime' and shared.rate_hz > canopen.cycle_limit_hz * (1 + 1e-9):
        raise ConfigurationError('rate_hz', shared.rate_hz,
                                 f'<= {canopen.cycle_limit_hz:g} Hz with the canopen backend in '
                                 f'realtime (canopen.min_cycle_s = {canopen.min_cycle_s:g} s, '
                                 "the drive's shortest SYNC period)")
