"""Generic ROS 2 and timing helpers shared by every package of the haptic workstation.

Modules: :mod:`ros_util` (stamps, parameter descriptors, params files, node start-up),
:mod:`timing` (exact-stamp synchronisation, sample-rate bounds), :mod:`isolation` (private
contexts and leased ROS domains), :mod:`shared_clock` and :mod:`lockstep` (in-process lockstep
graphs, the lockstep-device protocol), :mod:`testing` (node harness, node processes),
:mod:`linalg` (damped Jacobian inverse), :mod:`filters` (the one Butterworth low-pass, per-sample,
of the force sensor and the controllers), :mod:`joints` (JointState values by joint name).
None of them imports the simulator, a controller or Pinocchio.
"""
