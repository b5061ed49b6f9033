# Effect of noise (Wen's thesis, section 5.4.2, Figs 5.9-5.13): model-based closed-loop impedance on
# the M-B-K environment, with the 20 Hz Butterworth filters on the force sensor and on the
# acceleration the law uses (the VE's desired acceleration), and without them. Reported: range
# of the acceleration the law asks for, calculated torques against the motor limits (saturation
# counts), force error; at the simulated sensor's noise (2 mV) and at ten times it. The law is the
# thesis' (no friction compensation); 'project law' adds the project's friction compensation.
name: noise_filter
title: Noise, with and without the Butterworth filters, model-based impedance
reference: Wen's thesis Figs 5.9-5.13
controller: impedance
sample_rate: 1000.0
params:
  virtual_env: {model: mbk, M: 2.0, B: 40.0, K: 200.0}
  # the thesis' law (eqs 3.11, 3.17-3.20): no friction compensation
  impedance_controller: {variant: model_based, viscous_friction: [0.0, 0.0],
                         coulomb_friction: [0.0, 0.0]}
  haptic_device:
    operator: {k_h: 1000.0, b_h: 20.0}
    force_sensor: {noise_std_v: 0.002}
operator:
  profile: sinusoid
  amplitude: 0.03
  frequency_hz: 1.0
  direction: [1.0, 0.0]
duration: 2.0
settle_s: 0.3
theory: mbk
sweep:
  - label: filtered 20 Hz
    params:
      force_sensor: {filter_order: 2, cutoff_hz: 20.0}
      impedance_controller: {desired_acceleration_cutoff_hz: 20.0}
  - label: unfiltered
    params:
      force_sensor: {filter_order: 0}
      impedance_controller: {desired_acceleration_cutoff_hz: 0.0}
  - label: filtered, noise x10
    params:
      force_sensor: {filter_order: 2, cutoff_hz: 20.0}
      impedance_controller: {desired_acceleration_cutoff_hz: 20.0}
      haptic_device: {force_sensor: {noise_std_v: 0.02}}
  - label: unfiltered, noise x10
    params:
      force_sensor: {filter_order: 0}
      impedance_controller: {desired_acceleration_cutoff_hz: 0.0}
      haptic_device: {force_sensor: {noise_std_v: 0.02}}
  - label: filtered 20 Hz, project law
    params:
      force_sensor: {filter_order: 2, cutoff_hz: 20.0}
      impedance_controller: {desired_acceleration_cutoff_hz: 20.0, viscous_friction: [0.05, 0.005],
                             coulomb_friction: [0.2, 0.03]}
report: noise
short: {duration: 0.6, settle_s: 0.2, sweep: [0, 1]}
demo: {duration: 1.5}
