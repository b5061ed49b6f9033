# Parameters of the admittance controller (node admittance_controller, executable admittance_node).
#   ros2 run haptic_controllers admittance_node --ros-args --params-file admittance.yaml
# The defaults are the declaration's (haptic_controllers/params.py; table in the package README,
# "Admittance controller"): the baseline of Keemink et al. 2018 (Table 1), every option off. This
# file sets only what differs from them, each value saying why on its line; today nothing does.
# /**/admittance_controller: applies in any namespace (-r __ns:=/arm1).
/**/admittance_controller:
  ros__parameters: {}
