# The nominal lab with an arm 20 % softer than the robot file (both transmission elements):
# the plan's elastic pre-compensation under-estimates the sag (issue 18's campaign range edge).
kind: scenario
extends: nominal

perturbations:
  arm_stiffness_scale: [0.8, 0.8]
