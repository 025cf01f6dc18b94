"""The inspection mission: its state machine, what it watches, and the maneuvers it adds to the
plan (pure: no bus, no clock; the task is ``flightstack/tasks/mission.py``)."""
