# workstation (ros2 run hil_bridge workstation --ros-args --params-file workstation_realtime.yaml):
# a realtime session with the simulated device at 1 kHz, open-loop impedance on the two springs
# (virtual_env README), the simulated hand moving along x about the springs' working point.
# Each node's section is merged over its shipped config/<node>.yaml.
/**:
  ros__parameters:
    sample_rate: 1000.0              # [Hz]
    use_sim_time: false              # realtime: every node on the wall clock
workstation:
  ros__parameters:
    device: haptic_device            # haptic_device | udp_rig
    controller: impedance            # impedance | admittance
    recorder: false                  # true: record (recorder section: output bag folder)
haptic_device:
  ros__parameters:
    clock_mode: realtime
    autostart: true                  # start stepping at once (else ~/start)
    command_timeout: 0.01            # [s] newest command older than this: motors zeroed, counted
    initial_position: [0.024188903425862218, 0.6075270660048505]   # [rad]; tool at (0.35, 0.10) m
    operator:
      k_h: 2000.0                    # [N/m] a firm grip, as in the static holds
      b_h: 150.0                     # [N s/m]
      profile: sinusoid
      sinusoid_amplitude: 0.02       # [m]
      sinusoid_frequency: 0.5        # [Hz]
      sinusoid_direction: [1.0, 0.0]
virtual_env:
  ros__parameters:
    model: two_spring
    x0: [0.411, 0.0597]              # [m] the springs' block, as in the static holds
    B: 0.0
impedance_controller:
  ros__parameters:
    variant: open_loop
recorder:
  ros__parameters:
    output: workstation_recording    # bag folder to create [path] (must not exist)
