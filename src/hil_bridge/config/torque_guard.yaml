# torque_guard: last check before the motors (Wen's thesis, section 4.7).
/**:                                    # the setup's rate: a later -p sample_rate:=... wins
  ros__parameters:
    sample_rate: 1000.0                 # [Hz]
torque_guard:
  ros__parameters:
    joint_names: [joint1, joint2]       # read-only
    watchdog_timeout_samples: 10        # [samples of /joint_states] without a valid command
