# friction_drive_axis over CAN: the driver's `can` backend with the simulated I/O module.
#
# The whole CAN path runs on this machine: frames described by config/axis_io.dbc, encoded and
# decoded with cantools, moved by python-can's `virtual` bus to the simulated module (the core
# plant behind the same DBC, started in-process by the driver). In lockstep this reproduces the
# `sim` backend run of config/axis_sim.yaml bit for bit (same seed). Every key not set here has
# the value of config/axis_sim.yaml (both restate the schema's defaults).
#
# For a real module: set can.interface / can.channel / can.bitrate for the adapter,
# can.simulated_device: false, and the frame and signal names (or can.dbc_file) and the
# scaling of the module (README "CAN backend"). All can.* are read-only (restart to change).

/**/axis_driver:
  ros__parameters:
    backend: can                # read-only
    can:
      interface: virtual        # socketcan | pcan | kvaser | slcan | virtual | ...
      channel: axis0            # e.g. can0, PCAN_USBBUS1, 0, /dev/ttyACM0@115200
      bitrate: 1000000          # one command + one feedback frame per period: ~50 % at 2 kHz
      dbc_file: ''              # '' = the shipped config/axis_io.dbc
      mode: lockstep            # lockstep | free_running (free_running needs clock_mode realtime)
      simulated_device: true    # start the simulated module in-process (virtual bus only)
      checksum: true            # CRC-8 SAE J1850 on frames with a checksum signal
      remote_request: true      # lockstep: ask for the current sample with a remote frame
      feedback_timeout_s: 0.05  # lockstep: longest wait for the period's feedback frame
      open_timeout_s: 1.0       # longest wait for the first sample after opening
      stale_periods: 5          # periods without a fresh sample that fault the axis
      send_timeout_s: 0.001     # longest wait for room in the transmit queue
      command:
        frame: AXIS_DAC_CMD
        frame_id: -1            # -1: the ID in the DBC (0x201); > 0x7FF: extended frame
        dac_signal: DAC_CODE
        enable_signal: ENABLE
        counter_signal: CMD_COUNTER
        checksum_signal: CMD_CHECKSUM
        dac_sign: 1
      feedback:
        frame: AXIS_ENC_FB
        frame_id: -1            # -1: the ID in the DBC (0x181)
        counts_signal: ENC_COUNTS
        counter_signal: FB_COUNTER
        enabled_signal: FB_ENABLED
        fault_signals: [FB_FAULT, FB_ENCODER_ERROR, FB_CMD_TIMEOUT, FB_CMD_ERROR]
        # warning_signals (counted, no fault): none by default
        timestamp_signal: FB_TIMESTAMP
        timestamp_lsb_s: 1.0e-6
        checksum_signal: ''
        counts_sign: 1
