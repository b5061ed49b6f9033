# workstation (ros2 run hil_bridge workstation --ros-args --params-file workstation_realtime.yaml):
# a realtime session with the simulated device at 1 kHz, open-loop impedance (the controller's
# default variant) on the two springs (virtual_env README), the simulated hand moving 0.02 m at
# 0.5 Hz along x (the device's default sinusoid) about the springs' working point.
# Each node's section is merged over its shipped config/<node>.yaml and sets only what differs
# from that; a value marked "default, shown" is the default, written here for the lab to change.
# Sections are /**/<node>: they apply in any namespace (-r __ns:=/arm1).
/**:
  ros__parameters:
    sample_rate: 1000.0              # [Hz] default, shown: the rate of every node
    use_sim_time: false              # default, shown: realtime, every node on the wall clock
/**/workstation:
  ros__parameters:
    device: haptic_device            # default, shown: haptic_device | udp_rig
    controller: impedance            # default, shown: impedance | admittance
    recorder: false                  # default, shown: true records (recorder section: output)
    realtime_priority: 0             # default, shown: SCHED_FIFO 1-99 (e.g. 80 with an rtprio limit)
    cpu_latency_us: -1               # default, shown: 0 keeps idle CPUs polling (/dev/cpu_dma_latency)
/**/haptic_device:
  ros__parameters:
    clock_mode: realtime             # this session runs on the wall clock
    autostart: true                  # start stepping at once (else ~/start)
    command_timeout: 0.01            # [s] newest command older than this: motors zeroed, counted
    initial_position: [0.024188903425862218, 0.6075270660048505]   # [rad]; tool at (0.35, 0.10) m
    operator:
      k_h: 2000.0                    # [N/m] a firm grip, as in the static holds
      b_h: 150.0                     # [N s/m] the damping of that grip, as in the static holds
      profile: sinusoid              # the hand moves about the working point
/**/virtual_env:
  ros__parameters:
    model: two_spring                # the two springs of the static holds
    x0: [0.411, 0.0597]              # [m] the springs' block, as in the static holds
    B: 0.0                           # [N s/m] no damping of the block, as in the static holds
/**/recorder:
  ros__parameters:
    output: workstation_recording    # bag folder to create [path] (must not exist)
