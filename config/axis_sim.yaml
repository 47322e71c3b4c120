# friction_drive_axis: the simulated axis (plant_model.md) with the PID + IMC controller.
#
# One file drives `simulate`, `design_report`, `bringup` and the nodes (`--params-file`).
# SI units everywhere; the unit is in every name. Floats are written as floats: ROS 2
# parameters are typed and refuse 2000 where 2000.0 is declared.

/**:
  ros__parameters:
    rate_hz: 2000.0             # servo rate; the period must be shorter than tau_sys = 1.89 ms
    clock_mode: lockstep        # lockstep (exact, sim time on /clock) | realtime (wall clock)
    joint_name: axis
    dac_bits: 16                # 12 and 14 bit: PID + IMC limit-cycles at rest (design_report)
    current_max_a: 3.0
    force_constant_n_per_a: 10.0   # Km / r: the force command is turned into current with it
    mass_eq_kg: 10.2            # M + J / r^2: the IMC's model mass
    position_min_m: -0.1
    position_max_m: 0.1
    command_delay_samples: -1   # realtime: periods from a state to its command's action;
                                # -1: 1 in axis_container, 2 in separate processes
    encoder:
      preset: 16nm              # 16nm: sigma 2.67 nm, 1 nm counts | 1nm: sigma 0.167 nm, 0.1 nm

/**/axis_driver:
  ros__parameters:
    backend: sim                # sim | can (read-only)
    watchdog_timeout_s: 0.1
    lockstep_watchdog_timeout_s: 2.0   # lockstep: the larger of the two (a slow host is no danger)
    force_limit_n: 30.0
    start_enabled: false
    diagnostics_period_s: 1.0
    plant:
      carriage_mass_kg: 10.0
      rotor_inertia_kg_m2: 2.0e-5
      roller_radius_m: 0.01
      torque_constant_n_m_per_a: 0.1
      contact_stiffness_n_per_m: 110.0e+6
      contact_damping_n_s_per_m: 279.0
      viscous_damping_n_s_per_m: 5.0
      current_bandwidth_hz: 2000.0
      substep_max_s: 250.0e-6
      initial_position_m: 0.0
      seed: 1
      friction:
        model: dahl             # dahl | none (the frictionless nominal plant)
        rolling_resistance_n: 2.0
        initial_stiffness_n_per_m: 2.0e+6
        exponent: 1.0
      load:
        amplitude_n: 0.0        # periodic load ("machining"), off
        frequency_hz: 10.0
    can:                        # backend: can (see config/axis_can_sim.yaml for every key)
      interface: virtual        # socketcan | pcan | kvaser | slcan | virtual
      channel: axis0
      bitrate: 1000000
      mode: lockstep            # lockstep | free_running (needs clock_mode realtime)
      simulated_device: true    # the plant behind the DBC, in-process (virtual bus only)
    realtime:                   # clock_mode realtime only; in axis_container its own apply
      priority: 80              # SCHED_FIFO of the servo thread (others 79); 0: normal
      cpu: -1                   # pin the servo thread to this CPU; -1: any
      lock_memory: false        # mlockall: ~0.4 GB resident per process
      gc: freeze                # collect, freeze, collect outside the cycle | default
      gc_period_s: 1.0

/**/axis_controller:
  ros__parameters:
    stale_timeout_s: 0.05
    setpoint_horizon_s: 60.0    # set-points stamped farther ahead are refused
    following_error_max_m: 20.0e-6   # beyond it: fault, output zero (0 = off)
    pid:                        # 2 kHz design: 45 Hz crossover, 53.6 deg (45.4 with 1 sample delay)
      kp_n_per_m: 236.0e+3
      ki_n_per_m_s: 4.45e+6
      kd_n_s_per_m: 2720.0
      derivative_filter_s: 0.68e-3
      setpoint_weight: 0.7
      anti_windup: back_calculation
      tracking_time_s: 24.7e-3
      velocity_feedforward_n_s_per_m: 0.0
      acceleration_feedforward_kg: 0.0
    dac_noise_shaping: true     # the DAC's quantisation error carried to the next command
    friction:                   # the controller's Dahl model (configured or identified sigma0, F_r)
      feedforward: true         # its force along the nominal (frictionless) trajectory
      stiffness_n_per_m: 2.0e+6
      rolling_resistance_n: 2.0
      exponent: 1.0
      integral_gain_n_per_m_s: 2.5e+8   # stiffness integrator on the pre-rolling spring
      scale_velocity_m_s: 1.0e-5
    imc:
      enabled: false            # the default is 'pid+friction' (README); true: the paper's IMC
      cutoff_hz: 300.0          # well above the servo bandwidth; see README "IMC cut-off"
      order: 2
      warmup_s: 0.05
      limit_n: 10.0
      transport_delay_samples: -1   # -1: 0 in lockstep, command_delay_samples in realtime
    profile:
      max_velocity_m_s: 0.0     # 0: the reference steps straight to the target
      max_acceleration_m_s2: 0.0
    realtime:                   # as the driver's
      priority: 80              # SCHED_FIFO of the servo thread (others 79); 0: normal
      cpu: -1                   # pin the servo thread to this CPU; -1: any
      lock_memory: false        # mlockall: ~0.4 GB resident per process
      gc: freeze                # collect, freeze, collect outside the cycle | default
      gc_period_s: 1.0

/**/step_sequencer:
  ros__parameters:
    pattern: staircase          # staircase | reverse | updown | custom
    step_size_m: 25.0e-9
    steps: 6
    dwell_s: 1.0
    custom_steps_m: [25.0e-9, -25.0e-9]
    target_m: 0.0
    lead_s: 0.05
    settle_timeout_s: 2.0
    metrics:
      baseline_s: 0.02
      before_window_s: 0.2      # the first step's move is measured from this window's mean
      transient_smoothing_s: 0.005
      settle_window_m: 0.0      # band floor; 0: 3 sigma_enc / sqrt(samples averaged)
      true_settle_window_m: 2.0e-9
      in_position_window_m: 0.0 # 0: the band's noise floor (2.4 nm with the 16 nm encoder)
      in_position_dwell_s: 0.05 # 10 ms: PID + IMC's overshoot swing passes for in position
      steady_state_fraction: 0.2
      significance_alpha: 0.01  # one-sided Welch test of the move on batch means
      significance_batches: 5
      significance_batch_min_s: 0.03
      accuracy_fraction: 0.1
      accuracy_standard_errors: 3.0

/**/mcap_recorder:
  ros__parameters:
    output_dir: runs
    bag_name: "{stamp}"             # runs/<stamp>/ (local start time YYYYmmdd_HHMMSS)
    file_name: "{bag}_{index}.mcap"
    compression: zstd               # none | zstd | lz4
    chunk_size_bytes: 786432
    flush_interval_s: 0.25          # bounds what a SIGKILL loses (~0.35 s of data)
    max_bag_size_bytes: 0           # 0: no split
    max_bag_duration_s: 0.0
    queue_depth: 10000              # 5 s at 2 kHz

# axis_container: driver, controller and sequencer in one process (bringup --compose)
/**/axis_container:
  ros__parameters:
    sequencer: true
    realtime:                   # the process's scheduling: the driver's and controller's
                                # realtime.* are not applied in the container
      priority: 80              # SCHED_FIFO of the servo thread (others 79); 0: normal
      cpu: -1                   # pin the servo thread to this CPU; -1: any
      lock_memory: false        # mlockall: ~0.4 GB resident per process
      gc: freeze                # collect, freeze, collect outside the cycle | default
      gc_period_s: 1.0

# Not a node: the paper's design procedure (eqs. 1-9) read by `design_report`; ROS ignores it.
/**/design_report:
  ros__parameters:
    young_modulus_pa: 210.0e+9
    poisson_ratio: 0.3
    friction_coefficient: 0.15
    effective_radius_m: 0.01
    preload_n: 370.0
    contacts: 2
    geometry_factor: 2.0
    hertz_pressure_max_pa: 4.0e+9
    disturbance_force_n: 1.0
    required_resolution_m: 25.0e-9
    rotary_encoder_bits: 12
    twist_angle_deg: 0.0
    error_budget_m: 1.0e-9
    servo_factor: 1.0
