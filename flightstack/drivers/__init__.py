"""One module or package per real device link; each speaks the device's wire protocol and
nothing else: :mod:`.tk3` (motor-controller / IMU board), :mod:`.arm` (Dynamixel servos),
:mod:`.natnet` (MoCap), :mod:`.ec_serial` (EC instrument); shared by them:
:mod:`.serial_port`, :mod:`.passive_clock`. (The ground-station link is :mod:`flightstack.gcs`.)

No driver imports ``firmware_sim``: the emulators and the drivers meet only at the wire.
"""
