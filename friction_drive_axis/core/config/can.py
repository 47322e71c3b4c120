"""
Configuration of the ``can`` backend (the driver's ``can.*`` parameters).

The wire format is data: frame and signal names, IDs and the checksum are parameters, so another
I/O module's DBC can be used by changing parameters only. Signals carry raw integers (encoder
counts, DAC codes); the physical scaling comes from the shared section (``encoder.*``,
``dac_bits``, ``current_max_a``, ``force_constant_n_per_a``), so the CAN path quantises exactly
like the simulated axis. Every value is read-only: the backend is built once, at start-up.
"""

from dataclasses import dataclass
from typing import Tuple

from friction_drive_axis.core.config.schema import param, Section, section, StrTuple
from friction_drive_axis.errors import ConfigurationError

#: largest extended (29-bit) CAN identifier
CAN_ID_MAX = 0x1FFFFFFF


@dataclass(frozen=True)
class CanCommandConfig(Section):
    """The DAC command frame (driver -> module), as named in the DBC."""

    frame: str = param('AXIS_DAC_CMD', 'DBC name of the DAC command frame', read_only=True)
    frame_id: int = param(-1, 'CAN ID of the command frame; -1 = the ID in the DBC; > 0x7FF '
                          'is sent as an extended (29-bit) frame', low=-1, high=CAN_ID_MAX,
                          read_only=True)
    dac_signal: str = param('DAC_CODE', 'Signed DAC code signal (raw integer, no scaling)',
                            read_only=True)
    enable_signal: str = param('ENABLE', 'Output-enable bit', read_only=True)
    counter_signal: str = param('CMD_COUNTER', 'Rolling counter, +1 per servo period',
                                read_only=True)
    checksum_signal: str = param('CMD_CHECKSUM', "8-bit checksum signal ('' = none)",
                                 read_only=True)
    dac_sign: int = param(1, 'Sign from force command to DAC code (-1 if the module drives '
                          'the motor the other way)', low=-1, high=1, read_only=True)

    def check(self) -> None:
        """Names must be given; the sign is +1 or -1."""
        _check_names(self, ('frame', 'dac_signal', 'enable_signal', 'counter_signal'))
        if self.dac_sign == 0:
            raise ConfigurationError('dac_sign', self.dac_sign, '1 or -1')


@dataclass(frozen=True)
class CanFeedbackConfig(Section):
    """The encoder feedback frame (module -> driver), as named in the DBC."""

    frame: str = param('AXIS_ENC_FB', 'DBC name of the encoder feedback frame', read_only=True)
    frame_id: int = param(-1, 'CAN ID of the feedback frame; -1 = the ID in the DBC',
                          low=-1, high=CAN_ID_MAX, read_only=True)
    counts_signal: str = param('ENC_COUNTS', 'Signed encoder counts signal (raw integer); '
                               'must cover the travel at the encoder resolution',
                               read_only=True)
    counter_signal: str = param('FB_COUNTER', 'Rolling sample counter, +1 per module period',
                                read_only=True)
    enabled_signal: str = param('FB_ENABLED', "Output-enabled status bit ('' = none)",
                                read_only=True)
    fault_signals: StrTuple = param(StrTuple(('FB_FAULT', 'FB_ENCODER_ERROR', 'FB_CMD_TIMEOUT',
                                              'FB_CMD_ERROR')),
                                    'Status bits that fault the axis when set (the module '
                                    'zeroed its output or rejected a command: a fault too)',
                                    read_only=True)
    warning_signals: StrTuple = param(StrTuple(()), 'Status bits that are counted (not a '
                                      'fault)', read_only=True)
    timestamp_signal: str = param('FB_TIMESTAMP', "Unsigned wrapping device timestamp ('' = "
                                  'none)', read_only=True)
    timestamp_lsb_s: float = param(1e-6, 'One count of the device timestamp', unit='s',
                                   low=1e-9, high=1.0, read_only=True)
    checksum_signal: str = param('', "8-bit checksum signal ('' = none)", read_only=True)
    counts_sign: int = param(1, 'Sign from encoder counts to position (-1 if the scale counts '
                             'the other way)', low=-1, high=1, read_only=True)

    def check(self) -> None:
        """Names must be given; the sign is +1 or -1."""
        _check_names(self, ('frame', 'counts_signal', 'counter_signal'))
        if self.counts_sign == 0:
            raise ConfigurationError('counts_sign', self.counts_sign, '1 or -1')


@dataclass(frozen=True)
class CanConfig(Section):
    """CAN transport and wire format of the ``can`` backend (read-only: changed by a restart)."""

    interface: str = param('virtual', 'python-can interface (socketcan, pcan, kvaser, slcan, '
                           'virtual, ...)', read_only=True)
    channel: str = param('axis0', "python-can channel (e.g. 'can0', 'PCAN_USBBUS1', '0', "
                         "'/dev/ttyACM0@115200')", read_only=True)
    bitrate: int = param(1000000, 'CAN bit rate', unit='bit/s', low=10000, high=1000000,
                         read_only=True)
    dbc_file: str = param('', "DBC file describing the frames ('' = the shipped "
                          'config/axis_io.dbc)', read_only=True)
    mode: str = param('lockstep', 'lockstep: each command is answered by the sample at the end '
                      'of its period; free_running: the module samples on its own clock, the '
                      'latest sample is used', choices=('lockstep', 'free_running'),
                      read_only=True)
    simulated_device: bool = param(True, 'Start the simulated I/O module (the plant behind the '
                                   'DBC) in-process on the virtual bus', read_only=True)
    checksum: bool = param(True, 'Write and verify the checksum of frames that have a '
                           'checksum signal (CRC-8 SAE J1850 over ID and payload)',
                           read_only=True)
    remote_request: bool = param(True, 'Lockstep: ask for the current sample with a remote '
                                 'frame at open and after a timeout (false for modules that '
                                 'cannot answer remote frames)', read_only=True)
    feedback_timeout_s: float = param(0.05, "Lockstep: longest wait for the cycle's feedback "
                                      'frame', unit='s', low=1e-4, high=1.0, read_only=True)
    open_timeout_s: float = param(1.0, 'Longest wait for the first sample after opening',
                                  unit='s', low=1e-3, high=60.0, read_only=True)
    stale_periods: int = param(5, 'Servo periods without a fresh sample (free-running: wall '
                               'time; lockstep: cycles that timed out; or a counter gap) '
                               'that fault the axis', low=1, high=10000, read_only=True)
    send_timeout_s: float = param(0.001, 'Longest wait for room in the transmit queue',
                                  unit='s', low=0.0, high=1.0, read_only=True)
    command: CanCommandConfig = section(CanCommandConfig)
    feedback: CanFeedbackConfig = section(CanFeedbackConfig)

    def check(self) -> None:
        """Require an interface, a channel and distinct frame IDs."""
        _check_names(self, ('interface', 'channel'))
        if self.command.frame_id >= 0 and self.command.frame_id == self.feedback.frame_id:
            raise ConfigurationError('feedback.frame_id', self.feedback.frame_id,
                                     f'!= command.frame_id = {self.command.frame_id}')


def check_can(clock_mode: str, can: CanConfig) -> None:
    """
    Cross-check the CAN settings against the driver's clock mode.

    :param clock_mode: the shared ``clock_mode`` (``lockstep`` or ``realtime``).
    :param can: the ``can.*`` section.
    :raises ConfigurationError: a lockstep clock over a free-running module (its samples are
        not tied to the driver's ticks, so sim time would not be the module's time).
    """
    if clock_mode == 'lockstep' and can.mode != 'lockstep':
        raise ConfigurationError('can.mode', can.mode,
                                 "'lockstep' with clock_mode 'lockstep'")


def _check_names(sec: Section, names: Tuple[str, ...]) -> None:
    for name in names:
        if not getattr(sec, name).strip():
            raise ConfigurationError(name, getattr(sec, name), 'a non-empty name')
