kind: stack
# How the flight stack runs: executive, bus, links, estimator, control, mission, logging, tasks.
# Each key: value  # unit, range (as its schema, flightstack/config/*.py, enforces): why.
# How the values were chosen (what was tried, the figures): docs/tuning.md, by section.

vehicle:
  namespace: othex            # bus keys are <namespace>/<topic>, e.g. othex/imu

executive:
  base_hz: 1000               # Hz, [100, 10000]: the base tick; every task rate divides it
  report_period_s: 1.0        # s, [0.1, 60]: per-task timing statistics on health/task/*
  spin_us: 400                # us, [0, 5000]: wall clock: sleep until this long before, then spin
  gc_min_slack_us: 300        # us, [0, 1e6]: garbage collected after a tick only with this left
  switch_interval_us: 200     # us, [50, 5000]: GIL switch interval (a worker yields the loop)
  cpu: -1                     # [-1, 1023]: the loop thread's CPU (-1: not pinned; systemd: 1)
  sched_policy: fifo          # other|fifo|rr for the loop thread, where the host allows it
  sched_priority: 50          # [1, 99]: fifo, rr; what was denied is reported at start-up
  lock_memory: true           # mlockall where the host allows (no page faults in flight)
  jobs: process               # process|thread: trajectory jobs off the loop's GIL (docs/executive.md)
  jobs_nice: 10               # [0, 19]: the jobs' process computes between the loop's ticks

bus:
  # Zenoh in peer mode, multicast and gossip scouting off: only these endpoints are used.
  listen: [tcp/127.0.0.1:7447]   # where tools (flightstack status, a ground PC) connect
  connect: []
  # Topics tasks read that another process publishes (the actuator commands are the daemon's).
  external_inputs: []
  handoff_dir: ""             # trajectory hand-off files (traj/*); "": a temporary directory

links:                        # the wire formats: docs/links.md
  silent_after_s: 0.5         # s, [0.05, 10]: a link with no data this long is flagged on health
  tk3:                        # motor controllers + IMU board
    device: /dev/ttyUSB0
    baud: 500000              # baud, [9600, 4e6]
    imu_rate_hz: 1000         # Hz, [0, 2000]: in SITL the IMU stream is the clock
    motor_rate_hz: 100        # Hz, [0, 2000]: I + M frames at 1 kHz would not fit 500 kbaud
    battery_rate_hz: 10       # Hz, [0, 100]
    identify_timeout_s: 2.0   # s, [0.1, 30]
    start_timeout_s: 5.0      # s, [0.1, 30]: each motor must report spinning within this
    ramp_up_s: 3.0            # s, [0, 30]: input ramps 0 -> 1 once all spin
    ramp_down_s: 1.0          # s, [0, 30]
    command_timeout_s: 0.5    # s, [0.01, 5]: an older propeller command: ramp down, stop
    imu_timeout_s: 0.5        # s, [0.01, 5]: no IMU this long: IMU absent
    min_rate_ratio: 0.8       # [0, 1]: a stream below this share of its rate ...
    rate_fail_s: 1.0          # s, [0, 10]: ... this long fails a motor start (up: reported)
    # tk3 has no checksum: values that pass the framer are judged (drivers/tk3/judge.py)
    gyro_step_rad_s: 2.0      # rad/s, [0.1, 100]: per IMU period; 2000 rad/s^2 is no airframe
    acc_step_m_s2: 15.0       # m/s^2, [1, 100]: per IMU period; above the touchdown's 14.8
    gyro_floor_rad_s: 0.05    # rad/s, [0.001, 100]: gate between floor and step, at
    acc_floor_m_s2: 1.5       # m/s^2, [0.01, 100]: gate_factor x the mean accepted jump
    gate_factor: 8.0          # [2, 100]: a noise sample never reaches it
    gate_window: 200          # samples, [1, 1e5]: 0.2 s at 1 kHz
    speed_step_hz: 30.0       # rev/s, [1, 200]: per M period; SITL's largest is 15.8 per 10 ms
    status_confirm: 3         # frames, [1, 100]: one flipped status bit never stops a motor
    believe_after: 3          # samples, [1, 1000]: a jump that stays (and agrees) is real
    lockstep_timeout_s: 10.0  # s, [0.1, 120]: SITL: no IMU this long ends the run
    # SITL: the simulator steps while the stack computes (firmware_sim's default; false with
    # its --actuation-delay-ticks 0)
    lockstep_pipelined: true
  arm:                        # Dynamixel MX-64 (id 1) + MX-28 (id 2), Protocol 2.0
    device: /dev/ttyUSB1
    baud: 1000000             # baud, [9600, 4.5e6]
    latency_timer_ms: 1.0     # ms, [0.5, 20]: FTDI latency timer; raise to ~4 in SITL/HIL
    velocity_limit_rad_s: 5.5 # rad/s, [0, 10]: below the MX-28's no-load speed
    health_period_s: 0.5      # s, [0.01, 10]
    # a servo whose reading stays while its shaped commands turned it by more is frozen: arm
    # state not ok (33 encoder ticks; 3.4 / 1.9 cm at the tip, about the holder's stroke)
    frozen_motion_rad: 0.05   # rad, (0.005, 1]
    cycle_hz: 100             # Hz, (1, 1000]: bus cycles (sync write + read) per second
  mocap:                      # OptiTrack NatNet, unicast
    host: 127.0.0.1
    port: 1511                # [1024, 65535]
    clock_hz: 1000000         # Hz, [1, 1e10]: written out (PyYAML reads 1.0e6 as a string)
    bodies:
      othex: {streaming_id: 1}
      ee: {streaming_id: 2}
    allow_lan: false          # true on the robot, host then the robot's LAN address
    stuck_frames: 5           # frames, [2, 1000]: a pose repeated bit for bit is frozen: untracked
    max_latency_s: 0.1        # s, [0.001, 1]: MoCap latency is 5-25 ms; older poses: untracked
    # The end-effector's body is judged each frame (estimation/mocap_consistency.py) and
    # published untracked once half of its last `window` frames are implausible: moved more than
    # speed_max_m_s x dt + step_noise_m, turned more than rate_max_rad_s x dt + step_noise_rad,
    # or its tip farther than offset_max_m from the nominal kinematics of the measured joints.
    ee_check:
      speed_max_m_s: 3.0      # m/s, [0.1, 20]: twice the fastest tip the references fly
      step_noise_m: 0.05      # m, [0.001, 1]: 3.5 std of a step with 1 cm noise per axis
      rate_max_rad_s: 5.0     # rad/s, [0.1, 50]: 3x the vehicle's 0.5 rad/s + both joints'
      step_noise_rad: 0.3     # rad, [0.001, 3.2]: 3.5 std of a step with 2 deg per axis
      offset_max_m: 0.2       # m, [0.01, 1]: the arm's deflection (0.11 m) + model error (8 cm)
      window: 10              # frames, [1, 1000]: 0.1 s at 100 Hz, 0.33 s at 30 Hz
    server: ""                # robot: "<MoCap PC ip>:1510" (Motive's command port)
  ec:                         # eddy-current instrument
    device: /dev/ttyUSB2
    baud: 921600              # baud, [9600, 4e6]
    rate_hz: 200              # Hz, [1, 10000]: the instrument's sample rate
    frozen_samples: 20        # samples, [0, 1e5]: 0.1 s of one value is a frozen instrument

# Laws: ARCHITECTURE.md "Controller" (paper eqs. 2-4); each K is the diagonal of the paper's
# positive definite matrix: position on the axes of W (x the arm's reach towards the pipe,
# y the pipe axis, z up), attitude on the axes of R. Where the gains come from: docs/tuning.md.
control:
  position:
    kp_n_per_m: [16.0, 20.0, 16.0]   # N/m, [0, 200]: K_P^P; x, z: the arm's 26.7 / 1.67
    kd_n_s_per_m: [12.0, 13.4, 12.0] # N s/m, [0, 200]: K_P^D, zeta 1 on the vehicle velocity
    ki_n_per_m_s: [8.0, 10.0, 8.0]   # N/(m s), [0, 200]: K_P / (2 s): nulls a model error
    derivative_feedback: vehicle     # vehicle: the paper's displaced PD; end_effector: comparison
    epsilon_i_m: 0.02                # m, (0, 0.1]: no integration along z_I below the 2 cm stroke
    epsilon_i_below_m: 0.02          # m, [0, 0.1]: nor this far below zero (3 sigma of MoCap noise)
    contact_force_n: 0.0             # N, [0, 20]: off: the observer regulates the push
    contact_force_ramp_s: 1.0        # s, (0, 10]: over the 1 s of the planned push
    # Disturbance observer on the vehicle's momentum (not in the paper; control/position.py):
    # in flight the external force is cancelled; in contact the change since contact.
    contact_observer_rad_s: 9.0      # rad/s, [0, 10]: bandwidth (0: off), below the arm's modes
    contact_observer_fraction: 1.0   # [0, 1]: normal share: the holder at the planned depth
    contact_observer_limit_n: 6.0    # N, [0, 20]: mean wind ~2.6 N + 3 sigma of gusts
    contact_kp_extra_n_per_m: 80.0   # N/m, [0, 200]: in contact, along the normal
    contact_observer_tangent_fraction: 1.0  # [0, 1]: in contact, along the surface
    contact_friction_coeff: 0.3      # [0, 1]: the mission's tip-on-steel friction
    # In contact: a stiffness on the vehicle's excursion from its planned path, less the offset
    # it settles at over contact_vehicle_hold_s (not in the paper; collocated, no elastic joint).
    contact_vehicle_kp_n_per_m: 40.0 # N/m, [0, 200]
    contact_vehicle_hold_s: 2.0      # s, [0.1, 30]
    error_limit_m: [0.5, 0.5, 0.5]   # m, (0, 5]: at most ~8-10 N of P action per axis
    velocity_error_limit_m_s: [1.0, 1.0, 1.0]  # m/s, (0, 10]
    integral_limit_n: [6.0, 6.0, 8.0]  # N, [0, 50]: a 6 m/s wind, the spring; z: 35 % weight
  attitude:
    kp_nm_per_rad: [30.0, 30.0, 8.0]   # N m/rad, [0, 100]: w_n 12 rad/s roll/pitch, ~7 yaw
    kd_nm_s_per_rad: [3.9, 3.9, 1.9]   # N m s/rad, [0, 100]: zeta 0.8 arm down; yaw 1.0-0.7
    ki_nm_per_rad_s: [30.0, 30.0, 8.0] # N m/(rad s), [0, 100]: K_R^P / s (the paper's Fig. 4)
    rate_error_limit_rad_s: [3.0, 3.0, 3.0]  # rad/s, (0, 20]
    integral_limit_nm: [2.0, 2.0, 0.5] # N m, [0, 20]: 3.5 N of spring at 0.6 m is 2.1 N m
  arm:
    kp_per_s: [4.0, 4.0]              # 1/s, [0, 50]: K_M^P: 0.25 s, below the elastic modes
    error_limit_rad: [0.5, 0.5]       # rad, (0, 3.2]: at most 2 rad/s of feedback per motor
    # Joint 2 corrected by the integral of the measured probe tilt in contact
    # (control/probe_tilt.py, docs/perpendicularity.md); inert on the nominal model.
    tilt_ki_per_s: 0.3                # 1/s, [0, 2]: below the servo, attitude and arm modes
    tilt_rate_max_rad_s: 0.005        # rad/s, (0, 0.2]: the vehicle follows, the tip stays
    tilt_limit_rad: 0.15              # rad, [0, 0.35]: 3x the sag of a 20 % stiffness error
    tilt_still_rad_s: 0.01            # rad/s, (0, 1]: integrate only while the plan's joints rest
  anti_windup:
    conditional_integration: true     # integrals only unwind while allocation saturates
  feedforward:
    rigid_body: true                  # nominal couplings (not in the paper); false: eqs. (3)-(4)
  safety:
    stale_s: 0.5                      # s, (0, 5]: LAAS controllers: older than 0.5 s is stale
    emergency_descent_m_s2: 0.1       # m/s^2, [0, 2]: LAAS nhfc emergency descent
    # Position lost, attitude kept (MoCap lost, UKF on the IMU): attitude closed-loop, the
    # reference flown as a velocity profile, never climbing; beyond the std: emergency descent.
    inertial_sink_m_s: 0.05           # m/s, [0, 1]: sink at least this fast
    inertial_velocity_std_max_m_s: 0.3  # m/s, (0, 5]
    inertial_attitude_std_max_rad: 0.03 # rad, (0, 1]: as estimation.health (LAAS: 5 deg, 3 sigma)
    mocap_only_attitude_bandwidth: 0.6  # [0.1, 1]: IMU lost: w_n 12 -> 7 rad/s (docs/flight.md)
    motor_accel_max_hz_s: 400.0       # rev/s^2, (0, 10000]: the board cuts at 30 A (~600 rev/s^2)
  reference:
    sample_hz: 100.0                  # Hz, [10, 1000]: generated trajectories (interpolated)
    v_max_m_s: [0.5, 0.5, 0.3]        # m/s, (0, 5]: x, y, z in W
    a_max_m_s2: [0.5, 0.5, 0.4]       # m/s^2, (0, 10]
    j_max_m_s3: [1.0, 1.0, 1.0]       # m/s^3, (0, 100]
    omega_max_rad_s: 0.5              # rad/s, (0, 5]
    alpha_max_rad_s2: 1.0             # rad/s^2, (0, 20]
    jerk_ang_max_rad_s3: 3.0          # rad/s^3, (0, 200]
    dq_max_rad_s: [0.5, 0.5]          # rad/s, (0, 5]: joints, far below the servos' ~6 rad/s
    ddq_max_rad_s2: [1.0, 1.0]        # rad/s^2, (0, 20]
    dddq_max_rad_s3: [4.0, 4.0]       # rad/s^3, (0, 200]
    landing_speed_m_s: 0.15           # m/s, (0, 1]
    touchdown_depth_m: 0.05           # m, [0, 0.5]: the landing reference ends below the ground

# Flight sequence: motor start, take-off, hover, landing, motor stop (docs/flight.md). The
# take-off and landing fly control.reference's limits; the motor start waits for the tk3 ramp.
flight:
  auto_takeoff: false         # never on the robot; SITL, tests: take off, hover, land, stop
  ready_time_s: 1.0           # s, (0, 60]: healthy state and fresh ee/arm before a start
  hover_height_m: 1.0         # m, (0, 10]: climb above the pose on the ground
  hover_time_s: 10.0          # s, [0, 86400]: automatic sequence only: hover, then land
  motor_start_timeout_s: 15.0 # s, (0, 120]: 6 x <= 0.25 s spin-up + the 3 s ramp, with margin
  motor_stop_timeout_s: 5.0   # s, (0, 60]: the link ramps down in 1 s, then stops
  landed_speed_m_s: 0.02      # m/s, (0, 1]: landed: descent played and |v_z| below this ...
  landed_time_s: 0.5          # s, (0, 10]: ... this long
  landed_timeout_s: 3.0       # s, (0, 60]: descent played, not still: the motors stop anyway
  stale_s: 0.5                # s, (0, 5]: as control.safety.stale_s
  start_tolerance_m: 0.05     # m, (0, 1]: a mission trajectory starts this near the hover pose
  start_tolerance_rad: 0.05   # rad, (0, 1]: ... and ~3 deg of its attitude and arm joints
  propeller_loss_current_ratio: 0.3  # [0.01, 0.9]: a propeller gone: ~idle current (0.3 A of 6)
  propeller_loss_s: 0.2              # s, (0, 10]: 20 telemetry frames at 100 Hz
  propeller_loss_speed_min_hz: 30.0  # rev/s, (0, 1000]: hover ~50 rev/s; idle is 15
  stop_timeout_s: 60.0        # s, (0, 600]: SIGTERM in the air, not landed: motors stop

# Estimator (UKF, 1 kHz) and end-effector estimate (docs/flight.md "Estimator"). Angles in rad;
# noise densities are continuous-time: per-sample std x sqrt(sample period).
estimation:
  kernel: compiled            # compiled (numba, the daemon's) or numpy (the reference)
  imu:
    gyro_noise_rad_s_sqrt_hz: 1.2e-4     # rad/s/sqrt(Hz), (0, 0.1]: board 9.5e-5 + vibration
    acc_noise_m_s2_sqrt_hz: 2.0e-3       # m/s^2/sqrt(Hz), (0, 1]: board 1.26e-3 + vibration
    gyro_bias_walk_rad_s_sqrt_s: 5.0e-4  # rad/s/sqrt(s), (0, 0.1]: plant 2e-4, tracked faster
    acc_bias_walk_m_s2_sqrt_s: 5.0e-3    # m/s^2/sqrt(s), (0, 1]: plant 2e-3
    gyro_bias_max_rad_s: 0.1  # rad/s, (0, 1]: a larger estimate is a fault (BIAS_LIMIT)
    acc_bias_max_m_s2: 1.0    # m/s^2, (0, 5]
    dt_min_s: 0.0002          # s, (0, 0.1]: prediction steps of 0.2 to 5 ms; longer intervals
    dt_max_s: 0.005           # s, (0, 0.1]: are bridged in 5 ms sub-steps
    gap_s: 0.02               # s, (0, 1]: 20 missing samples: IMU_GAP until the next pose
    stale_s: 0.05             # s, (0, 10]: no sample for 50 ms: IMU_STALE; restart from MoCap
    covariance_every_n: 1     # [1, 20]: every sample (the exact filter); compiled, as cheap as 5
    predicts_per_tick_max: 2  # [1, 100]: a burst of samples is averaged into 2 predictions
  mocap:
    position_std_m: 0.0005    # m, (0, 1]: OptiTrack-class (the plant: 0.3 mm per axis)
    attitude_std_rad: 0.003   # rad, (0, 1]: the plant: 2 mrad per axis
    offset_R_m: [0.0, 0.0, 0.0]  # m, [-1, 1]: MoCap body othex is defined at R
    gate_chi2: 40.0           # (0, 1000]: 6-D; chi2(6) > 22.5 once in 1000, a 1 cm jump ~400
    max_consecutive_rejects: 20  # [1, 1000]: 0.2 s of gated poses: re-initialise from MoCap ...
    reinit_consistency_m: 0.05   # m, (0, 1]: ... if they fit a constant-velocity line this well
    stale_s: 0.5              # s, (0, 10]: [LAAS] a state older than 0.5 s is stale
    history_s: 0.25           # s, (0, 2]: [LAAS pom] poses up to 250 ms late are fused
    future_tolerance_s: 0.002 # s, [0, 0.1]: capture stamps up to 2 ms after the newest IMU
    noise_adapt_window: 50    # [0, 1000]: MoCap noise re-estimated every 10 poses from 50
    noise_scale_max: 10000.0  # [1, 1e6]: on the variances: up to 100x the std (5 cm, 17 deg)
    late_fusion: linear       # linear (cheap, default) or replay (reference)
  sigma_points:               # filterpy MerweScaledSigmaPoints on the 15-D error state
    alpha: 0.5                # (0, 1]
    beta: 2.0                 # [0, 10]
    kappa: 0.0                # [-10, 10]
  init:                       # at (re-)initialisation from a pose
    position_std_m: 0.02      # m, (0, 10]: MoCap position + the motion during its latency
    velocity_std_m_s: 0.5     # m/s, (0, 10]: velocity starts at zero
    attitude_std_rad: 0.02    # rad, (0, 1]
    gyro_bias_std_rad_s: 0.01 # rad/s, (0, 1]: the plant: 0.005 initial bias std
    acc_bias_std_m_s2: 0.2    # m/s^2, (0, 5]: the plant: 0.05
    min_updates: 20           # [1, 10000]: 0.2 s at 100 Hz before the state can be healthy
  health:                     # [LAAS] emergency above 5 cm, 0.2 m/s, 5 deg (3 sigma)
    position_std_max_m: 0.0167     # m, (0, 10]
    velocity_std_max_m_s: 0.0667   # m/s, (0, 10]
    attitude_std_max_rad: 0.0291   # rad, (0, 1]
    report_period_s: 0.1      # s, (0, 10]: ComponentHealth "ukf" on `health`
  end_effector:
    position_std_m: 0.0005    # m, (0, 1]: MoCap body ee (frame E at the tip, spring at preload)
    attitude_std_rad: 0.003   # rad, (0, 1]
    deflection_walk_m_sqrt_s: 0.02   # m/sqrt(s), (0, 10]: ~2 cm in 1 s (contact onset)
    rotation_walk_rad_sqrt_s: 0.05   # rad/sqrt(s), (0, 10]
    deflection_max_m: 0.1     # m, (0, 1]: a larger offset from the rigid kinematics: a glitch
    gate_chi2: 30.0           # (0, 1000]: 3-D Mahalanobis^2 of the offset innovation
    deflection_rate_tau_s: 0.02  # s, (0, 1]: low-pass of the offset's rate (~3 Hz) in v_W_E
    stale_s: 0.5              # s, (0, 10]
    arm_stale_s: 0.1          # s, (0, 10]: arm/state at 100-200 Hz
    arm_extrapolation_max_s: 0.02  # s, [0, 1]: joints extrapolated with their rates, at most
  mocap_only:                 # flown when the IMU is judged faulty (estimation/imu_fault.py)
    acc_noise_m_s2_sqrt_hz: 0.2                    # m/s^2/sqrt(Hz), (0, 100]: thrust spread
    acc_disturbance_walk_m_s3_sqrt_hz: 2.0         # m/s^3/sqrt(Hz), (0, 1000]: contact, gusts
    ang_acc_noise_rad_s2_sqrt_hz: 2.0              # rad/s^2/sqrt(Hz), (0, 1000]
    ang_acc_disturbance_walk_rad_s3_sqrt_hz: 20.0  # rad/s^3/sqrt(Hz), (0, 10000]: the arm
    gate_chi2: 200.0          # (0, 1e6]: per pose, 6 dof: a glitch, not a fault of the model
    window: 20                # [2, 1000]: 0.2 s of poses at 100 Hz (0.67 s at 30 Hz)
    nis_mean_max: 30.0        # (0, 1e6]: 6 expected; MoCap 10x noisier than configured: ~600
    restart_gap_s: 0.5        # s, (0, 10]
    horizon_s: 0.1            # s, (0, 1]: extrapolated at most this past the last pose
    stale_s: 0.2              # s, (0, 10]: no pose this long: nothing to fly on
    stuck_samples: 20         # [2, 1e5]: identical in a row by chance: ~1e-8 per pair
    late_s: 0.05              # s, (0, 1]: an older newest sample at a tick is late
    handback_s: 0.3           # s, [0, 10]: UKF healthy this long before it flies again
    confirm_s: 0.05           # s, [0, 10]: five 100 Hz poses the UKF gates and this accepts ...
    disagree_poses: 5         # [1, 1000]: ... and 5 gated in a row (156 ms at 32 Hz)

# Eddy-current inspection. 1 cal = 1/100 of the probe's air-to-contact lift-off span, measured
# by the calibration (inspection/calibration.py); the thresholds are the paper's.
inspection:
  calibration_file: config/ec_calibration_sim.yaml  # from the cwd (kind ec_calibration)
  raw_queue_depth: 64          # [4, 10000]: EC samples between two ec runs (0.32 s at 200 Hz)
  thresholds:
    liftoff_max_cal: 15.0      # cal, (0, 100]: [paper] contact when w_l < 15 (~1 mm air gap)
    weld_min_cal: 1.4          # cal, (0, 100]: [paper] on the weld in contact when w_w > 1.4
  calibration:                 # the procedure (inspection/calibration.py)
    contact_gap_max_m: -0.001  # m, [-0.02, 0]: contact samples: E 1 mm or more inside (spring in)
    air_gap_min_m: 0.025       # m, (0, 1]: air samples: 25 mm or more out (w_l within 2 %)
    air_span_cal: 100.0        # cal, (0, 10000]: the air-to-contact span (defines the unit)
    liftoff_range_factor: 2.0  # [1, 6]: linearity checked over (0, 2 x 15] cal, with margin
    max_noise_fraction: 0.25   # (0, 1]: noise std <= 0.35 cal: the weld threshold at 4 std
    max_nonlinearity_fraction: 0.25  # (0, 1]: lift-off off its line by <= 0.35 cal
    min_samples: 50            # [10, 1e6]: 0.25 s of contact and of air at 200 Hz
    min_range_samples: 20      # [10, 1e6]: approach samples in range (5 mm/s gives ~90)
    weld_detect_sigma: 6.0     # [3, 100]: reference-weld samples: 6 std off the lift-off line
    min_weld_samples: 20       # [5, 1e6]
    min_weld_angle_rad: 0.35   # rad, (0, 1.5708]: 20 deg: closer to lift-off is not separable
  # The pipe is the mission file's (mission.mission_file, key pipe): an inspection.pipe here
  # is an error naming both files.
  weld_map:
    max_pose_gap_s: 0.05       # s, (0, 1]: a weld sample needs ee estimates within 50 ms
    crossing_gap_s: 0.5        # s, (0, 10]: samples this far apart: different crossings
    min_run_samples: 5         # [1, 10000]: a shorter crossing (25 ms) is noise, not fitted
    min_crossings: 2           # [2, 10000]: a weld line needs two crossings at different angles
    position_std_m: 0.001      # m, (0, 0.1]: probe-tip estimate error in contact, per crossing

# The inspection mission: plan, preflight checks, contact supervision, failsafes
# (flightstack/mission/, docs/mission.md).
mission:
  mission_file: config/missions/pipe_weld.yaml  # from the cwd (kind: mission)
  plan_file: ""               # from `flightstack plan`; empty: planned at start-up (~1.5 s)
  auto_start: false           # never on the robot: the ground station starts it. SITL: true
  start_tolerance_m: 0.05     # m, (0, 1]
  preflight:
    window_s: 1.0             # s, (0, 10]: link rates measured over this
    min_rate_ratio: 0.8       # (0, 1]: every link at >= 80 % of its rate
    mocap_rate_hz: 30.0       # Hz, (0, 1000]: the slowest MoCap the stack is tuned for
    position_std_max_m: 0.005 # m, (0, 1]: estimator converged: 5 mm ...
    attitude_std_max_rad: 0.02  # rad, (0, 1]: ... and ~1 deg (1 sigma)
    hold_s: 1.0               # s, [0, 60]: all checks pass this long (as flight.ready_time_s)
    timeout_s: 30.0           # s, (0, 600]
  contact:
    timeout_s: 3.0            # s, (0, 60]: EC contact after the planned push (2 s dwell)
    lost_s: 1.0               # s, (0, 10]: no EC contact this long during the scan: lost
    reapproaches: 1           # [0, 5]: then an abort
    resume_back_s: 2.0        # s, [0, 30]: re-scan the 2 s (2 cm) before the loss
  failsafe:                   # order and modes: flightstack/safety/supervisor.py
    mocap_lost_s: 0.3         # s, (0, 5]: 30 frames of a 100 Hz MoCap
    estimator_unhealthy_s: 0.1  # s, (0, 5]
    tk3_lost_s: 0.05          # s, (0, 5]: 50 IMU frames
    arm_lost_s: 0.3           # s, (0, 5]: 30 arm cycles
    ec_lost_s: 0.3            # s, (0, 5]: 60 EC samples
    battery_low_v: 14.0       # V, [0, 60]: 4S pack: 3.5 V per cell under load
    battery_low_s: 2.0        # s, (0, 60]
    motor_telemetry_s: 1.5    # s, (0, 60]: a motor's M stream low this long: land
    # Executive fell behind: overrun_ratio_max of the base periods missed, or a tick
    # overrun_stall_max_s late, in every report for overrun_sustained_s (a task over its
    # budget in an on-time tick is counted in health, not a failsafe).
    overrun_ratio_max: 0.2    # (0, 1]
    overrun_stall_max_s: 0.02 # s, (0, 10]: ten control periods, half the motors' time constant
    overrun_sustained_s: 2.0  # s, (0, 600]: three 1 s reports in a row
    retreat_m: 0.10           # m, (0, 1]: the probe 10 cm off the surface first
    retreat_hold_s: 2.0       # s, [0, 60]
    backoff_m: 0.30           # m, [0, 3]: then 30 cm further, arm folded, and land
    near_surface_m: 0.15      # m, (0, 1]: a tip within 15 cm of the pipe retreats first
    landing_clearance_m: 0.15 # m, [0, 1]: propellers this far beside the pipe before landing
    # A log write failure in flight: land (an inspection nobody can review is not worth
    # flying) or continue (warn only).
    log_failure: land         # land | continue

# Flight log: ULog (flightlog/ulog.py), written by tasks.logger; reading it: docs/operations.md.
logging:
  directory: runs/logs        # created if missing; relative to the daemon's working directory
  file_prefix: flightstack_   # files are <prefix><UTC date-time>.ulg
  default_rate_hz: 100        # Hz, [0, 1e5]
  # Per topic or shell pattern (exact name, then the longest pattern, then default_rate_hz);
  # 0: not recorded; >= base rate: every message (topics with several publishers must).
  topics:                     # Hz, [0, 1e5]: at most this many per second, by publish time
    imu: 1000                 # every IMU sample: a log can be replayed
    motors/state: 1000        # every message (the tk3 M stream is 100 Hz)
    motors/cmd: 250
    motors/control: 1000
    state: 250                # 1 kHz estimates at 250 Hz: an inspection log ~60 MB, not ~150
    ee: 250
    ref: 100                  # the planner's knots are 100 Hz
    wrench: 100
    mocap/*: 1000             # every MoCap frame (30-100 Hz), with its capture time
    arm/*: 1000
    ec/*: 1000                # every EC sample and feature
    battery: 1000
    mission: 1000
    health: 1000              # several components publish here
    health/*: 1000            # the executive's timing counters and per-topic counters
    events: 1000              # also written as ULog logged strings
  flush_period_s: 0.5         # s, [0.05, 60]: a SIGKILL loses at most this (plus the queue)
  write_bytes: 1048576        # B, [4096, 2^26]: write sooner when this much waits
  queue_bytes: 16777216       # B, [65536, 2^30]: to the writer thread (~16 s at ~1 MB/s)
  fsync: true                 # at every flush (writer thread): a power cut loses one flush
  min_free_mb: 500            # MB, [0, 1e6]: preflight refuses less (an inspection is ~60 MB)
  fail_after_bytes: 0         # B, [0, 2^40]: test hook: writes fail (ENOSPC) past this; 0: off
  bus_queue_periods: 4        # [1, 1000]: bus queue depth, in logger periods at the base rate
  rescan_period_s: 1.0        # s, [0.1, 60]: new topics are looked for this often
  health_period_s: 1.0        # s, [0.1, 60]: the logger's report on `health`
  close_timeout_s: 5.0        # s, [0.1, 60]: at stop, time allowed to write what is queued

# MAVLink 2 ground link (gcs/server.py; frames ENU/FLU -> NED/FRD: gcs/frames.py), tasks.gcs at
# 50 Hz; operators: docs/operations.md.
gcs:
  system_id: 1                # [1, 255]: MAVLink system id of the vehicle
  component_id: 1             # [1, 255]: 1: autopilot
  link:
    bind_host: 127.0.0.1      # loopback only; on the robot, the address on the ground network
    bind_port: 14580          # [0, 65535]: local UDP port (0: any free port)
    remote_host: 127.0.0.1    # ground station that gets telemetry without asking
    remote_port: 14550        # [0, 65535]: mavproxy.py --master=udpin:127.0.0.1:14550; 0: none
    peer_timeout_s: 10.0      # s, [1, 3600]: a silent ground station is dropped after this
    max_peers: 4              # [1, 16]
    max_datagrams_per_step: 64  # [1, 10000]
    allow_unsigned_lan: false # true: a LAN bind_host with no signing key (anyone may command)
  telemetry:                  # 0 turns a stream off
    heartbeat_hz: 1           # Hz, [0, 10]
    sys_status_hz: 2          # Hz, [0, 50]
    attitude_hz: 25           # Hz, [0, 100]
    local_position_hz: 25     # Hz, [0, 100]
    battery_hz: 1             # Hz, [0, 10]
    propellers_hz: 5          # Hz, [0, 50]: ESC_TELEMETRY_1_TO_4 / 5_TO_8
    probe_hz: 25              # Hz, [0, 100]: DEBUG_VECT "ec": x w_l, y w_w, z contact + 2 weld
    probe_named_hz: 0         # Hz, [0, 100]: NAMED_VALUE_FLOAT ec_w_l, ec_w_w
    statustext_per_s: 10      # 1/s, [0, 50]: events beyond this rate are dropped (counted)
    param_values_per_step: 5  # [1, 1000]: a parameter list at 250 values/s at 50 Hz
  signing:
    key_file: ""              # e.g. /etc/othex/mavlink.key, mode 0600; empty: no signing
    link_id: 1                # [0, 255]
    new_stream_window_s: 60.0 # s, [1, 3600]: older timestamps on a new stream are replays
    allow_unsigned: []        # e.g. [RADIO_STATUS]; commands and parameters are always signed
  stale_s: 0.5                # s, [0.01, 10]: older inputs are reported unhealthy (SYS_STATUS)
  command_retry_s: 1.0        # s, [0, 10]: a resent command within this is acknowledged only
  # MAVLink parameter id (<= 16 characters) -> numeric config key; settable only when a running
  # task applies the key live (the controller subscribes to control.*), else read-only.
  parameters:
    CTL_POS_KP_X: control.position.kp_n_per_m[0]
    CTL_POS_KP_Y: control.position.kp_n_per_m[1]
    CTL_POS_KP_Z: control.position.kp_n_per_m[2]
    CTL_POS_KD_X: control.position.kd_n_s_per_m[0]
    CTL_POS_KD_Y: control.position.kd_n_s_per_m[1]
    CTL_POS_KD_Z: control.position.kd_n_s_per_m[2]
    CTL_POS_KI_X: control.position.ki_n_per_m_s[0]
    CTL_POS_KI_Y: control.position.ki_n_per_m_s[1]
    CTL_POS_KI_Z: control.position.ki_n_per_m_s[2]
    CTL_POS_EPS_I: control.position.epsilon_i_m
    CTL_POS_EPS_I_LO: control.position.epsilon_i_below_m
    CTL_ATT_KP_X: control.attitude.kp_nm_per_rad[0]
    CTL_ATT_KP_Y: control.attitude.kp_nm_per_rad[1]
    CTL_ATT_KP_Z: control.attitude.kp_nm_per_rad[2]
    CTL_ATT_KD_X: control.attitude.kd_nm_s_per_rad[0]
    CTL_ATT_KD_Y: control.attitude.kd_nm_s_per_rad[1]
    CTL_ATT_KD_Z: control.attitude.kd_nm_s_per_rad[2]
    CTL_ATT_KI_X: control.attitude.ki_nm_per_rad_s[0]
    CTL_ATT_KI_Y: control.attitude.ki_nm_per_rad_s[1]
    CTL_ATT_KI_Z: control.attitude.ki_nm_per_rad_s[2]
    CTL_ARM_KP_1: control.arm.kp_per_s[0]
    CTL_ARM_KP_2: control.arm.kp_per_s[1]
    CTL_STALE_S: control.safety.stale_s
    EC_LIFTOFF_MAX: inspection.thresholds.liftoff_max_cal   # contact: w_l below this
    EC_WELD_MIN: inspection.thresholds.weld_min_cal         # weld: w_w above this
    EST_MOCAP_GATE: estimation.mocap.gate_chi2
    FLT_HOVER_H_M: flight.hover_height_m
    LINK_SILENT_S: links.silent_after_s

# Per task: rate_hz (Hz, (0, 10000], divides executive.base_hz), budget_us (us, (0, 1e6]: a
# run above it is an overrun), order ([0, 1000]: lower runs first: sensors -> estimator ->
# control -> actuators), phase (ticks, [0, 10000], default 0: runs at ticks k % divider ==
# phase; the 500 Hz control on even ticks, slower tasks apart on odd ones).
tasks:
  fc_rx:      {rate_hz: 1000, budget_us: 200, order: 0}    # tk3: imu, motors/state, battery
  mocap_link: {rate_hz: 1000, budget_us: 150, order: 1}    # NatNet: mocap/othex, mocap/ee
  ec_link:    {rate_hz: 500, budget_us: 150, order: 2, phase: 1}  # EC instrument: ec/raw
  fc_ack:     {rate_hz: 1000, budget_us: 50, order: 3}     # SITL: last tick's w, after reads
  arm_link:   {rate_hz: 500, budget_us: 200, order: 4, phase: 1}  # at links.arm.cycle_hz
  ukf:        {rate_hz: 1000, budget_us: 500, order: 10}   # state, ee (every IMU sample)
  supervisor: {rate_hz: 50, budget_us: 500, order: 14, phase: 3}  # safety (safety/supervisor.py)
  mission:    {rate_hz: 50, budget_us: 1000, order: 15, phase: 3}  # mission, events, traj/fly
  flight:     {rate_hz: 50, budget_us: 500, order: 20, phase: 7}   # motors/control, traj/play
  reference_player: {rate_hz: 500, budget_us: 100, order: 30}  # ref (the one publisher)
  controller: {rate_hz: 500, budget_us: 200, order: 40}    # wrench, motors/cmd
  arm_control: {rate_hz: 100, budget_us: 100, order: 50, phase: 9}  # arm/cmd, after arm_link
  fc_tx:      {rate_hz: 1000, budget_us: 150, order: 100}  # tk3: w command, start/stop, last
  ec:         {rate_hz: 100, budget_us: 200, order: 5, phase: 5}   # ec/features from ec/raw
  logger:     {rate_hz: 250, budget_us: 1000, order: 200, phase: 1}  # ULog of every topic
  gcs:        {rate_hz: 50, budget_us: 2000, order: 210, phase: 11}  # MAVLink 2 ground link
  service:    {rate_hz: 10, budget_us: 200, order: 220, phase: 15}   # systemd READY/WATCHDOG
  safe_stop:  {rate_hz: 100, budget_us: 50, order: 230, phase: 3}   # SIGTERM/SIGINT: land, stop
