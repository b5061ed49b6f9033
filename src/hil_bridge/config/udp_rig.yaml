# udp_rig: the graph's side of a rig's real-time I/O target (hil_bridge README, "UDP frame").
#   ros2 run hil_bridge udp_rig_node --ros-args --params-file udp_rig.yaml
# The defaults are the declaration's (hil_bridge/params.py; table in the package README): a target
# on 127.0.0.1:47800 (udp_sim_target), the thesis' boards (DS2101 12-bit D/A, DS3001 24-bit
# counters, DS2002 16-bit A/D over +-5 V) and the device's resolvers and torque limits. This file
# sets only what differs from them, each value saying why on its line; today nothing does. A rig's
# address goes in the lab file (share/hil_bridge/config/lab/udp_rig.yaml), loaded after this one.
# /**/udp_rig: applies in any namespace (-r __ns:=/arm1).
/**/udp_rig:
  ros__parameters: {}
