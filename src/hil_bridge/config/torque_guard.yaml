# torque_guard: last check before the motors (Wen's thesis, section 4.7).
#   ros2 run hil_bridge torque_guard_node --ros-args --params-file torque_guard.yaml
# The defaults are the declaration's (hil_bridge/params.py; table in the package README): the
# URDF's joints and torque limits, zero torque after 10 samples without a valid command. This
# file sets only what differs from them, each value saying why on its line; today nothing does.
# /**/torque_guard: applies in any namespace (-r __ns:=/arm1).
/**/torque_guard:
  ros__parameters: {}
