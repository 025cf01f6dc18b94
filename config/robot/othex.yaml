# Nominal physical model of the OTHex aerial manipulator (the stack's belief about the robot).
# The plant (firmware_sim) builds its "true" robot from this file plus scenario perturbations.
# SI units, in every key's suffix. Frames: R = vehicle body frame at the airframe CoM (x_R
# forward through the frontal aperture, z_R up), see ARCHITECTURE.md.
# Each value: unit, range (flightstack/config/robot.py enforces them), and where it comes from:
# [T1] / [T2] = Table I / II of the paper (seed-facts.md), [LAAS] = a public LAAS tilted-hexarotor
# configuration (a sanity anchor), [DS] = datasheet (ROBOTIS e-Manual, MX series), [RAM 2018] =
# Staub et al., "Towards a flying assistant paradigm: the OTHex", IEEE RAM, Dec. 2018, [est] =
# estimated. The derivations of the estimates and the sanity figures: docs/robot_model.md.
kind: robot
name: othex

vehicle:
  mass_kg: 1.6                # kg, (0, 20]: [T1] OTHex mass, the airframe without arm and holder
  inertia_kg_m2:              # kg m^2, [-5, 5]: [est] lumped motors, arms and hub
    - [0.066, 0.0, 0.0]
    - [0.0, 0.066, 0.0]
    - [0.0, 0.0, 0.12]
  diameter_m: 1.2             # m, (0, 3]: [T1] tip to tip, propellers included
  height_m: 0.3               # m, (0, 2]: [T1] landing gear included
  frame_radius_m: 0.43        # m, (0, 1.5]: [est] diameter / 2 - propeller radius
  body_radius_m: 0.6          # m, (0, 2]: [T1] clearance cylinder radius, propellers included
  body_height_m: 0.3          # m, (0, 2]: [T1] clearance cylinder height
  body_center_R_m: [0.05, 0.0, -0.08]  # m, [-1, 1]: [est] on the rotors' axis, 0.23 m below
                                       # to 0.07 m above the CoM (gear)

# Six coplanar rotors [paper] on a circle of frame_radius_m centred at [0.05, 0, 0.03] in R,
# azimuths +-42.5, +-97.5, +-152.5 deg: an 85 deg aperture in front for the arm [RAM 2018, p. 69].
# Spin axes canted 30 deg [est] about each radial arm: axis_R = cos(a) z_R - sin(a) t_i, with
# t_i = [-sin(psi_i), cos(psi_i), 0] and a = spin_i x 30 deg. spin = +1: counter-clockwise seen
# from above; thrust +thrust_coeff w^2 axis_R, drag torque -spin drag_coeff w^2 axis_R.
rotors:
  - {position_R_m: [0.367029255, 0.290503789, 0.03], axis_R: [0.337795104, -0.368638668, 0.866025404], spin: 1}  # +42.5 deg
  - {position_R_m: [-0.006126263, 0.42632129, 0.03], axis_R: [-0.495722431, -0.065263096, 0.866025404], spin: -1}  # +97.5 deg
  - {position_R_m: [-0.331414658, 0.198551904, 0.03], axis_R: [0.230874307, 0.443505417, 0.866025404], spin: 1}  # +152.5 deg
  - {position_R_m: [-0.331414658, -0.198551904, 0.03], axis_R: [0.230874307, -0.443505417, 0.866025404], spin: -1}  # -152.5 deg
  - {position_R_m: [-0.006126263, -0.42632129, 0.03], axis_R: [-0.495722431, 0.065263096, 0.866025404], spin: 1}  # -97.5 deg
  - {position_R_m: [0.367029255, -0.290503789, 0.03], axis_R: [0.337795104, 0.368638668, 0.866025404], spin: -1}  # -42.5 deg


propeller:
  thrust_coeff_n_per_hz2: 2.0e-3   # N/(rev/s)^2, (0, 1]: [LAAS] cf, thrust = cf w^2, w in rev/s
  drag_coeff_nm_per_hz2: 1.9e-5    # N m/(rev/s)^2, (0, 0.1]: [LAAS] ct, torque = ct w^2
  speed_min_hz: 15.0               # rev/s, [0, 1000]: [est] idle: armed sensorless ESCs
  speed_max_hz: 75.0               # rev/s, (0, 1000]: [est] 58 N vertical: the extra payload
  time_constant_s: 0.04            # s, (0, 1]: [est] 1 kHz speed control of a 13" prop
  radius_m: 0.165                  # m, (0, 1]: [est] 13" propeller, as the 1.2 m diameter

arm:
  base_mass_kg: 0.25               # kg, (0, 5]: [est] MX-64T 126 g + MX-28T 72 g [DS] + bracket
  base_position_R_m: [0.03, 0.0, -0.10]  # m, [-1, 1]: [est] "as close as possible to the CoM"
  # Base frame B: x_B along -z_R (arm down at zero joints [T2]), z_B along -y_R (joint axes
  # along y_R, planar arm in x_R-z_R): positive joints swing the arm forward. Rz Ry Rx of rpy.
  base_rpy_R_rad: [0.0, 1.5707963267948966, -1.5707963267948966]  # rad, [-3.14159, 3.14159]
  # Standard DH, frame J_i from J_{i-1}: Rz(theta_i + offset) Tz(d) Tx(a) Rx(alpha).
  dh:
    - {a_m: 0.29, alpha_rad: 0.0, d_m: 0.0, theta_offset_rad: 0.0}   # [T1] link 1 length
    - {a_m: 0.25, alpha_rad: 0.0, d_m: 0.0, theta_offset_rad: 0.0}   # [T1] link 2 length
  link_masses_kg: [0.12, 0.08]     # kg, (0, 5]: [est] the 0.45 kg arm [T1] less the base
  link_com_ratio: [0.5, 0.5]       # [0, 1]: [est] from joint i to link i's end (uniform bars)
  joint_min_rad: [-0.35, -2.36]    # rad, [-3.14159, 3.14159]: [est] -20 deg (gear), -135 deg
  joint_max_rad: [2.36, 2.36]      # rad, [-3.14159, 3.14159]: [est] +135 deg, +135 deg
  # Joint 2 driven by a 1:1 belt from a pulley coaxial with joint 1 [paper: belt; ratio est]:
  # q1 + q2 = qm2, so v_A = J_AM v_M.
  j_am:                            # [-10, 10]
    - [1.0, 0.0]
    - [-1.0, 1.0]
  motor_speed_max_rad_s: [6.6, 5.76]    # rad/s, (0, 50]: [DS] no-load at 12 V: 63, 55 rpm
  motor_accel_max_rad_s2: [20.0, 20.0]  # rad/s^2, (0, 1000]: [est] the servos' profile
  # [paper] MX-64T drives joint 1, MX-28T joint 2 (through the belt); model numbers [DS]:
  # what the servos answer to a Protocol 2.0 ping with the 2.0 firmware.
  servo_models:
    - {model: MX-64, model_number: 311}
    - {model: MX-28, model_number: 30}
  # NOMINAL linear elasticity (structure and belt, motor to link), for the controller and the
  # planner only (the plant's joint 1 stiffens with load); from [T2] at 2.0 N at the tip.
  joint_stiffness_nm_per_rad: [24.0, 7.7]  # N m/rad, (0, 10000]

holder:
  mass_kg: 0.17                    # kg, (0, 2]: [est] share of the 0.2 kg sensor+holder [T1]
  length_m: 0.13                   # m, (0, 1]: [T1] link 2's end to the tip, spring at preload
  spring_stiffness_n_per_m: 150.0  # N/m, (0, 1e5]: [est] 3.5 N at the end stop, below [T2]'s 4.5
  stroke_m: 0.02                   # m, (0, 0.1]: [paper] absorbs positioning errors up to 2 cm
  preload_n: 0.5                   # N, [0, 100]: [est]

probe:
  length_m: 0.06                   # m, (0, 1]: [est] EC pen probe, the part inside the slider
  diameter_m: 0.008                # m, (0, 0.1]: [est] typical 8 mm pen probe
  tip_radius_m: 0.002              # m, (0, 0.05]: [est]
  mass_kg: 0.03                    # kg, (0, 1]: [est] the rest of the 0.2 kg sensor+holder [T1]
