# workstation with the UDP rig (ros2 run hil_bridge workstation --ros-args --params-file
# workstation_udp_rig.yaml): the rig's I/O target steps the loop on its own clock (realtime
# target: use_sim_time false; a lockstep target (`udp_sim_target --mode lockstep`) also publishes
# /clock, then set use_sim_time: true). Open-loop impedance on the two springs. Each node's
# section is merged over its shipped config/<node>.yaml (udp_rig: config/udp_rig.yaml).
/**:
  ros__parameters:
    sample_rate: 1000.0              # [Hz], the target's rate
    use_sim_time: false
workstation:
  ros__parameters:
    device: udp_rig
    controller: impedance
    recorder: false
udp_rig:
  ros__parameters:
    target_address: 127.0.0.1        # the I/O target
    target_port: 47800
    local_port: 47801
    autostart: true                  # register with the target at once (else ~/start)
    target_timeout: 0.5              # [s] of silence: loop stopped, amplifiers disabled
virtual_env:
  ros__parameters:
    model: two_spring
    x0: [0.411, 0.0597]
    B: 0.0
impedance_controller:
  ros__parameters:
    variant: open_loop
