# Why the M-B sweep's error does (not) depend on B (Wen, thesis, section 5.4.3, Table 5.3):
# model-based impedance at K = 200 N/m, M = 2 kg. (1) The rendered impedance over frequency,
# simulated (fundamentals of the interaction force and the tool motion along x) against the
# linear model F = -Z_d X / [1 + (M / Lambda - 1)(1 - H)] of hil_bridge.workbench.rendered_impedance, for
# the thesis' law (no friction compensation; the residual friction enters the model as the
# damping it amounts to) and the project's law (friction compensated), hand 1 cm at 1-8 Hz.
# (2) The additive error levels at which the error falls with B as in Table 5.3: the rig's joint
# friction x0, x2, x4 (thesis law), and the sensor noise x30 without friction, at B = 16 and 32;
# friction x2 at 0.5 Hz.
name: mb_mechanism
title: Mechanism of the M-B sweep error, model-based impedance
reference: Wen, thesis, Table 5.3 (the mechanism behind it)
controller: impedance
sample_rate: 1000.0
params:
  virtual_env: {model: mbk, K: 200.0, M: 2.0, B: 30.0}
  # the thesis' law: no friction compensation
  impedance_controller: {variant: model_based, viscous_friction: [0.0, 0.0],
                         coulomb_friction: [0.0, 0.0]}
  haptic_device:
    operator: {k_h: 1000.0, b_h: 20.0}
operator:
  profile: sinusoid
  amplitude: 0.03
  frequency_hz: 1.0
  direction: [1.0, 0.0]
duration: 1.5
settle_s: 0.3
theory: mbk
report: mechanism
short: {duration: 0.6, settle_s: 0.2, sweep: [8, 13]}
sweep:
  # (1) rendered impedance over frequency, 2.5 s (2 s analysed: whole periods at 1-8 Hz)
  - {label: 'thesis law 1 Hz', duration: 2.5, operator: {amplitude: 0.01, frequency_hz: 1.0}}
  - {label: 'thesis law 2 Hz', duration: 2.5, operator: {amplitude: 0.01, frequency_hz: 2.0}}
  - {label: 'thesis law 4 Hz', duration: 2.5, operator: {amplitude: 0.01, frequency_hz: 4.0}}
  - {label: 'thesis law 8 Hz', duration: 2.5, operator: {amplitude: 0.01, frequency_hz: 8.0}}
  - {label: 'project law 1 Hz', duration: 2.5, operator: {amplitude: 0.01, frequency_hz: 1.0}, params: {impedance_controller: &comp {viscous_friction: [0.05, 0.005], coulomb_friction: [0.2, 0.03]}}}
  - {label: 'project law 2 Hz', duration: 2.5, operator: {amplitude: 0.01, frequency_hz: 2.0}, params: {impedance_controller: *comp}}
  - {label: 'project law 4 Hz', duration: 2.5, operator: {amplitude: 0.01, frequency_hz: 4.0}, params: {impedance_controller: *comp}}
  - {label: 'project law 8 Hz', duration: 2.5, operator: {amplitude: 0.01, frequency_hz: 8.0}, params: {impedance_controller: *comp}}
  # (2) additive error levels, thesis law, the scenario's motion (3 cm, 1 Hz)
  - {label: 'B=16 friction x0', params: {virtual_env: {B: 16.0}, haptic_device: {friction: &f0 {viscous: [0.0, 0.0], coulomb: [0.0, 0.0]}}}}
  - {label: 'B=32 friction x0', params: {virtual_env: {B: 32.0}, haptic_device: {friction: *f0}}}
  - {label: 'B=16 friction x2', params: {virtual_env: {B: 16.0}, haptic_device: {friction: &f2 {viscous: [0.1, 0.01], coulomb: [0.4, 0.06]}}}}
  - {label: 'B=32 friction x2', params: {virtual_env: {B: 32.0}, haptic_device: {friction: *f2}}}
  - {label: 'B=16 friction x4', params: {virtual_env: {B: 16.0}, haptic_device: {friction: &f4 {viscous: [0.2, 0.02], coulomb: [0.8, 0.12]}}}}
  - {label: 'B=32 friction x4', params: {virtual_env: {B: 32.0}, haptic_device: {friction: *f4}}}
  - {label: 'B=16 noise x30 friction x0', params: {virtual_env: {B: 16.0}, haptic_device: {friction: *f0, force_sensor: {noise_std_v: 0.03}}}}
  - {label: 'B=32 noise x30 friction x0', params: {virtual_env: {B: 32.0}, haptic_device: {friction: *f0, force_sensor: {noise_std_v: 0.03}}}}
  # the same at half the frequency (0.5 Hz): a smaller filter error (f / f_c), a larger friction
  # damping (4 F_c / (pi V) at half the velocity)
  - {label: 'B=16 friction x2 0.5Hz', duration: 2.3, operator: {frequency_hz: 0.5}, params: {virtual_env: {B: 16.0}, haptic_device: {friction: *f2}}}
  - {label: 'B=32 friction x2 0.5Hz', duration: 2.3, operator: {frequency_hz: 0.5}, params: {virtual_env: {B: 32.0}, haptic_device: {friction: *f2}}}
  # along y, where the arm's Cartesian inertia is 6.8 kg (M / Lambda = 0.29 and 0.59, x: 2.2
  # and 4.4): the thesis gives no direction of motion
  - {label: 'B=16 along y', operator: {direction: [0.0, 1.0]}, params: {virtual_env: {B: 16.0}}}
  - {label: 'B=32 along y', operator: {direction: [0.0, 1.0]}, params: {virtual_env: {B: 32.0}}}
  - {label: 'B=18 along y M=4', operator: {direction: [0.0, 1.0]}, params: {virtual_env: {M: 4.0, B: 18.0}}}
  - {label: 'B=40 along y M=4', operator: {direction: [0.0, 1.0]}, params: {virtual_env: {M: 4.0, B: 40.0}}}
