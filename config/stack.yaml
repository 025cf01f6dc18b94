kind: stack
# How the flight stack runs: the executive, the bus, and each task's rate, budget and order.
# Units are in the key names or stated; every value is checked at load (flightstack config check).

vehicle:
  namespace: othex            # bus keys are <namespace>/<topic>, e.g. othex/imu

executive:
  base_hz: 1000               # Hz, the base tick; every task rate divides it
  report_period_s: 1.0        # s, period of the per-task timing statistics on health/task/*
  spin_us: 400                # us, the wall clock sleeps until this long before a tick, then spins
  gc_min_slack_us: 300        # us, [0, 1e6]: garbage is collected after a tick only with this left
  switch_interval_us: 200     # us, [50, 5000]: GIL switch interval (a worker yields the loop)
  cpu: -1                     # wall clock: the loop thread's CPU (-1: not pinned; systemd: 1)
  sched_policy: fifo          # other|fifo|rr for the loop thread, where the host allows it
  sched_priority: 50          # [1, 99] (fifo, rr); reported at start-up, as is what was denied
  lock_memory: true           # mlockall where the host allows (no page faults in flight)

bus:
  # Zenoh in peer mode, multicast and gossip scouting off: only these endpoints are used.
  listen: [tcp/127.0.0.1:7447]   # where tools (flightstack status, a ground PC) connect
  connect: []
  # Topics tasks read that another process publishes. The actuator commands are the daemon's
  # own now (controller: motors/cmd, flight: motors/control, arm_control: arm/cmd).
  external_inputs: []
  handoff_dir: ""             # trajectory hand-off files (traj/*); "": a temporary directory

links:
  silent_after_s: 0.5         # s, a link with no data for this long is flagged on health
  tk3:                        # motor controllers + IMU board (docs/links.md)
    device: /dev/ttyUSB0
    baud: 500000
    imu_rate_hz: 1000         # Hz; in SITL the IMU stream is the clock
    motor_rate_hz: 100        # Hz; I + M frames at 1 kHz would not fit 500 kbaud (docs/links.md)
    battery_rate_hz: 10
    identify_timeout_s: 2.0
    start_timeout_s: 5.0      # each motor must report spinning within this
    ramp_up_s: 3.0            # input ramps 0 -> 1 once all spin
    ramp_down_s: 1.0
    command_timeout_s: 0.5    # older propeller command: ramp down, stop
    imu_timeout_s: 0.5        # no IMU for this long: IMU absent
    min_rate_ratio: 0.8       # a stream below 80 % of its rate...
    rate_fail_s: 1.0          # s, [0, 10]: ...this long fails a motor start (up: reported)
    # tk3 has no checksum: values that pass the framer are judged (drivers/tk3/judge.py)
    gyro_step_rad_s: 2.0      # rad/s per IMU period, [0.1, 100]: 2000 rad/s^2 is no airframe
    acc_step_m_s2: 15.0       # m/s^2 per IMU period, [1, 100]: above the touchdown's 14.8
    gyro_floor_rad_s: 0.05    # rad/s, [0.001, 100]: IMU gate between the floor and the step,
    acc_floor_m_s2: 1.5       # m/s^2, [0.01, 100]: at gate_factor x the mean accepted jump
    gate_factor: 8.0          # [2, 100]: a noise sample never reaches it
    gate_window: 200          # samples, [1, 1e5]: 0.2 s at 1 kHz
    speed_step_hz: 30.0       # rev/s per M period, [1, 200]: SITL's largest 15.8 per 10 ms
    status_confirm: 3         # frames, [1, 100]: one flipped status bit never stops a motor
    believe_after: 3          # samples, [1, 1000]: a jump that stays (and agrees) is real
    lockstep_timeout_s: 10.0  # SITL: no IMU for this long ends the run
    lockstep_pipelined: true  # SITL: the simulator steps while the stack computes (its
                              # default; false with firmware_sim --actuation-delay-ticks 0)
  arm:                        # Dynamixel MX-64 (id 1) + MX-28 (id 2), Protocol 2.0
    device: /dev/ttyUSB1
    baud: 1000000
    latency_timer_ms: 1.0     # FTDI latency timer set to 1 ms; raise to ~4 in SITL/HIL
    velocity_limit_rad_s: 5.5 # rad/s, below the MX-28's no-load speed
    health_period_s: 0.5
    # rad, (0.005, 1]: a servo whose reading has not changed while its commands, as the servo
    # shapes them (0.229 rev/min units, the robot's profile acceleration), turned it by more
    # than this is frozen (a status packet has no sequence number): the arm state is not ok, as
    # for a servo that does not answer. 0.05 rad is 33 encoder ticks (one is 1.5 mrad), so a
    # servo that tracks its profile that loosely still reads a change; at the tip it is 3.4 cm
    # (joint 1's motor, 0.67 m reach) or 1.9 cm (joint 2's, 0.38 m), about the holder
    # spring's 2 cm stroke
    frozen_motion_rad: 0.05
    cycle_hz: 100             # Hz, (0, 1000]: bus cycles (sync write + read) per second
  mocap:                      # OptiTrack NatNet, unicast
    host: 127.0.0.1
    port: 1511
    clock_hz: 1000000         # Hz (PyYAML reads 1.0e6 as a string: write it out)
    bodies:
      othex: {streaming_id: 1}
      ee: {streaming_id: 2}
    allow_lan: false          # true on the robot, host then the robot's LAN address
    stuck_frames: 5           # frames, [2, 1000]: a pose repeated bit for bit this long is
                              # frozen (real poses carry noise): published untracked
    max_latency_s: 0.1        # s, [0.001, 1]: MoCap latency is 5-25 ms; a pose older than this
                              # on arrival is published untracked (late fusion fails beyond)
    # The end-effector's body, judged each frame (flightstack/estimation/mocap_consistency.py):
    # published untracked (so: stale in the estimator, the rigid kinematics in the controller,
    # "end-effector mocap lost") once half of its last `window` frames are implausible, until
    # none is. A pose is implausible when
    ee_check:
      # ... it moved from the previous frame by more than speed_max_m_s x dt + step_noise_m:
      # m/s, [0.1, 20]: twice the fastest tip the references fly (vehicle 0.7 m/s, turning
      # 0.5 rad/s at the ~0.5 m lever, joints 0.5 rad/s over 0.67 and 0.38 m: 1.5 m/s)
      speed_max_m_s: 3.0
      # m, [0.001, 1]: 3.5 std of a step's norm with 1 cm of noise per pose and axis (the
      # degraded-MoCap scenario, where the inspection still flies); a 30 cm noise fails it
      step_noise_m: 0.05
      # ... or turned by more than rate_max_rad_s x dt + step_noise_rad: rad/s, [0.1, 50]:
      # over three times the vehicle's 0.5 rad/s plus both joints' 0.5 rad/s
      rate_max_rad_s: 5.0
      step_noise_rad: 0.3     # rad, [0.001, 3.2]: 3.5 std of a step with 2 deg per pose and axis
      # ... or its tip, in the vehicle body's frame, is farther than this from the nominal
      # kinematics of the measured joints (judged with the vehicle's body tracked and
      # plausible, and the arm state ok): m, [0.01, 1]. The legitimate offset is the arm's
      # elastic deflection (seed-facts Table II: ~0.11 m at the tip at 4.5 N, the most the
      # arm is loaded) and the nominal model's error (6-8 cm in the nominal SITL flight:
      # the estimator's deflection)
      offset_max_m: 0.2
      window: 10              # frames, [1, 1000]: 0.1 s at 100 Hz, 0.33 s at 30 Hz
    server: ""                # robot: "<MoCap PC ip>:1510" (Motive's command port)
  ec:                         # eddy-current instrument
    device: /dev/ttyUSB2
    baud: 921600
    rate_hz: 200               # Hz, the instrument's sample rate

# Schema: flightstack/config/control.py (every key has a unit and a range, checked at load).
# Laws: ARCHITECTURE.md "Controller" (paper eqs. 2-4). Every K is the diagonal of the paper's
# positive definite matrix: position on the axes of W, attitude on the axes of R.
#
# Where the numbers come from. Public LAAS nhfc configurations (seed-facts.md) use absolute
# gains (nhfc computes f = -Kp e_x - Kv e_v + m (g + a), tau = -Kq e_R - Kw e_w, no mass or
# inertia scaling): Kp 5 N/m, Kv 6 N s/m on a 2.72 kg hexarotor (w_n = 1.36 rad/s, zeta 0.81);
# Kq 4 N m/rad, Kw 1 N m s/rad. The OTHex with its arm is 2.25 kg and, arm down, has
# roll/pitch inertia ~0.20 kg m^2 and yaw ~0.12 (0.07 / 0.17 / 0.22 arm forward), from the
# nominal model (flightstack/model/dynamics.py inertia_blocks).
control:
  position:
    # Gains on the axes of W; the inspection faces the pipe along +x_W (level, yaw 0), so x is
    # the arm's reach (the surface normal on the side of the pipe, the way around it on top),
    # y the pipe axis (the passes), z up (the way around the pipe on its side).
    # K_P^P in the arm's plane (x, z): 16 N/m (w_n = sqrt(16 / 2.25) = 2.7 rad/s), capped by
    # the paper's elastic-joint condition K_P < k: the probe tip relative to the vehicle is
    # softest in the arm's plane, 26.7 N/m over the joint range (nominal joint stiffness +
    # holder spring, flightstack/model/elastic.py), and 16 is K / 1.67. It is this high
    # because a push F on the 0.2 m pipe is a negative stiffness F / r around it (5.5 N/m at
    # 1.1 N): the gusts of wind_6mps drove the tip 10-15 deg around the pipe at 8 N/m. x was
    # 8; on top of the pipe x is the way around it, and there a 1.5 N push slid the tip
    # around at 8 N/m (the top scan of tests/planning/test_scans.py with a 7 mm depth).
    # Along y the 2-DoF arm is rigid (its joints turn about y): 20 N/m there, against the
    # pipe-axis gusts. As matrices K_P < K / 1.6 over the joint range
    # (tests/control/test_elastic.py), with the planner's control-aware check on the elastic
    # nominal model as the proof of the rest.
    kp_n_per_m: [16.0, 20.0, 16.0]
    # K_P^D: zeta = 1 (K_D = 2 sqrt(K_P m), LAAS: 0.81); the derivative is on the vehicle
    # velocity, so it may be well damped without feeling the arm's modes.
    kd_n_s_per_m: [12.0, 13.4, 12.0]
    # K_P^I = K_P / 2 per s: the integral removes a steady model error in ~2 s.
    ki_n_per_m_s: [8.0, 10.0, 8.0]
    derivative_feedback: vehicle   # vehicle = the paper's displaced PD; end_effector = comparison
    # eps_I = 2 cm: the holder spring's stroke. A normal error below it is the planned push the
    # spring absorbs (the reference is 4 mm inside the surface): no integration along z_I.
    epsilon_i_m: 0.02
    # ... and below zero (not in the paper; flightstack/control/integral.py): the observer
    # regulates the holder at the planned depth, so the loop settles at e_n = 0, on the edge
    # of the paper's one-sided zone. In mocap_noisy the estimate's 6 mm of noise along the
    # normal crossed the edge all the time, only the excursions below zero integrated, and
    # the rectified noise wound the push back from 1.2 N to 0.3 N over the scan. 2 cm (3 sigma
    # of that noise): the normal integral acts only on a real depth error.
    epsilon_i_below_m: 0.02
    # A constant push in contact, on top of the PID (not in the paper:
    # flightstack/control/position.py). Not needed with the disturbance observer below, which
    # regulates the holder at the planned depth (1.1 N at 4 mm); without it, the P term on the
    # depth alone pushes below the holder's 0.5 N preload, and 1.5 N of push made the
    # planner's check predict stick-slip at the pass corners. Off (0).
    contact_force_n: 0.0
    contact_force_ramp_s: 1.0               # ramped in over the 1 s of the planned push
    # Disturbance observer (not in the paper; flightstack/control/position.py): the external
    # force on the vehicle from its momentum and the force the allocation achieved. Why
    # (wind_6mps, issue 10): with the PID alone the 6 m/s gusts (~0.9 N std along the wind,
    # ~0.4 N across) move the tip by cm in free flight (K_P ~10 N/m) and, in contact, pass
    # straight into the contact force (the tip rests on the pipe, e_E does not see them): every
    # seed aborted on contact lost. Now:
    # - in flight (reference >= 0.5 m above the ground; the ground's reaction is an external
    #   force too) the whole estimate is cancelled, bounded by contact_observer_limit_n;
    # - in contact, what was cancelled when the contact began stays cancelled (the estimate
    #   low-passed over 1 s: one sample of it carries ~0.2 N of noise in mocap_noisy);
    # - in contact, the normal share a = 1: the holder is regulated at the planned depth
    #   (mission contact.preload_depth_m, 4 mm: 0.5 N preload + 150 N/m x 4 mm = 1.1 N, below
    #   K_P r; the 1 cm of before would push 2 N and slide the tip around the pipe), with
    #   contact_kp_extra_n_per_m more stiffness along the normal; the change along the
    #   surface less the expected friction (the gusts there: the whole of it since the vehicle
    #   stiffness below holds the vehicle; without it the whole failed the planner's check and
    #   half was cancelled); a Coulomb feed-forward along the planned sliding and its moment.
    # 9 rad/s is below the arm's modes (16-19 rad/s). With 6 and 40 N/m the gusts at the end
    # of a pass still let the push fall to the holder's 0.5 N preload for a moment in one seed
    # (wind_6mps 20190522; the truth's spring_force_n): held by less friction, the tip slid
    # 3 cm around the pipe, 11.3 deg off the normal; 9 rad/s and 80 N/m: 10.1 deg, with nominal
    # and mocap_noisy unchanged (5.3 / 7.6 deg, seed 20190521).
    contact_observer_rad_s: 9.0             # rad/s, its bandwidth (0: off, the paper's law)
    contact_observer_fraction: 1.0          # the normal share in contact
    contact_observer_limit_n: 6.0           # N, mean wind ~2.6 N + 3 sigma of gusts
    contact_kp_extra_n_per_m: 80.0          # N/m, in contact along the normal
    contact_observer_tangent_fraction: 1.0  # in contact, along the surface (wind_6mps worst
                                            # seed 11.8 deg at 0.5, 10.6 at 0.8, 9.4 at 1)
    contact_friction_coeff: 0.3             # the mission's tip-on-steel friction
    # In contact, a stiffness on the vehicle's own excursion from its planned path (the
    # integral of the velocity error since the contact began), less the offset it settles at
    # (that integral low-passed over contact_vehicle_hold_s): not in the paper. Why
    # (wind_6mps): with the tip held by friction e_E does not see the vehicle move, and what
    # the observer leaves of a gust (its lag at 9 rad/s) moved the vehicle 1.5 cm towards the
    # pipe and 2.5 cm up in a lull; the arm bent, the push rose, then fell as the gust came
    # back, and the tip slipped 4 cm around the pipe, 10-15 deg off the normal. The feedback
    # is on the vehicle (collocated, no elastic joint in the loop).
    contact_vehicle_kp_n_per_m: 40.0
    contact_vehicle_hold_s: 2.0
    error_limit_m: [0.5, 0.5, 0.5]          # at most 4 N of P action per axis
    velocity_error_limit_m_s: [1.0, 1.0, 1.0]
    # |K_I sigma| bounds: lateral 6 N covers a 6 m/s wind (~3 N) or the 3.5 N spring end stop;
    # vertical 8 N covers a 35 % thrust-coefficient or mass error of the 22 N weight.
    integral_limit_n: [6.0, 6.0, 8.0]
  attitude:
    # Roll/pitch: K_R^P 30, K_R^D 3.9 give w_n = 12 rad/s, zeta 0.8 arm down (J 0.20), 21 rad/s
    # arm forward (J 0.07). 7 (5.9 rad/s, a third of the arm's modes) was the first choice;
    # in wind_6mps the gusts' pitch torque then turned the vehicle by ~5 deg, and with it the
    # probe 5 cm around the pipe (30 deg off the normal). The planner's check on the elastic
    # model passes with 30 and 50; the controller comparison flies 68.
    # Yaw: 1 deg moves the tip 1.2 cm at 0.7 m reach, and the gusts across the arm turn it:
    # K_R^P 8, K_R^D 1.9 on J 0.12-0.22 give w_n 8.2-6.0 rad/s, zeta 1.0-0.7 (2 let the tip
    # swing +-40 mm along the pipe in wind_6mps).
    kp_nm_per_rad: [30.0, 30.0, 8.0]
    kd_nm_s_per_rad: [3.9, 3.9, 1.9]
    # K_R^I = K_R^P x 1/s: removes a contact-induced attitude error (the paper's Fig. 4)
    # within a few seconds.
    ki_nm_per_rad_s: [30.0, 30.0, 8.0]
    rate_error_limit_rad_s: [3.0, 3.0, 3.0]
    # 3.5 N of spring push at up to 0.6 m lever is 2.1 N m; yaw sees far less.
    integral_limit_nm: [2.0, 2.0, 0.5]
  arm:
    # K_M^P = 4 1/s on the servo side: a 0.25 s time constant, slower than the arm's elastic
    # modes so joint tracking does not excite them; the feed-forward v_M^n does the tracking.
    kp_per_s: [4.0, 4.0]
    error_limit_rad: [0.5, 0.5]             # at most 2 rad/s of feedback per motor
    # In contact, joint 2's reference is corrected by the integral of the measured probe tilt
    # about the joint axis, against the pipe's normal at the measured tip
    # (flightstack/control/probe_tilt.py, docs/perpendicularity.md): the plan pre-compensates
    # the elastic sag with the robot file's stiffness, and an arm 20 % softer than it tilted
    # the probe ~4.4 deg off the normal all scan long. 0.3 1/s: an integrator crossing over at
    # 0.3 rad/s with the tip held (up to 1.7 rad/s with a free tip on the 0.15 m pipe), below
    # the servo loop (K_M^P 4 1/s), the attitude loop and the arm's ~3 Hz modes; on the nominal
    # model the tilt is zero and the loop inert.
    tilt_ki_per_s: 0.3
    # 0.005 rad/s (0.29 deg/s). In contact the tip is held by friction and the vehicle must
    # move instead, at 0.38 m (elbow to tip) x the rate; the contact vehicle stiffness (40 N/m
    # over its 2 s hold) and K_P^D resist that with ~(40 x 2 + 12) x 0.38 = 35 N s/rad x the
    # rate, which must stay well under the friction that holds the tip (0.3 x 1.1 N): at
    # 0.02 rad/s (0.7 N) the tip slipped 5 deg around the pipe as the correction started
    # (arm_soft_20). Out of contact the correction returns to zero at this rate.
    tilt_rate_max_rad_s: 0.005
    # 0.15 rad (8.6 deg): 3x the sag error of a 20 % stiffness error (~2.6 deg at the joints,
    # ~4.5 deg at the probe); a larger measured tilt is not the sag's.
    tilt_limit_rad: 0.15
    # 0.01 rad/s (0.57 deg/s): the passes hold the joints still (|dq^n| 0 to 0.5 deg/s at their
    # ends), the transitions between them turn them at 1-18 deg/s; during those the measured
    # tilt is the arm's dynamic response (opposite to the sag error on the nominal mission,
    # 4-6 deg for a second), which would wind the static correction off.
    tilt_still_rad_s: 0.01
  anti_windup:
    conditional_integration: true           # integrals only unwind while allocation saturates
  feedforward:
    # Not in the paper (it neglects couplings for a very slow motion): the arm moves the CoM up
    # to ~10 cm from O_R, and accelerating at 0.5 m/s^2 then costs ~1 deg of attitude error
    # (~5 mm at the tip) without it. Pure feed-forward of the nominal: the feedback, and the
    # elastic-joint stability argument, are unchanged. false = exactly eqs. (3)-(4).
    rigid_body: true
  safety:
    stale_s: 0.5                            # LAAS controllers: older than 0.5 s is stale
    emergency_descent_m_s2: 0.1             # LAAS nhfc emergency descent (seed-facts.md)
    # Position lost, attitude kept (MoCap lost: the UKF predicts on the IMU alone): the
    # attitude stays closed-loop and the reference is flown as a velocity profile (the
    # mission's retreat and landing), never climbing, sinking at >= 5 cm/s so that it comes
    # down wherever the drifting estimate thinks it is; with the velocity 1-sigma above
    # 0.3 m/s, LAAS's emergency descent at a closed-loop attitude.
    inertial_sink_m_s: 0.05
    inertial_velocity_std_max_m_s: 0.3
    inertial_attitude_std_max_rad: 0.03     # as estimation.health (LAAS: 5 deg at 3 sigma)
    mocap_only_attitude_bandwidth: 0.6      # IMU lost (docs/flight.md, "Without the IMU"):
                                            # w_n 12 -> 7 rad/s roll/pitch, away from the 7 Hz
                                            # the loop oscillated at on the MoCap's rate
    # rev/s^2, (0, 10000]: the motors' current grows with their acceleration; the tk3 board
    # cuts a motor above 30 A, which at 75 rev/s and 14 V a 13" propeller (~1.5e-4 kg m^2,
    # 75 % ESC efficiency) reaches at ~600 rev/s^2. 400 leaves a third for a faster motor and
    # the current's noise. A command that jumps (a safe output, a loop that stalled) is spread
    # over the propeller time constant; in nominal flight it never binds (docs/flight.md)
    motor_accel_max_hz_s: 400.0
  reference:
    sample_hz: 100.0                        # generated trajectories; the player interpolates
    v_max_m_s: [0.5, 0.5, 0.3]              # x, y, z in W
    a_max_m_s2: [0.5, 0.5, 0.4]
    j_max_m_s3: [1.0, 1.0, 1.0]
    omega_max_rad_s: 0.5
    alpha_max_rad_s2: 1.0
    jerk_ang_max_rad_s3: 3.0
    dq_max_rad_s: [0.5, 0.5]                # joints, far below the servos' ~6 rad/s
    ddq_max_rad_s2: [1.0, 1.0]
    dddq_max_rad_s3: [4.0, 4.0]
    landing_speed_m_s: 0.15
    touchdown_depth_m: 0.05

# Flight sequence: motor start, take-off, hover, landing, motor stop (docs/flight.md).
# Schema: flightstack/config/flight.py. The take-off and landing use control.reference's limits
# (climb at <= 0.3 m/s, descend at landing_speed_m_s, touchdown_depth_m below the ground); the
# motor start waits for the tk3 link's ramp (links.tk3.ramp_up_s) once all six motors spin.
flight:
  auto_takeoff: false         # never on the robot: the sequence waits for a command. SITL and
                              # the closed-loop tests set true: take off once ready, hover
                              # hover_time_s, land, stop
  ready_time_s: 1.0           # s of healthy state and fresh ee/arm before a start (UKF settled)
  hover_height_m: 1.0         # m, climb above the pose on the ground
  hover_time_s: 10.0          # s, automatic sequence only: hover, then land
  motor_start_timeout_s: 15.0 # 6 motors x <= 0.25 s spin-up (plant ESCs) + 3 s ramp, with margin
  motor_stop_timeout_s: 5.0   # the link ramps down in 1 s (links.tk3.ramp_down_s), then stops
  landed_speed_m_s: 0.02      # landed: descent played and |v_z| below this for landed_time_s
  landed_time_s: 0.5
  landed_timeout_s: 3.0       # descent played, not still for 3 s: the motors stop anyway (the
                              # reference is 5 cm below the ground: the legs are pressed down).
                              # Without MoCap the velocity estimate drifts (docs/mission.md)
  stale_s: 0.5                # as control.safety.stale_s
  start_tolerance_m: 0.05     # a mission trajectory must start within 5 cm of the hover pose,
  start_tolerance_rad: 0.05   # ... and within ~3 deg of its attitude and arm joints
  propeller_loss_current_ratio: 0.3   # a propeller gone: the motor draws ~idle (0.3 A of ~6 A in
                                      # hover); the six differ by their speed's cube, not more
  propeller_loss_s: 0.2               # 20 telemetry frames at 100 Hz
  propeller_loss_speed_min_hz: 30.0   # hover is ~50 rev/s; at 15 rev/s idle is a third of it
  stop_timeout_s: 60.0        # s, (0, 600]; SIGTERM/SIGINT in the air: not on the ground this
                              # long after the signal, the motors stop (the last resort; a
                              # mission abort's retreat and landing take ~15 s)

# Estimator (UKF, 1 kHz) and end-effector estimate.
# Schema: flightstack/config/estimation.py (unit and range of every key).
# Angles in rad. Noise densities are continuous-time: per-sample std * sqrt(sample period).
estimation:
  kernel: compiled                      # compiled (numba, the daemon's) or numpy (the reference):
                                        # the same filter to rounding (tests/estimation/test_compiled.py)
  imu:
    gyro_noise_rad_s_sqrt_hz: 1.2e-4    # plant board: 0.003 rad/s per 1 kHz sample = 9.5e-5,
                                        # plus margin for propeller vibration
    acc_noise_m_s2_sqrt_hz: 2.0e-3      # plant board: 0.04 m/s^2 per sample = 1.26e-3, plus
                                        # vibration (0.3 m/s^2 at full speed, spread over 6 rotors)
    gyro_bias_walk_rad_s_sqrt_s: 5.0e-4  # plant: 2e-4; a little faster so the filter tracks it
    acc_bias_walk_m_s2_sqrt_s: 5.0e-3    # plant: 2e-3
    gyro_bias_max_rad_s: 0.1            # a larger estimate means a fault (BIAS_LIMIT)
    acc_bias_max_m_s2: 1.0
    dt_min_s: 0.0002                    # prediction steps of 0.2 to 5 ms (1 kHz nominal); longer
    dt_max_s: 0.005                     # intervals are bridged in 5 ms sub-steps
    gap_s: 0.02                         # 20 missing samples: IMU_GAP until the next pose
    stale_s: 0.05                       # no sample for 50 ms: IMU_STALE; restart from MoCap
    covariance_every_n: 1               # the covariance at every sample (the exact filter): with
                                        # the compiled kernels it costs what 5 does, without the
                                        # heavy 5th tick (docs/flight.md "Estimator kernels")

  mocap:
    position_std_m: 0.0005              # OptiTrack-class: 0.3 mm per axis in the plant
    attitude_std_rad: 0.003             # plant: 2 mrad per axis
    offset_R_m: [0.0, 0.0, 0.0]         # MoCap body othex is defined at R (the nominal CoM)
    gate_chi2: 40.0                     # 6-D Mahalanobis^2: chi2(6) exceeds 22.5 once in 1000
                                        # frames; 40 leaves room for model mismatch, while a 1 cm
                                        # jump is ~400
    max_consecutive_rejects: 20         # 0.2 s of gated poses at 100 Hz: re-initialise from MoCap
    reinit_consistency_m: 0.05          # ... if those 20 poses move as one body would (within
                                        # 5 cm RMS of a constant-velocity line; the 1 cm noise of
                                        # mocap_noisy is well inside). A MoCap that reports noise
                                        # as tracked (30 cm per frame) is not trusted: no pose is
                                        # fused, MOCAP_STALE after stale_s, the failsafe
    stale_s: 0.5                        # [LAAS] a state older than 0.5 s is stale
    history_s: 0.25                     # [LAAS pom] 0.25 s of history: poses up to 250 ms late
    future_tolerance_s: 0.002           # capture stamps up to 2 ms after the newest IMU sample
    noise_adapt_window: 50              # the MoCap noise is re-estimated every 10 poses from the
                                        # innovations of the last 50
    noise_scale_max: 10000.0            # up to 100x the configured std (5 cm, 17 deg)
    late_fusion: linear                 # linear (cheap, default) or replay (reference)

  sigma_points:                         # filterpy MerweScaledSigmaPoints on the 15-D error state
    alpha: 0.5
    beta: 2.0
    kappa: 0.0

  init:                                 # at (re-)initialisation from a pose
    position_std_m: 0.02                # MoCap position plus the motion during its latency
    velocity_std_m_s: 0.5               # velocity starts at zero
    attitude_std_rad: 0.02
    gyro_bias_std_rad_s: 0.01           # plant: 0.005 rad/s initial bias std
    acc_bias_std_m_s2: 0.2              # plant: 0.05 m/s^2
    min_updates: 20                     # 0.2 s at 100 Hz before the state can be healthy

  health:                               # [LAAS] emergency above 5 cm, 0.2 m/s, 5 deg (3 sigma)
    position_std_max_m: 0.0167
    velocity_std_max_m_s: 0.0667
    attitude_std_max_rad: 0.0291
    report_period_s: 0.1                # ComponentHealth "ukf" on `health` at 10 Hz

  end_effector:
    position_std_m: 0.0005              # MoCap body ee (frame E at the probe tip, spring at preload)
    attitude_std_rad: 0.003
    deflection_walk_m_sqrt_s: 0.02      # the tip offset may change by ~2 cm in 1 s (contact onset)
    rotation_walk_rad_sqrt_s: 0.05
    deflection_max_m: 0.1               # a larger offset from the rigid kinematics is a glitch
    gate_chi2: 30.0                     # 3-D Mahalanobis^2 of the offset innovation
    deflection_rate_tau_s: 0.02         # the offset's rate (the arm's elastic motion, ~3 Hz) in
                                        # v_W_E: differences of fused offsets, low-passed (the
                                        # end-effector-PD comparison needs the true tip velocity)
    stale_s: 0.5
    arm_stale_s: 0.1                    # arm/state at 100-200 Hz
    arm_extrapolation_max_s: 0.02       # joint positions extrapolated with their rates, at most

  mocap_only:                           # flown when the IMU is judged faulty (estimation/imu_fault.py)
    acc_noise_m_s2_sqrt_hz: 0.2         # thrust spread (+-3 %), allocation error
    acc_disturbance_walk_m_s3_sqrt_hz: 2.0    # contact onset, gusts: ~2 m/s^2 change in 1 s
    ang_acc_noise_rad_s2_sqrt_hz: 2.0   # synthetic flights: omega 0.18 rad/s RMS, 0.24 deg
    ang_acc_disturbance_walk_rad_s3_sqrt_hz: 20.0  # the elastic arm's reaction, its gravity torque
    gate_chi2: 200.0                    # per pose, 6 dof: a glitch, not a fault of the model
    window: 20                          # 0.2 s of poses at 100 Hz (0.67 s at 30 Hz)
    nis_mean_max: 30.0                  # 6 expected; MoCap 10x noisier than configured: ~600
    restart_gap_s: 0.5
    horizon_s: 0.1                      # extrapolated at most 0.1 s past the last pose
    stale_s: 0.2                        # no pose for 0.2 s: nothing to fly on
    stuck_samples: 20                   # 20 ms: with the board's noise (gyro 3 LSB, acc 40 LSB per
                                        # sample) two identical samples on six axes are ~1e-8
    late_s: 0.05                        # lockstep: 0 (the sample is the tick's); wall clock: the
                                        # passive clock's transport delay, ms; a 50 ms host stall
                                        # is caught up within a tick or two
    handback_s: 0.3                     # the UKF healthy 0.3 s (30 poses) before it flies again:
                                        # a delayed IMU made it flicker healthy/unhealthy
    confirm_s: 0.05                     # five 100 Hz poses the UKF gates and this filter accepts
    disagree_poses: 5                   # [1, 1000] and 5 gated in a row (50 ms at 100 Hz, 156 ms
                                        # at 32 Hz: 2 there latched a fault before take-off)

# Eddy-current inspection.
# Schema: flightstack/config/inspection.py (unit and range of every key, checked at load).
# Calibrated units (cal): 1 cal = 1/100 of the probe's air-to-contact lift-off span, measured
# by the calibration (flightstack/inspection/calibration.py); the thresholds are the paper's.
inspection:
  calibration_file: config/ec_calibration_sim.yaml  # from the cwd (kind ec_calibration)
  raw_queue_depth: 64          # EC samples held between two runs of the ec task (0.32 s at 200 Hz)
  thresholds:
    liftoff_max_cal: 15.0      # [paper] contact when w_l < 15 (an air gap of ~1 mm)
    weld_min_cal: 1.4          # [paper] on the weld when in contact and w_w > 1.4
  calibration:                 # the procedure (flightstack/inspection/calibration.py)
    contact_gap_max_m: -0.001  # contact samples: E estimated 1 mm or more inside the surface
                               # (the holder's spring is compressed: certainly touching)
    air_gap_min_m: 0.025       # air samples: 25 mm or more out (w_l within 2 % of its plateau)
    air_span_cal: 100.0        # the air-to-contact span is 100 cal (defines the unit)
    liftoff_range_factor: 2.0  # lift-off linearity checked over (0, 2 x 15] cal: the range in
                               # which the contact decision is made, with margin
    max_noise_fraction: 0.25   # noise std <= 0.25 x 1.4 = 0.35 cal (the weld threshold is
                               # then 4 std above base metal); the simulated instrument: 0.15
    max_nonlinearity_fraction: 0.25  # lift-off may leave its line by <= 0.35 cal across it
    min_samples: 50            # 0.25 s of contact and of air at 200 Hz
    min_range_samples: 20      # approach samples in the checked range (2.2 mm of gap): an
                               # approach at 5 mm/s gives ~90
    weld_detect_sigma: 6.0     # reference-weld samples: 6 noise std off the lift-off line
    min_weld_samples: 20
    min_weld_angle_rad: 0.35   # 20 deg: a weld response closer to lift-off is not separable
  # The pipe (the survey the weld map's coordinates are in) is not here: the site is described
  # once, in the mission file (mission.mission_file, key pipe), which the planner, the mission,
  # the weld map and the report all read; the flight log keeps it (meta survey). An
  # inspection.pipe here is an error naming both files.
  weld_map:
    max_pose_gap_s: 0.05       # a weld sample needs end-effector estimates within 50 ms
    crossing_gap_s: 0.5        # weld samples 0.5 s apart or more belong to different crossings
    min_run_samples: 5         # a crossing of fewer samples (25 ms) is noise, left out of the fit
    min_crossings: 2           # a weld line needs two crossings at different angles
    position_std_m: 0.001      # error of the probe-tip estimate in contact, per crossing

# The inspection mission: the plan, the preflight checks, the contact supervision and the
# failsafes (flightstack/mission/, docs/mission.md). Schema: flightstack/config/mission_run.py.
mission:
  mission_file: config/missions/pipe_weld.yaml  # from the cwd (kind: mission)
  plan_file: ""               # from `flightstack plan`; empty: planned at start-up (~1.5 s)
  auto_start: false           # never on the robot: the ground station starts it. SITL: true
  start_tolerance_m: 0.05
  preflight:
    window_s: 1.0             # link rates measured over 1 s
    min_rate_ratio: 0.8       # every link at >= 80 % of its rate
    mocap_rate_hz: 30.0       # the slowest MoCap the stack is tuned for (30-100 Hz)
    position_std_max_m: 0.005 # estimator converged: 5 mm ...
    attitude_std_max_rad: 0.02  # ... and ~1 deg (1 sigma)
    hold_s: 1.0               # all checks pass for 1 s (as flight.ready_time_s)
    timeout_s: 30.0
  contact:
    timeout_s: 3.0            # EC contact within 3 s of the end of the planned push (the dwell
                              # is 2 s: the spring settles)
    lost_s: 1.0               # no EC contact for 1 s during the scan: contact lost
    reapproaches: 1           # one re-approach, then an abort
    resume_back_s: 2.0        # re-scan the 2 s (2 cm) before the loss
  failsafe:
    mocap_lost_s: 0.3         # a 100 Hz MoCap missing 30 frames
    estimator_unhealthy_s: 0.1
    tk3_lost_s: 0.05          # 50 IMU frames missing
    arm_lost_s: 0.3           # 30 arm cycles
    ec_lost_s: 0.3            # 60 EC samples
    battery_low_v: 14.0       # 4S pack: 3.5 V per cell under load
    battery_low_s: 2.0
    motor_telemetry_s: 1.5    # s, (0, 60]: a motor's M stream below 80 % of its rate this long:
                              # land (it may have stopped; the tk3 link reports, never cuts).
                              # The rate is over 0.25 s windows: a 1 s garbage burst, which
                              # must be flown through, reads low for up to 1.25 s (at 1.0 it
                              # aborted the push in the fault matrix); a stopped motor shows
                              # in the attitude long before
    overrun_ratio_max: 0.2    # a fifth of the base periods missed (the executive fell
                              # behind its clock), or
    overrun_stall_max_s: 0.02 # s, (0, 10]: a tick 20 ms late (ten control periods, half the
                              # motors' 40 ms time constant on one command), in every
    overrun_sustained_s: 2.0  # executive report for 2 s (report times: three reports in a row
                              # at 1 s; a burst under 1 s never trips it). A task over its
                              # budget in an on-time tick is counted in health, not a failsafe
    retreat_m: 0.10           # the probe 10 cm off the surface first
    retreat_hold_s: 2.0
    backoff_m: 0.30           # then 30 cm further, arm folded, and land
    near_surface_m: 0.15      # a tip within 15 cm of the pipe retreats first
    log_failure: land         # land | continue: a flight-log write failure in flight is a
                              # failsafe (retreat, land): an inspection nobody can review is
                              # not worth flying on; continue only warns (the ground station)

# Schema: flightstack/config/logging.py (every key has a unit and a range, checked at load).
# Format and layout of the file: flightstack/flightlog/ulog.py; reading: docs/operations.md.
# Task: tasks.logger, 250 Hz (short runs: median ~75-180 us; tools/bench/flight_log.py).
logging:
  directory: runs/logs        # created if missing; relative to the daemon's working directory
  file_prefix: flightstack_   # files are <prefix><UTC date-time>.ulg
  # Rates in Hz of the stack clock, per topic or shell pattern (exact name first, then the
  # longest matching pattern, then default_rate_hz). 0: not recorded. At or above the base rate
  # (1000): every message. In between: at most that many per second, evenly by publish time.
  # Topics with several publishers (health, events) must take every message.
  default_rate_hz: 100
  topics:
    imu: 1000                 # every IMU sample (the raw input: a log can be replayed)
    motors/state: 1000        # every message (the tk3 M stream is 100 Hz)
    motors/cmd: 250
    motors/control: 1000
    state: 250                # the 1 kHz estimates and commands at 250 Hz: a ~150 MB log per
    ee: 250                   # inspection becomes ~60 MB, and the logger's share of the stack's
    ref: 100                  # CPU shrinks with it; the planner's knots are 100 Hz, the truth
    wrench: 100               # 100 Hz, the weld map needs the tip every 50 ms
    mocap/*: 1000             # every MoCap frame (30-100 Hz), with its capture time
    arm/*: 1000
    ec/*: 1000                # every EC sample and feature
    battery: 1000
    mission: 1000
    health: 1000              # several components publish here
    health/*: 1000            # the executive's timing counters and per-topic counters
    events: 1000              # also written as ULog logged strings
  flush_period_s: 0.5         # s; a SIGKILL loses at most this much (plus the queue)
  write_bytes: 1048576        # B; write sooner when this much waits
  queue_bytes: 16777216       # B; bounded queue to the writer thread (~16 s of data at ~1 MB/s)
  fsync: true                 # on the disk at every flush: a power cut loses at most the last
                              # flush_period_s (+ one fsync); the writer thread pays it, not the
                              # loop (p50/p99 per flush: docs/operations.md)
  min_free_mb: 500            # MB, 0..1e6; preflight refuses a start with less free (an
                              # inspection log is ~60 MB: 8x margin)
  fail_after_bytes: 0         # B, 0..2^40; test hook: writes fail (ENOSPC) past this size. 0: off
  bus_queue_periods: 4        # bus queue depth, in logger periods at the base rate
  rescan_period_s: 1.0        # s; new topics are looked for this often
  health_period_s: 1.0        # s; the logger's report on `health`
  close_timeout_s: 5.0        # s; at stop, time allowed to write what is queued

# Schema: flightstack/config/gcs.py (every key has a unit and a range, checked at load).
# The link: flightstack/gcs/server.py; frames (ENU/FLU -> NED/FRD): flightstack/gcs/frames.py.
# Task: tasks.gcs at 50 Hz (every stream below; tools/bench/gcs.py). Operators: docs/operations.md.
gcs:
  system_id: 1                # MAVLink system id of the vehicle
  component_id: 1             # 1: autopilot
  link:
    bind_host: 127.0.0.1      # loopback only; on the robot, the address on the ground network
    bind_port: 14580          # local UDP port (0: any free port)
    remote_host: 127.0.0.1    # ground station that gets telemetry without asking
    remote_port: 14550        # its port (mavproxy.py --master=udpin:127.0.0.1:14550); 0: peers only
    peer_timeout_s: 10.0      # s; a ground station that sent us nothing for this long is dropped
    max_peers: 4
    max_datagrams_per_step: 64
    allow_unsigned_lan: false # true: a LAN bind_host with no signing key (anyone there may command)
  telemetry:                  # Hz of the stack clock; 0 turns a stream off
    heartbeat_hz: 1
    sys_status_hz: 2
    attitude_hz: 25
    local_position_hz: 25
    battery_hz: 1
    propellers_hz: 5          # ESC_TELEMETRY_1_TO_4 / 5_TO_8
    probe_hz: 25              # DEBUG_VECT "ec": x w_l, y w_w, z contact + 2 weld
    probe_named_hz: 0         # NAMED_VALUE_FLOAT ec_w_l, ec_w_w (for tools that plot those)
    statustext_per_s: 10      # events beyond this rate are dropped (counted)
    param_values_per_step: 5  # a parameter list goes out at 250 values/s at 50 Hz
  signing:
    key_file: ""              # e.g. /etc/othex/mavlink.key, mode 0600; empty: no signing
    link_id: 1
    new_stream_window_s: 60.0 # s; older timestamps on a new stream are replays
    allow_unsigned: []        # e.g. [RADIO_STATUS]; commands and parameters are always signed
  stale_s: 0.5                # s; older inputs are reported unhealthy (SYS_STATUS)
  command_retry_s: 1.0        # s; a resent command within this is acknowledged, not re-run
  # MAVLink parameter id (<= 16 characters) -> numeric config key. Settable only when a running
  # task applies the key live (the controller subscribes to control.*); otherwise read-only.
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

# Per task: rate_hz (divides executive.base_hz), budget_us (a run above it is an overrun),
# order (lower runs first within a tick: sensors -> estimator -> control -> actuators), phase
# (0 by default: runs at ticks k % divider == phase; the 500 Hz control on even ticks, the
# slower tasks apart on odd ones, so that no tick carries them all).
tasks:
  fc_rx:      {rate_hz: 1000, budget_us: 200, order: 0}    # tk3: imu, motors/state, battery
  mocap_link: {rate_hz: 1000, budget_us: 150, order: 1}    # NatNet: mocap/othex, mocap/ee
  ec_link:    {rate_hz: 500, budget_us: 150, order: 2, phase: 1}  # EC instrument: ec/raw
  fc_ack:     {rate_hz: 1000, budget_us: 50, order: 3}     # SITL: last tick's w, once this
                                                           # tick's device data are read
  arm_link:   {rate_hz: 500, budget_us: 200, order: 4, phase: 1}  # bus cycles (links.arm.
                                                           # cycle_hz) on the driver's thread
  ukf:        {rate_hz: 1000, budget_us: 500, order: 10}   # state, ee (every IMU sample)
  mission:    {rate_hz: 50, budget_us: 1000, order: 15, phase: 3}  # mission, events; the
                                                           # plan, maneuvers: traj/fly
  flight:     {rate_hz: 50, budget_us: 500, order: 20, phase: 7}   # motors/control, flight;
                                                           # trajectories: traj/play
  reference_player: {rate_hz: 500, budget_us: 100, order: 30}  # ref (the one publisher)
  controller: {rate_hz: 500, budget_us: 200, order: 40}    # wrench, motors/cmd
  arm_control: {rate_hz: 100, budget_us: 100, order: 50, phase: 9}  # arm/cmd, 8 ticks after
                                                           # the arm cycle's request
  fc_tx:      {rate_hz: 1000, budget_us: 150, order: 100}  # tk3: w command, start/stop, last
  ec:         {rate_hz: 100, budget_us: 200, order: 5, phase: 5}   # ec/features from ec/raw
  logger:     {rate_hz: 250, budget_us: 1000, order: 200, phase: 1}  # ULog of every topic
  gcs:        {rate_hz: 50, budget_us: 2000, order: 210, phase: 11}  # MAVLink 2 ground link
  service:    {rate_hz: 10, budget_us: 200, order: 220, phase: 15}   # systemd READY/WATCHDOG
  safe_stop:  {rate_hz: 100, budget_us: 50, order: 230, phase: 3}   # SIGTERM/SIGINT: land, then stop
