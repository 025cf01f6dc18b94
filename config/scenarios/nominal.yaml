# Nominal simulation scenario: the lab as in the paper's experiment (MoCap at 100 Hz, no wind).
# Read by firmware_sim/config.py (never by the flight stack); every key is required and checked
# (unknown keys, wrong types, out-of-range values are errors). The other scenarios start with
# `extends: nominal` and override only what they change. Frames: W world (z up), R vehicle,
# P pipe (x_P along the pipe axis, origin at the pipe's centre). SI units unless suffixed.
kind: scenario

# Root of every random stream (IMU, MoCap, EC, wind, motors each draw from their own child
# stream, so enabling one sensor's noise never changes another's samples).
seed: 20190521

physics:
  timestep_s: 0.001        # one MuJoCo step = one 1 kHz tick of the motor board and IMU

initial:
  xy_W_m: [0.0, 0.0]         # take-off point of R
  gear_height_m: 0.0         # landing gear's bottom above the ground (0: landed)
  yaw_rad: 0.0               # x_R towards +x_W, i.e. facing the pipe
  q_arm_rad: [1.5708, 1.0]   # arm parked forward and folded up, clear of the ground

# The pipe of the experiment: 0.4 m diameter, 0.5 m long, on a support, axis horizontal at
# 1.2 m, 1.8 m in front of the take-off point (room for the approach in a normal lab volume).
pipe:
  center_W_m: [1.8, 0.0, 1.2]
  axis_yaw_rad: 1.5707963    # x_P along +y_W: the robot faces the pipe's side
  axis_pitch_rad: 0.0        # horizontal
  diameter_m: 0.4
  length_m: 0.5

# A girth weld: the plane through the point at axial_position_m on the axis, with normal
# Rz(normal_yaw) Ry(normal_pitch) x_P (zero angles: perpendicular to the axis).
weld:
  axial_position_m: 0.04     # 4 cm off the pipe's centre along x_P
  normal_yaw_rad: 0.0
  normal_pitch_rad: 0.08     # slightly oblique: the weld line is not straight on the side
  width_m: 0.012             # bead width; the EC weld response spans about this

# The true robot differs from the nominal robot file by a few percent.
perturbations:
  vehicle_mass_scale: 1.03                       # airframe 3 % heavier
  vehicle_com_offset_R_m: [0.006, -0.004, -0.008]  # true airframe CoM in R (m)
  vehicle_inertia_scale: 1.05
  arm_mass_scale: 1.02                           # servos, links, holder and probe
  thrust_coeff_scale: [1.02, 0.98, 1.01, 0.99, 1.03, 0.97]  # per rotor (propeller spread)
  drag_coeff_scale: 1.05
  motor_time_constant_scale: 1.1
  arm_stiffness_scale: [0.97, 1.03]              # on the Table II-calibrated elasticity
  holder_stiffness_scale: 1.04
  tip_friction: 0.3                              # Coulomb coefficient, probe tip on the pipe

# IMU of the motor board, at R (white noise per sample, bias random walk, and a propeller
# vibration whose amplitude grows with the square of the mean propeller speed).
imu:
  rate_hz: 1000.0                    # must divide the physics rate
  accel_noise_m_s2: 0.04             # std per sample
  gyro_noise_rad_s: 0.003
  accel_bias_init_m_s2: 0.05         # std of the initial bias, per axis
  gyro_bias_init_rad_s: 0.005
  accel_bias_walk_m_s2_sqrt_s: 0.002  # random-walk density
  gyro_bias_walk_rad_s_sqrt_s: 0.0002
  vibration_accel_m_s2: 0.3          # amplitude at speed_max_hz
  vibration_gyro_rad_s: 0.01

# Motion capture of the rigid bodies `othex` (frame R) and `ee` (frame E on the holder, at the
# probe tip with the spring at preload).
mocap:
  rate_hz: 100.0
  latency_s: 0.005           # capture to availability
  position_noise_m: 0.0003   # std per axis
  attitude_noise_rad: 0.002  # std per axis of a small rotation
  dropout_prob: 0.0          # a frame is lost with this probability (per body)
  glitch_prob: 0.0           # a frame's position jumps by glitch_position_m (random direction)
  glitch_position_m: 0.1
  occlusion_rate_per_s: 0.0  # a marker occluded: occlusions start at this mean rate per body
  occlusion_s: 0.2           # ... and hide the body this long (frames reported untracked)

# Eddy-current probe and instrument, in instrument units (u). The model (ec.py):
#   w = offset + w_l e^{i liftoff_phase} + w_w e^{i weld_phase} + drift + noise,
#   w_l = liftoff_air (1 - exp(-g_eff / liftoff_gap_scale_m)),
#   w_w = weld_peak exp(-g_eff / weld_gap_scale_m) exp(-d^2 / (2 (width/2)^2)),
#   g_eff = gap + tilt_gap_m_per_rad * tilt, d = distance to the weld plane.
# With these numbers w_l = 15 at a 1 mm gap (the paper's contact threshold matches its 1 mm
# air-gap requirement), w_l ~ 100 in the air, and w_w peaks at 4 u on the weld in contact
# (threshold 1.4).
ec:
  rate_hz: 200.0
  latency_s: 0.01
  liftoff_air: 100.0
  liftoff_gap_scale_m: 0.00615
  liftoff_phase_rad: 0.35
  weld_peak: 4.0
  weld_gap_scale_m: 0.003
  weld_phase_rad: 1.75
  tilt_gap_m_per_rad: 0.003  # 10 deg of tilt adds ~0.5 mm of effective gap
  offset: [1.5, -0.8]        # instrument balance point (not exactly nulled)
  noise: 0.15                # std per component per sample
  drift_walk_per_sqrt_s: 0.02  # slow (thermal) drift, random walk per component

# Measurement noise of the motor board's telemetry.
motors:
  speed_noise_hz: 0.2
  current_noise_a: 0.05

# The 4S pack (5 Ah, firmware_sim/plant/hardware.py): charge already used at the start, Ah,
# [0, 5]; the open-circuit voltage falls linearly from 16.4 V (full) by 2.4 V (empty).
battery:
  charge_used_ah: 0.0

# Wind: mean plus gusts (first-order filtered noise), blowing towards blow_azimuth_rad (in W,
# from x_W towards y_W). Drag force on the vehicle 0.5 rho CdA |v_rel| v_rel per R axis.
wind:
  mean_speed_m_s: 0.0
  blow_azimuth_rad: 3.1415927   # towards -x_W: from the pipe, pushing the robot away from it
  gust_std_m_s: 0.0
  gust_time_constant_s: 2.0
  drag_area_R_m2: [0.12, 0.12, 0.35]   # Cd A along x_R, y_R, z_R [est: hub, arms, props]

# Faults on a schedule: [] here. An entry is
#   {device: imu|mocap|ec|motors|servos, kind: "off"|stuck|noisy|delayed|garbage|stall|
#    thrust_loss, index: motor 0-5 / servo 0-1 / mocap body 0 othex, 1 ee (else 0),
#    start_s, duration_s, magnitude: noise std factor, delay in s, or thrust-loss fraction}.
# stall and thrust_loss act on the physics; the others are applied by the device emulators.
faults: []
