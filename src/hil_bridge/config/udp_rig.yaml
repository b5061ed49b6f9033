# udp_rig: the graph's side of a rig's real-time I/O target (hil_bridge README, "UDP frame").
# The conversion parameters are those of the device (haptic_device) and of the thesis' boards.
/**:                                 # the setup's values: a later -p override wins
  ros__parameters:
    sample_rate: 1000.0              # [Hz], the target's rate (reports only)
    autostart: false                 # else ~/start (std_srvs/Trigger)
udp_rig:
  ros__parameters:
    target_address: 127.0.0.1        # I/O target
    target_port: 47800
    local_address: ''                # '' = the address of the route to the target; 0.0.0.0 = all
    local_port: 47801                # 0 = any free port
    auth_key_file: ''                # shared key (mode 600): protocol version 2, HMAC-SHA256
    target_timeout: 0.5              # [s] of silence after which the loop stops safely
    status_period_samples: 100       # /udp_rig/status every so many samples
    motor:
      dac_bits: 12                   # DS2101
    resolver:
      counts_per_rev: [614400, 409600]   # thesis 4.2.3
      counter_bits: 24               # DS3001 encoder counters, wrap around
    force_sensor:
      adc_bits: 16                   # DS2002
      adc_full_scale_v: 5.0          # [V], +-
