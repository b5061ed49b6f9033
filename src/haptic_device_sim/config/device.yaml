# Parameters of the simulated device (node haptic_device, executable device_node).
#   ros2 run haptic_device_sim device_node --ros-args --params-file device.yaml
# The defaults are the declaration's (haptic_device_sim/params.py; table and sources in the
# package README): the thesis' rig, 1 kHz lockstep, waiting for ~/start. This file sets only what
# differs from them, each value saying why on its line; today nothing does. The setup's values
# (rate, clock, start) belong to a lab file (share/hil_bridge/config/lab/, under /**), loaded after
# this one. The section is /**/haptic_device so that it applies in any namespace
# (-r __ns:=/arm1); a bare haptic_device: would apply to the node in no namespace only.
/**/haptic_device:
  ros__parameters: {}
