# Sampling rate (Wen's thesis, section 5.4.4, Table 5.4, Figs 5.19-5.23): the model-based M-B-K run
# at 1000, 800, 500 and 200 S/s. Every node runs at the rate; the force sensor's and the
# controller's 20 Hz Butterworth filters are redesigned for it (coefficients against Table 5.4 in
# the report). Error: measured force against -(M a + B v + K (x - x0)) at the tool, and the
# thesis-style and magnitude errors (docs/chapter5.md). The law is the thesis' (no friction
# compensation); 'project law' adds the project's friction compensation.
name: sampling_rate
title: Sampling rate 1000 / 800 / 500 / 200 S/s, model-based impedance
reference: Wen's thesis Table 5.4 and Fig 5.23
controller: impedance
sample_rate: 1000.0
params:
  virtual_env: {model: mbk, M: 2.0, B: 40.0, K: 200.0}
  # the thesis' law (eqs 3.11, 3.17-3.20): no friction compensation
  impedance_controller: {variant: model_based, viscous_friction: [0.0, 0.0],
                         coulomb_friction: [0.0, 0.0],
                         acceleration_cutoff_hz: 20.0}
  force_sensor: {cutoff_hz: 20.0, filter_order: 2}
  haptic_device:
    operator: {k_h: 1000.0, b_h: 20.0}
operator:
  profile: sinusoid
  amplitude: 0.03
  frequency_hz: 1.0
  direction: [1.0, 0.0]
duration: 2.0
settle_s: 0.3
theory: mbk
sweep:
  - {label: 1000 S/s, sample_rate: 1000.0}
  - {label: 800 S/s, sample_rate: 800.0}
  - {label: 500 S/s, sample_rate: 500.0}
  - {label: 200 S/s, sample_rate: 200.0}
  - {label: 1000 S/s project law, sample_rate: 1000.0, params: {impedance_controller: {viscous_friction: [0.05, 0.005], coulomb_friction: [0.2, 0.03]}}}
  - {label: 200 S/s project law, sample_rate: 200.0, params: {impedance_controller: {viscous_friction: [0.05, 0.005], coulomb_friction: [0.2, 0.03]}}}
report: rates
short: {duration: 0.6, settle_s: 0.2, sweep: [0, 3]}
demo: {duration: 1.5}
