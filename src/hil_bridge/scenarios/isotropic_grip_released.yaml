# The force loops with the grip released, through the ROS graph (docs/isotropic_force.md, "Grip
# released"): the device's operator lets go of the handle (haptic_device operator.grip false), the
# device publishes it on `grip` (haptic_msgs/Grip, as a handle switch would) and the impedance
# controller's force loops command zero while released. The desired force is the metric's
# multisine (0.4 N per line, odd bins to 29.5 Hz, 2 s periods, direction [1, 1]); centre pose
# q = (0, pi/2), the 20 Hz force filter, Coulomb friction on, the study's designs (gains as in
# isotropic_metric). Without the switch each loop would drive the free tool with its full gain on
# the desired force. `haptic_experiment isotropic graph` runs it and compares every sample with
# the ROS-free route (isotropic_study.metric_runs with the grip switch).
name: isotropic_grip_released
title: Force loops with the grip released (through the graph)
reference: Lee et al. 2004, section 3.1
controller: impedance
sample_rate: 1000.0
params:
  virtual_env: {model: multisine, multisine_period_samples: 2000,
                multisine_bins: [1, 3, 5, 7, 9, 11, 13, 15, 17, 19, 21, 23, 25, 27, 29, 31, 33,
                                 35, 37, 39, 41, 43, 45, 47, 49, 51, 53, 55, 57, 59],
                multisine_amplitude: 0.4, multisine_corner_hz: 0.0, multisine_seed: 2,
                multisine_direction: [1.0, 1.0]}
  impedance_controller: {force_loop_lowpass_hz: 150.0, force_loop_lowpass_order: 1,
                         isotropic_model_file: isotropic_models.yaml}
  haptic_device:
    operator: {grip: false}
operator:
  profile: hold
  points: [[0.2207, 0.1603]]
  hold_s: 16.0
settle_s: 8.0
theory: ve_wrench
report: motion
isotropic: {skip_periods: 4, kind: grip_released}
short: {sweep: [0], duration: 1.0}
sweep:
  - {label: 'MIMO released', pose: [0.0, 1.5707963267948966], experiment: 0,
     law: isotropic_force,
     params: {impedance_controller: {variant: isotropic_force, force_loop_gain: 7.18,
                                     force_loop_lag_zero_hz: 14.0, force_loop_lag_pole_hz: 2.0}}}
  - {label: 'SISO released', pose: [0.0, 1.5707963267948966], experiment: 0, law: siso_force,
     params: {impedance_controller: {variant: siso_force, siso_gains: [10.25, 43.65],
                                     force_loop_lag_zero_hz: 14.0, force_loop_lag_pole_hz: 2.0}}}
  - {label: 'force_feedback released', pose: [0.0, 1.5707963267948966], experiment: 0,
     law: force_feedback,
     params: {impedance_controller: {variant: force_feedback, K_F: 4.75}}}
