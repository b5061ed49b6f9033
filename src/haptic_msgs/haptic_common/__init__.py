"""Generic ROS 2 and timing helpers shared by every package of the haptic workstation.

Modules: :mod:`ros_util` (stamps, parameter descriptors, params files, node start-up),
:mod:`timing` (exact-stamp synchronisation, sample-rate bounds), :mod:`isolation` (private
contexts and leased ROS domains), :mod:`shared_clock` and :mod:`lockstep` (in-process lockstep
graphs), :mod:`testing` (node harness, node processes), :mod:`linalg` (damped Jacobian inverse).
None of them imports the simulator, a controller or Pinocchio.
"""
