"""The task-constrained, control-aware motion planner for contact inspection (pure).

A mission (``config/missions/*.yaml``) in, a nominal trajectory of every DoF out, in the file
format the reference player reads (docs/trajectory_format.md). Entry point:
:class:`.planner.Planner` (``Planner(model, robot_cfg, control_cfg, mission).plan()``); the
command is ``flightstack plan``. Arrays and dataclasses in and out; no I/O, bus, clock or
threads. The modules and their jobs: docs/planning.md.
"""
