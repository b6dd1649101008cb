"""Interface contract of the UVMS workspace.

Pure-Python modules (no ROS imports, usable from math code and tests):

- :mod:`uvms_msgs_py.names`: topic and service names, frame ids, actuator and
  generalized-coordinate names, and the contract table (:data:`names.TOPICS`,
  :data:`names.SERVICES`).
- :mod:`uvms_msgs_py.frames`: NED/FRD (model) <-> ENU/FLU (ROS) conversions, numpy only.

ROS-side modules (import rclpy and message packages; for node code only):

- :mod:`uvms_msgs_py.qos`: the QoS profiles, as named constants.
- :mod:`uvms_msgs_py.convert`: numpy <-> message conversions.
- :mod:`uvms_msgs_py.diagnostics`, :mod:`uvms_msgs_py.faults`: node building blocks.
- :mod:`uvms_msgs_py.paths`: resolution of installed config files (ament index).
- :mod:`uvms_msgs_py.env`: process environment defaults (localhost-only discovery).

This ``__init__`` imports nothing, so ``import uvms_msgs_py.frames`` stays ROS-free.
"""

__version__ = '0.1.0'
