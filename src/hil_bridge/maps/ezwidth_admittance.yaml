# ez-width of admittance control (Keemink et al. 2018, section 4.3, Figs 6b, 8-12): the hand's
# stiffness k_h x damping b_h at m_h = 1 kg for which the coupled system stays stable. The arm is
# excited along y at the start pose, where its Cartesian inertia (6.8 kg) is above the virtual
# inertia m_v = 2 kg: the inertia reduction of the baseline of Keemink et al. 2018 (Table 1: k_p = 100 N s/m,
# k_i = 2000 N/m). Force-sensor filter and noise off (the paper's ideal sensor); the options of the
# paper's figures are the conditions.
name: ezwidth_admittance
title: ez-width of admittance control (Table 1 baseline and options), arm along y
reference: Keemink et al. 2018, section 4.3 and Figs 6b, 8-12
kind: admittance
controller: admittance
sample_rate: 1000.0
duration: 2.0
settle_s: 0.05
params:
  force_sensor: {filter_order: 0}
  haptic_device:
    friction: {coulomb: [0.0, 0.0]}
    force_sensor: {noise_std_v: 0.0}
    operator: {m_h: 1.0}
excitation: {direction: [0.0, 1.0], v0: 0.01}
grid:
  x: {param: k_h, scale: log, min: 100.0, max: 10000.0, n: 10}
  y: {param: b_h, scale: linear, min: 0.0, max: 60.0, n: 7}
conditions:
  - {label: 'baseline (Table 1)'}
  - label: force filter 1st order 3.2 Hz
    params: {admittance_controller: {filter_order: 1, cutoff_hz: 3.18}}
  - label: phase lead k_a = 0.02 s
    params: {admittance_controller: {k_a: 0.02}}
  - label: feed-forward mu_ff = 4 kg
    params: {admittance_controller: {mu_ff: [4.0, 4.0]}}
  - label: post-sensor compensation mu_c = 0.5 kg
    params: {admittance_controller: {mu_c: [0.5, 0.5], tau_c: 0.1}}
short: {x: 3, y: 2, duration: 1.0, conditions: [0]}
demo: {x: 3, y: 2, duration: 1.5, conditions: [0]}
