# The paper's experiment (section VI): eddy-current raster scan of a 0.4 m pipe, 4 passes along
# the axis crossing a girth weld, ~110 s of contact. Schema: flightstack/config/mission.py
# (units and ranges of every key). Plan it with
#   flightstack plan --mission config/missions/pipe_weld.yaml --out runs/pipe_weld.traj.csv
# Pipe coordinates: axial position along x_P from the pipe's centre; angle atan2(y_P, z_P),
# 0 deg on the top, +90 deg on the side of +y_P. With the axis along +y_W, +y_P is -x_W: the
# side facing the take-off point (the robot scans the side it comes from).
kind: mission
name: pipe_weld

# The pipe as the site survey knows it (config/scenarios/nominal.yaml simulates this pipe).
# Where the weld is must come out of the inspection: it is not here.
pipe:
  center_W_m: [1.8, 0.0, 1.2]  # m, [-100, 100]
  axis_yaw_rad: 1.5707963     # rad, [-3.14159, 3.14159]: axis along +y_W
  axis_pitch_rad: 0.0         # rad, [-1, 1]
  diameter_m: 0.4             # m, (0, 3]
  length_m: 0.5               # m, (0, 20]

# The side facing the robot, +-15 deg around the horizontal normal, over the middle of the
# section where the girth weld is expected (the survey puts it near the centre).
region:
  axial_range_m: [-0.09, 0.14]  # m, [-10, 10]
  angular_range_deg: [75.0, 105.0]  # deg, [-360, 360]

# 4 passes along the axis, each crossing the girth weld once (the paper: "passing over the
# weld 4 times"), 3.4 cm apart on the surface (~10 deg), starting at the upper one.
pattern:
  passes: 4                   # [1, 50]
  spacing_m: 0.034            # m, (0, 1]
  direction: axial
  start_axial: min
  start_angular: min

contact:
  sliding_speed_m_s: 0.01     # m/s, (0, 0.2]: ~102 s of scan, about the paper's 110 s of contact
  # The desired tip inside the surface, where the controller's observer holds the holder:
  # 0.5 N preload + 150 N/m x 4 mm = 1.1 N, below the K_P r that keeps the tip from sliding.
  preload_depth_m: 0.004      # m, (0, 0.05]
  standoff_m: 0.04            # m, (0, 0.5]: pre-contact pose: the tip 4 cm out along the normal
  approach_speed_m_s: 0.005   # m/s, (0, 0.1]: to and from contact along the normal
  standoff_hold_s: 1.0        # s, [0, 60]: settle at the pre-contact pose (before and after)
  dwell_s: 2.0                # s, [0, 60]: the integral removes the attitude error (Fig. 4)
  friction_coeff: 0.3         # [0, 1.5]: probe tip on steel (the plant's scenario uses 0.3 too)

# Hover poses, arm folded forward (the take-off pose of config/scenarios/nominal.yaml), body
# level, 0.8 m in front of the pipe's side; the mission flies take-off and landing around them.
approach:
  p_W_R_m: [0.8, 0.0, 1.3]    # m, [-100, 100]
  yaw_rad: 0.0                # rad, [-3.14159, 3.14159]
  q_arm_rad: [1.5708, 1.0]    # rad, [-3.2, 3.2]
  hold_s: 2.0                 # s, [0, 60]
departure:
  p_W_R_m: [0.8, 0.0, 1.3]    # m, [-100, 100]
  yaw_rad: 0.0                # rad, [-3.14159, 3.14159]
  q_arm_rad: [1.5708, 1.0]    # rad, [-3.2, 3.2]
  hold_s: 2.0                 # s, [0, 60]

site:
  ground_z_m: 0.0             # m, [-100, 100]

tolerances:
  perpendicularity_max_deg: 10.0  # deg, (0, 30]: paper, section II
  gap_max_m: 0.001            # m, (0, 0.01]: air gap always below 1 mm (paper, section II)
  tracking_max_m: 0.01        # m, (0, 0.1]: predicted tip error along the surface
  free_space_tracking_max_m: 0.025  # m, (0, 0.5]: away from the pipe: half the clearance below
  min_input_margin: 0.10      # [0, 0.5]: 10 % of the w^2 range kept on every propeller
  min_clearance_m: 0.05       # m, [0, 1]: frame and propellers to the pipe and the floor
  min_link_clearance_m: 0.02  # m, [0, 1]: arm links to the pipe (the probe touches it by design)
  joint_margin_rad: 0.05      # rad, [0, 0.5]

planner:
  sample_hz: 100.0            # Hz, [100, 1000]
  stages:
    pass_m: 0.02              # m, (0, 0.2]: nothing changes along an axial pass of a cylinder
    transition_m: 0.004       # m, (0, 0.2]
    smoothing_m: 0.012        # m, [0, 0.5]: the grid's steps smoothed out (a transition is 3.4 cm)
  grid:
    roll_about_probe_max_deg: 6.0  # deg, [0, 45]
    roll_about_probe_step_deg: 3.0  # deg, (0, 45]
    vehicle_pitch_max_deg: 16.0  # deg, [0, 45]: about what the vehicle holds still (robot file)
    vehicle_pitch_step_deg: 4.0  # deg, (0, 45]
    shoulder_step_deg: 6.0    # deg, (0, 45]
    refine: 2                 # [1, 8]
  weights:
    input_margin: 10.0        # [0, 1000]
    manipulability: 1.0       # [0, 1000]
    energy: 1.0               # [0, 1000]
    clearance: 20.0           # [0, 1000]
    clearance_soft_m: 0.15    # m, (0, 1]
    smoothness: 1.0           # [0, 1000]
    # The pipe in a propeller's wake (its ground effect and downwash are not in the nominal
    # model): prefer the robot in front of the pipe, as in the paper, over hovering above it.
    wake: 20.0                # [0, 1000]
    wake_length_m: 1.0        # m, [0, 5]
  free_space:
    seed: 1                   # [0, 2.147483647e9]
    max_iterations: 3000      # [1, 1e5]
    step_m: 0.3               # m, (0, 2]
    resolution_m: 0.02        # m, (0, 0.5]
    shortcut_rounds: 60       # [0, 1000]
    joint_weight_m_per_rad: 0.3  # m/rad, (0, 2]
    box_margin_m: 0.5         # m, [0, 10]
  check:
    # The stiff attitude loop (12-21 rad/s) and the observer need 250 Hz to predict what the
    # stack's 500 Hz does (tests/planning/test_check.py; at 100 Hz 0.35 deg apart).
    control_rate_hz: 250.0    # Hz, [50, 1000]
    physics_rate_hz: 500.0    # Hz, [100, 5000]
    fast_forward: true
    repair_attempts: 3        # [0, 10]
    slow_down: 0.5            # [0.05, 0.95]
