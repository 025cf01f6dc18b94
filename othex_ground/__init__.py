"""The ground side of the OTHex stack: everything that does not fly.

SITL launching (:mod:`.sitl`, :mod:`.sitl_progress`, :mod:`.sitl_report`, :mod:`.sitl_log`,
:mod:`.truth_clock`), the paper's experiments and the randomized campaign
(:mod:`.experiments`, :mod:`.campaign`), flight-log analysis and figures (:mod:`.analyze`),
the planner's command line (:mod:`.plan_cli`) and the task monitor (:mod:`.status`).
The commands are ``flightstack status|sitl|analyze|plan`` (:mod:`.cli`).

It imports ``flightstack`` (messages, config, the pure layers, the log reader); ``flightstack``
never imports it (``flightstack <command>`` forwards a ground command by name), and matplotlib
is imported here only (and in ``tools/``). The simulator is started as a process
(``python -m firmware_sim``), not imported.
"""
