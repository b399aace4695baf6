"""CANopen CiA 402 servo drive: driver, state stepper, simulated drive, timing measurement.

``driver``     :class:`~drivers.can_servo.driver.CanServoDriver` (entry point ``can-servo``)
``params``     its parameters and bus opening
``od_setup``   what the drive's EDS offers, what is written to it by SDO (and refused)
``pdo_setup``  PDO mapping written and read back
``report``     ``aicd probe`` lines and the standalone quick stop of ``aicd safe-stop``
``cia402``     statusword decoding and the non-blocking one-transition-per-cycle stepper
``sim_drive``  a simulated CiA 402 drive (canopen LocalNode + any EDS) with a plant
``sim_torque`` the simulated drive's applied torque: steps, or ramps at 0x6087
``sim_watch``  its virtual cable and its watch on the host (heartbeat consumer, life guarding)
``timing``     ``python -m drivers.can_servo.timing``: pulse-edge timing on the virtual bus
"""
