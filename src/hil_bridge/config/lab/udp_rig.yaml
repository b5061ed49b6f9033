# Lab setup: a rig behind its real-time I/O target over UDP (udp_rig_node replaces device_node;
# udp_sim_target stands in for the target on loopback; docs/lab.md). A lockstep target: udp_rig
# publishes /clock with the target's sample time, every other node runs on it. Load it after each
# node's own file, for every node of the graph:
#   ... --ros-args --params-file <node's config>.yaml --params-file <this file>
# Values under /** are the setup's, so a -p given after it wins (-p autostart:=false). A value
# marked "default, shown" is the default, written here for the lab to change.
/**:
  ros__parameters:
    sample_rate: 1000.0          # [Hz] default, shown: the target's rate, for every node
    autostart: true              # udp_rig says hello to the target and starts at once
    use_sim_time: true           # the target's time, on /clock
/**/udp_rig:
  ros__parameters:
    use_sim_time: false          # udp_rig owns the clock (after /** in this file: it wins)
    target_address: 127.0.0.1    # default, shown: the I/O target, change it for a rig
    target_port: 47800           # default, shown: the I/O target's port
