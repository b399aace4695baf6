"""CANopen CiA 402 servo drive: driver, state stepper, simulated drive, timing measurement.

``driver``     :class:`~drivers.can_servo.driver.CanServoDriver` (entry point ``can-servo``)
``cia402``     statusword decoding and the non-blocking one-transition-per-cycle stepper
``sim_drive``  a simulated CiA 402 drive (canopen LocalNode + ``sim_drive.eds``) with a plant
``timing``     ``python -m drivers.can_servo.timing``: pulse-edge timing on the virtual bus
"""
