# The isotropic bandwidth through the ROS graph (Lee et al. 2004, section 3.1): the VE's multisine
# model injects the desired force F_d (0.4 N per line, odd bins to 29.5 Hz, 2 s periods, 8 periods
# of which 4 are transients), two runs per loop with the directions [1, 1] and [1, -1];
# T = F(jw) F_d(jw)^-1 on /force_sensor/wrench and on the true interaction force of
# /device/ground_truth, the bandwidth where sigma_max(T - I) stays below 1 - 1/sqrt(2).
# Centre pose q = (0, pi/2), the 20 Hz force filter, Coulomb friction on. The MIMO loop
# (isotropic_force) needs the identified models: `haptic_experiment isotropic graph` sets
# impedance_controller.isotropic_model_file to the file its identification wrote; gains are the
# study's designs (docs/isotropic_force.md).
name: isotropic_metric
title: Isotropic bandwidth, MIMO and SISO force loops (through the graph)
reference: Lee et al. 2004, section 3.1 and Fig 16
controller: impedance
sample_rate: 1000.0
params:
  virtual_env: {model: multisine, multisine_period_samples: 2000,
                multisine_bins: [1, 3, 5, 7, 9, 11, 13, 15, 17, 19, 21, 23, 25, 27, 29, 31, 33,
                                 35, 37, 39, 41, 43, 45, 47, 49, 51, 53, 55, 57, 59],
                multisine_amplitude: 0.4, multisine_corner_hz: 0.0, multisine_seed: 2}
  impedance_controller: {force_loop_lowpass_hz: 150.0, force_loop_lowpass_order: 1,
                         isotropic_model_file: isotropic_models.yaml}
operator:
  profile: hold
  points: [[0.2207, 0.1603]]
  hold_s: 16.0
settle_s: 8.0
theory: ve_wrench
report: motion
isotropic: {skip_periods: 4, kind: metric}
short: {sweep: [0], duration: 1.0}
sweep:
  - {label: 'MIMO d=[1, 1]', pose: [0.0, 1.5707963267948966], experiment: 0, law: isotropic_force,
     params: {virtual_env: {multisine_direction: [1.0, 1.0]},
              impedance_controller: &mimo {variant: isotropic_force, force_loop_gain: 7.18,
                                           force_loop_lag_zero_hz: 14.0,
                                           force_loop_lag_pole_hz: 2.0}}}
  - {label: 'MIMO d=[1, -1]', pose: [0.0, 1.5707963267948966], experiment: 1,
     law: isotropic_force,
     params: {virtual_env: {multisine_direction: [1.0, -1.0]}, impedance_controller: *mimo}}
  - {label: 'SISO d=[1, 1]', pose: [0.0, 1.5707963267948966], experiment: 0, law: siso_force,
     params: {virtual_env: {multisine_direction: [1.0, 1.0]},
              impedance_controller: &siso {variant: siso_force, siso_gains: [10.25, 43.65],
                                           force_loop_lag_zero_hz: 14.0,
                                           force_loop_lag_pole_hz: 2.0}}}
  - {label: 'SISO d=[1, -1]', pose: [0.0, 1.5707963267948966], experiment: 1, law: siso_force,
     params: {virtual_env: {multisine_direction: [1.0, -1.0]}, impedance_controller: *siso}}
