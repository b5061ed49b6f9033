# Very stiff and very soft environments (Wen's thesis, section 5.4.6, Figs 5.25, 5.26), model-based
# impedance. Stiff: K = 10000 N/m, the hand (k_h = 3000 N/m) aims 0.1 m deep so that the tool goes
# about 0.023 m into it (the thesis saw about 220 N, a motor at its torque limit and vibration):
# saturation counts and stability. Soft:
# K = 0.01 N/m, M = 0.1 kg, B = 0.01 N s/m over a 0.1 m motion (the thesis measured about 0.01 N).
# The law is the thesis' (no friction compensation); 'project law' adds the project's friction
# compensation.
name: extremes
title: Very stiff (K = 10000) and very soft (K = 0.01) environments, model-based impedance
reference: Wen's thesis Figs 5.25 and 5.26
controller: impedance
sample_rate: 1000.0
params:
  # the thesis' law (eqs 3.11, 3.17-3.20): no friction compensation
  impedance_controller: {variant: model_based, viscous_friction: [0.0, 0.0],
                         coulomb_friction: [0.0, 0.0]}
  haptic_device:
    operator: {k_h: 3000.0, b_h: 60.0}
operator:
  profile: sinusoid
  frequency_hz: 0.5
  direction: [1.0, 0.0]
duration: 2.0
settle_s: 0.3
theory: mbk
sweep:
  - label: stiff K=10000
    params:
      virtual_env: {model: mbk, K: 10000.0, M: 2.0, B: 40.0}
    operator: {amplitude: 0.1}
  - label: soft K=0.01
    params:
      virtual_env: {model: mbk, K: 0.01, M: 0.1, B: 0.01}
      haptic_device:
        operator: {k_h: 1000.0, b_h: 20.0}
    operator: {amplitude: 0.05}
  - label: stiff K=10000 project law
    params:
      virtual_env: {model: mbk, K: 10000.0, M: 2.0, B: 40.0}
      impedance_controller: {viscous_friction: [0.05, 0.005], coulomb_friction: [0.2, 0.03]}
    operator: {amplitude: 0.1}
  - label: soft K=0.01 project law
    params:
      virtual_env: {model: mbk, K: 0.01, M: 0.1, B: 0.01}
      impedance_controller: {viscous_friction: [0.05, 0.005], coulomb_friction: [0.2, 0.03]}
      haptic_device:
        operator: {k_h: 1000.0, b_h: 20.0}
    operator: {amplitude: 0.05}
report: extremes
short: {duration: 0.6, settle_s: 0.2, sweep: [0, 1]}
demo: {duration: 1.5}
