# workstation with the UDP rig (ros2 run hil_bridge workstation --ros-args --params-file
# workstation_udp_rig.yaml): the rig's I/O target steps the loop on its own clock (realtime
# target: use_sim_time false; a lockstep target (`udp_sim_target --mode lockstep`) also publishes
# /clock, then set use_sim_time: true). Open-loop impedance (the controller's default variant) on
# the two springs. Each node's section is merged over its shipped config/<node>.yaml (udp_rig:
# config/udp_rig.yaml) and sets only what differs from that; a value marked "default, shown" is
# the default, written here for the lab to change. Sections are /**/<node>: they apply in any
# namespace (-r __ns:=/arm1).
/**:
  ros__parameters:
    sample_rate: 1000.0              # [Hz] default, shown: the target's rate
    use_sim_time: false              # default, shown: a realtime target (see above)
/**/workstation:
  ros__parameters:
    device: udp_rig                  # this session's device: the rig behind its I/O target
    controller: impedance            # default, shown: impedance | admittance
    recorder: false                  # default, shown: true records (recorder section: output)
/**/udp_rig:
  ros__parameters:
    target_address: 127.0.0.1        # default, shown: the I/O target, change it for a rig
    target_port: 47800               # default, shown: the I/O target's port
    autostart: true                  # register with the target at once (else ~/start)
/**/virtual_env:
  ros__parameters:
    model: two_spring                # the two springs of the static holds
    x0: [0.411, 0.0597]              # [m] the springs' block, as in the static holds
    B: 0.0                           # [N s/m] no damping of the block, as in the static holds
