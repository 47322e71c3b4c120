# friction_drive_axis over CANopen: the driver's `canopen` backend with the simulated CiA 402 drive.
#
# The whole CANopen path runs on this machine: the canopen library configures the drive over SDO
# and NMT from config/cia402_cst.eds (mode 10, cyclic synchronous torque), and every servo period
# the driver sends RPDO1 (controlword, target) and the SYNC on python-can's `virtual` bus; the
# simulated drive (canopen's LocalNode, the core plant behind it, started in-process by the
# driver) answers each SYNC with TPDO1 (statusword, position actual value, torque actual value).
# In lockstep this reproduces the `sim` backend run of config/axis_sim.yaml bit for bit (same
# seed): the target is the drive's manufacturer object 0x2000 in 3 A / 32768 per code, which is
# one code of the 16-bit DAC model. Every key not set here has the value of config/axis_sim.yaml.
#
# For a real drive (README "CANopen drives"): canopen.interface / channel / bitrate for the
# adapter, canopen.simulated_drive: false, canopen.eds_file and node_id of the drive, the target
# and its scaling (canopen.target, rated_torque_mnm, roller_radius_m, or a manufacturer current
# object with target_index / target_subindex / target_type / target_unit_a), matching dac_bits /
# current_max_a, clock_mode: realtime at rate_hz <= 1 / canopen.min_cycle_s. All canopen.* are
# read-only (restart to change).

/**/axis_driver:
  ros__parameters:
    backend: canopen            # read-only
    canopen:
      eds_file: ''              # '' = the shipped config/cia402_cst.eds (the simulated drive)
      node_id: 5
      interface: virtual        # socketcan | pcan | kvaser | slcan | virtual | ...
      channel: canopen0         # e.g. can0, PCAN_USBBUS1
      bitrate: 1000000          # SYNC + RPDO1 + TPDO1 per period: ~61 % (worst case) at 2 kHz
      simulated_drive: true     # start the simulated drive in-process (virtual bus only)
      sync_source: driver       # driver (lockstep and realtime) | periodic (realtime only)
      min_cycle_s: 0.001        # the drive's shortest SYNC period: realtime rate_hz <= 1000 Hz
      target: manufacturer      # torque: 0x6071 per mille of 0x6076 | manufacturer: below
      target_index: 0x2000
      target_subindex: 0
      target_type: int32
      target_unit_a: 9.1552734375e-05   # 3 A / 32768: one code of the 16-bit DAC model
      rated_torque_mnm: 300     # 0x6076, checked against the drive at start-up
      roller_radius_m: 0.01     # force at the carriage = torque / roller_radius_m
      map_torque_actual: true   # 0x6077 in the TPDO (false: use imc.model_input: command)
      quick_stop_option: 2      # 0x605A: stop, then switch on disabled
      following_error_window: 4294967295   # 0x6065 off: CST has no position demand
      home_offset: 0            # 0x607C [increments]
      heartbeat_ms: 100         # 0x1017
      heartbeat_timeout_s: 0.5  # no heartbeat for this long faults the axis
      sdo_timeout_s: 0.3
      feedback_timeout_s: 0.05  # lockstep: longest wait for the TPDO answering the SYNC
      open_timeout_s: 1.0       # extra wait for a simulated drive starved by a loaded machine
      state_timeout_s: 0.5      # longest CiA 402 transition (a real drive: brake, power stage)
      stale_periods: 3          # periods without the TPDO answer that fault the axis
    sim:
      fault: ''                 # fault injected into the simulated drive, e.g. 'emcy 0x2310'
