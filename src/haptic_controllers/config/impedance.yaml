# Parameters of the impedance controller (node impedance_controller, executable impedance_node).
#   ros2 run haptic_controllers impedance_node --ros-args --params-file impedance.yaml
# Every parameter can be changed at runtime; a refused value keeps the previous one. Defaults,
# ranges and units: the declaration (haptic_controllers/params.py; table in the package README).
# This file sets only what differs from them, each value saying why on its line.
# /**/impedance_controller: applies in any namespace (-r __ns:=/arm1).
/**/impedance_controller:
  ros__parameters:
    # The node's defaults are no friction estimate ([0, 0]); this setup compensates the simulated
    # rig's friction (haptic_device friction.viscous and friction.coulomb).
    viscous_friction: [0.05, 0.005]  # viscous friction estimate [N m s/rad] (the simulated rig's)
    coulomb_friction: [0.2, 0.03]    # Coulomb friction estimate [N m] (the simulated rig's)
