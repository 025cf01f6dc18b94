"""The motor-controller / IMU board's link: the telekyb3 ("tk3") serial protocol, host side.

- :mod:`.protocol` — frame encoder, stream parser and decoders (pure);
- :mod:`.judge` — plausibility of the decoded values (the protocol has no checksum; pure);
- :mod:`.sequencer` — start / ramp / stop and watchdogs, a pure state machine;
- :mod:`.link` — serial port + parser + passive clocks + judge + sequencer, one call per tick;
- :mod:`.fc_link` — the daemon's link: identification, the lockstep clock, pipelined writes.

The tasks that run it (``fc_rx``, ``fc_tx``, ``fc_ack``) are thin wrappers in
:mod:`flightstack.tasks.fc_link`, as the arm's are in :mod:`flightstack.tasks.arm_link`.
"""
