# Effect of noise (thesis 001, section 5.4.2, Figs 5.9-5.13): model-based closed-loop impedance on
# the M-B-K environment, with the 20 Hz Butterworth filters on the force sensor and on the
# acceleration estimate, and without them (force filter off; acceleration filter opened to
# 0.45 fs, the widest the controller accepts). Reported: range of the acceleration estimate and
# calculated torques against the motor limits (saturation counts), force error.
name: noise_filter
title: Noise, with and without the Butterworth filters, model-based impedance
reference: thesis 001 Figs 5.9-5.13
controller: impedance
sample_rate: 1000.0
params:
  virtual_env: {model: mbk, M: 2.0, B: 40.0, K: 200.0}
  impedance_controller: {variant: model_based}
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
      impedance_controller: {acceleration_cutoff_hz: 20.0, acceleration_filter_order: 2}
  - label: unfiltered
    params:
      force_sensor: {filter_order: 0}
      impedance_controller: {acceleration_cutoff_hz: 450.0, acceleration_filter_order: 1}
report: noise
short: {duration: 0.6, settle_s: 0.2}
demo: {duration: 1.5}
