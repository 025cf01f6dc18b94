"""The arm's link: two Dynamixel servos (Protocol 2.0) through ``dynamixel-sdk``, host side.

- :mod:`.dynamixel` — the servos' control table, sync read / write, health;
- :mod:`.judge` — frozen readings: a servo commanded to move whose position does not change
  (pure);
- :mod:`.process` — the bus in a process of its own, so the loop never waits for the servos.

The task that runs it is :mod:`flightstack.tasks.arm_link`.
"""
