# Lab setup: the simulated device on the wall clock, starting at once (docs/lab.md).
# Load it after each node's own file, for every node of the graph:
#   ... --ros-args --params-file <node's config>.yaml --params-file <this file>
# Everything here is under /** (the setup, not one node), so a -p given after it wins:
#   -p autostart:=false, -p sample_rate:=500.0
# A value marked "default, shown" is the nodes' default, written here because it is what the
# setup is.
/**:
  ros__parameters:
    sample_rate: 1000.0          # [Hz] default, shown: the setup's rate, for every node
    clock_mode: realtime         # haptic_device steps on the wall clock, no /clock
    autostart: true              # the loop starts as soon as the device is up
    use_sim_time: false          # default, shown: realtime, every node on the wall clock
