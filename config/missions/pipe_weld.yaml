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
  center_W_m: [1.8, 0.0, 1.2]
  axis_yaw_rad: 1.5707963     # axis along +y_W
  axis_pitch_rad: 0.0
  diameter_m: 0.4
  length_m: 0.5

# The side facing the robot, +-15 deg around the horizontal normal, over the middle of the
# section where the girth weld is expected (the survey puts it near the centre).
region:
  axial_range_m: [-0.09, 0.14]
  angular_range_deg: [75.0, 105.0]

# 4 passes along the axis, each crossing the girth weld once (the paper: "passing over the
# weld 4 times"), 3.4 cm apart on the surface (~10 deg), starting at the upper one.
pattern:
  passes: 4
  spacing_m: 0.034
  direction: axial
  start_axial: min
  start_angular: min

contact:
  # 1 cm/s: 4 passes of 0.23 m and 3 steps of 3.4 cm take ~102 s, about the paper's 110 s of
  # contact with the dwell and the push-on and take-off along the normal.
  sliding_speed_m_s: 0.01
  # The desired tip 4 mm inside the surface. The controller's disturbance observer regulates
  # the holder there (config/stack.yaml, control.position): the spring pushes 0.5 N preload +
  # 150 N/m x 4 mm = 1.1 N, below the K_P r that keeps the tip from sliding around the pipe
  # (1 cm, half the stroke, pushed 2 N and slid); 16 mm of stroke are left for disturbances.
  preload_depth_m: 0.004
  standoff_m: 0.04             # pre-contact pose: the tip 4 cm out along the normal
  approach_speed_m_s: 0.005    # to and from contact along the normal (the push on the last
                               # 4 mm ramps 1.1 N in over 0.8 s: the joints' jerk limit)
  standoff_hold_s: 1.0         # settle at the pre-contact pose before pushing (and after)
  dwell_s: 2.0                 # hold at the first contact: the integral removes the contact's
                               # attitude error in a few seconds (paper, Fig. 4)
  friction_coeff: 0.3          # probe tip on steel (the plant's scenario uses 0.3 too)

# Hover poses, arm folded forward (the take-off pose of config/scenarios/nominal.yaml), body
# level, 0.8 m in front of the pipe's side; the mission flies take-off and landing around them.
approach:
  p_W_R_m: [0.8, 0.0, 1.3]
  yaw_rad: 0.0
  q_arm_rad: [1.5708, 1.0]
  hold_s: 2.0
departure:
  p_W_R_m: [0.8, 0.0, 1.3]
  yaw_rad: 0.0
  q_arm_rad: [1.5708, 1.0]
  hold_s: 2.0

site:
  ground_z_m: 0.0

tolerances:
  perpendicularity_max_deg: 10.0   # paper, section II
  gap_max_m: 0.001                 # air gap always below 1 mm (paper, section II)
  tracking_max_m: 0.01             # predicted tip error along the surface
  free_space_tracking_max_m: 0.025 # away from the pipe: half the clearance below
  min_input_margin: 0.10           # 10 % of the w^2 range kept on every propeller
  min_clearance_m: 0.05            # frame and propellers to the pipe and the floor
  min_link_clearance_m: 0.02       # arm links to the pipe (the probe touches it by design)
  joint_margin_rad: 0.05

planner:
  sample_hz: 100.0
  stages:
    pass_m: 0.02                   # nothing changes along an axial pass of a cylinder
    transition_m: 0.004
    smoothing_m: 0.012              # the grid's steps smoothed out (a transition is 3.4 cm)
  grid:
    roll_about_probe_max_deg: 6.0
    roll_about_probe_step_deg: 3.0
    vehicle_pitch_max_deg: 16.0    # about what the vehicle holds still (robot file)
    vehicle_pitch_step_deg: 4.0
    shoulder_step_deg: 6.0
    refine: 2
  weights:
    input_margin: 10.0
    manipulability: 1.0
    energy: 1.0
    clearance: 20.0
    clearance_soft_m: 0.15
    smoothness: 1.0
    # The pipe in a propeller's wake (its ground effect and downwash are not in the nominal
    # model): prefer the robot in front of the pipe, as in the paper, over hovering above it.
    wake: 20.0
    wake_length_m: 1.0
  free_space:
    seed: 1
    max_iterations: 3000
    step_m: 0.3
    resolution_m: 0.02
    shortcut_rounds: 60
    joint_weight_m_per_rad: 0.3
    box_margin_m: 0.5
  check:
    # The stiff attitude loop (12-21 rad/s) and the observer need 250 Hz to predict what the
    # stack's 500 Hz does (tests/planning/test_check.py; at 100 Hz 0.35 deg apart).
    control_rate_hz: 250.0
    physics_rate_hz: 500.0
    fast_forward: true
    repair_attempts: 3
    slow_down: 0.5
