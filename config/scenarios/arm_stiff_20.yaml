# The nominal lab with an arm 20 % stiffer than the robot file (both transmission elements):
# the plan's elastic pre-compensation over-estimates the sag (issue 18's campaign range edge).
kind: scenario
extends: nominal

perturbations:
  arm_stiffness_scale: [1.2, 1.2]
