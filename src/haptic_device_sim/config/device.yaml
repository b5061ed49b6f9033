# Parameters of the simulated device (node haptic_device, executable device_node).
# Defaults and their sources: the package README (src/haptic_device_sim/README.md).
# Values of the setup (rate, clock, start) are under /**, so that a later -p override or a lab
# file (share/hil_bridge/config/lab/) wins over them; the node's own values under haptic_device.
/**:
  ros__parameters:
    sample_rate: 1000.0              # [Hz], 50..10000; thesis experiments: 1000, 800, 500, 200
    clock_mode: lockstep             # lockstep | realtime (read-only)
    autostart: false                 # else call ~/start (std_srvs/Trigger) once the graph is up
haptic_device:
  ros__parameters:
    command_timeout: 1.0             # [s] wall clock; a missing lockstep command is a fault
    command_delay_steps: 0           # [samples] transport delay of the torque command
    substeps: 1                      # RK4 substeps per sample
    initial_position: [0.0, 1.5707963267948966]   # [rad]; tool at (0.2207, 0.1603) m
    initial_velocity: [0.0, 0.0]     # [rad/s]
    seed: 0                          # sensor noise
    motor:
      dac_bits: 12                   # DS2101 D/A over [-limit, +limit] (thesis 4.4.1)
      bandwidth_hz: [200.0, 200.0]   # [Hz] first-order torque loop
    friction:
      viscous: [0.05, 0.005]         # [Nm s/rad]
      coulomb: [0.2, 0.03]           # [Nm]
    resolver:
      counts_per_rev: [614400, 409600]   # thesis 4.2.3
    force_sensor:
      gain_v_per_lb: [0.0165, 0.0183]    # [V/lbf] thesis 5.2
      zero_load_v: [0.0903, 0.0902]      # [V] thesis Table 5.1
      noise_std_v: 0.001                 # [V]
      adc_bits: 16                       # DS2002 (thesis 4.4.1)
      adc_full_scale_v: 5.0              # [V], range +-5 V
    operator:
      m_h: 1.0                       # [kg]
      b_h: 10.0                      # [N s/m]
      k_h: 300.0                     # [N/m]
      grip: true
      profile: hold                  # hold | waypoints | sinusoid | follow
      speed: 0.05                    # [m/s] along waypoints
      sinusoid_amplitude: 0.02       # [m]
      sinusoid_frequency: 0.5        # [Hz]
      sinusoid_direction: [1.0, 0.0]
