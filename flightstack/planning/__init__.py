"""The task-constrained, control-aware motion planner for contact inspection (pure).

A mission (``config/missions/*.yaml``) in, a nominal trajectory of every DoF out, in the file
format the reference player reads (docs/trajectory_format.md). Entry point:
:class:`.planner.Planner` (``Planner(model, robot_cfg, control_cfg, mission).plan()``); the
command is ``flightstack plan`` (:mod:`othex_ground.plan_cli`).

- :mod:`.pipe` the surveyed pipe: pipe coordinates, normals, distances;
- :mod:`.path` the raster on the surface (passes, transitions) and its samples;
- (kinematics, statics and sag of the arm: :mod:`flightstack.model.planar`, `.elastic`);
- :mod:`.configuration` configurations exactly perpendicular on a surface point, from the
  three free DoFs (roll about the probe, vehicle pitch, shoulder);
- :mod:`.collision` the robot as spheres against the pipe and the ground;
- :mod:`.redundancy` the global dynamic program over the path's stages;
- :mod:`.timing` jerk-limited time laws under every DoF's limits;
- :mod:`.freespace` RRT-Connect with shortcutting for the motions away from the pipe;
- :mod:`.assemble` knots, servo-side joints (sag compensation), frames;
- :mod:`.validate` the planner's own check of every knot;
- :mod:`.nominal_plant`, :mod:`.check` the control-aware check: the stack's controller on
  the nominal elastic robot with the holder spring and the contact;
- :mod:`.errors` :class:`.errors.PlanningError`: which constraint, where.

Pure: arrays and dataclasses in and out; no I/O, no bus, no clock, no threads. Progress is
reported through an optional callable.
"""
