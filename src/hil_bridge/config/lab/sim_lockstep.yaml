# Lab setup: the simulated device in lockstep (deterministic, as the experiments run; docs/lab.md).
# The device publishes /clock and waits for the torque command of each sample; every other node
# runs on that clock. Load it after each node's own file, for every node of the graph:
#   ... --ros-args --params-file <node's config>.yaml --params-file <this file>
# Values under /** are the setup's, so a -p given after it wins (-p autostart:=false). A value
# marked "default, shown" is the nodes' default, written here because it is what the setup is.
/**:
  ros__parameters:
    sample_rate: 1000.0          # [Hz] default, shown: the setup's rate, for every node
    clock_mode: lockstep         # default, shown: what this setup is
    autostart: true              # starts once the device's topics are matched
    use_sim_time: true           # the device's /clock
/**/haptic_device:
  ros__parameters:
    use_sim_time: false          # the device owns the clock (after /** in this file: it wins)
