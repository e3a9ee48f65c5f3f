"""
ISO 14839-3 sensitivity of the running loop: excitation, estimation and theory.

The excitation E is added to the measured DOF position before the controller (the sensor
summing point); the controller input is ``Vi = V0 + E`` with ``V0`` the sensor output. The
sensitivity is ``Gs = Vi / E``, the open loop ``Go = -V0 / Vi``, the closed loop
``Gc = V0 / E`` (ISO 14839-3:2006, Sec. 5). ROS-free: numpy and scipy only.
"""
