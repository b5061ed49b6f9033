# Z-width of force-feedback impedance control (Bouri 2024: Z_d + (I + K_F)^-1 Z_h): the wall map
# of zwidth_open_loop with tau = J^T (F_e + K_F (F_e - F_meas)), K_F = 1. The linear boundary
# drawn is the open loop's (the sampled-data model has no force sensor): the map shows how far
# force feedback moves the Z-width from it.
name: zwidth_force_feedback
title: Z-width of force-feedback impedance control (K_F = 1), wall along x
reference: Bouri 2024 (force feedback, K-B plot); Colgate and Schenkel 1997
kind: wall
controller: impedance
sample_rate: 1000.0
duration: 1.5
settle_s: 0.05
params:
  impedance_controller: {variant: force_feedback, K_F: 1.0}
  haptic_device:
    friction: {coulomb: [0.0, 0.0]}
    force_sensor: {noise_std_v: 0.0}
excitation: {normal: [-1.0, 0.0], push_n: 10.0, v0: 0.01}
grid:
  x: {param: K, scale: log, min: 100.0, max: 100000.0, n: 20}
  y: {param: B, scale: linear, min: 0.0, max: 42.0, n: 15}
refine: 0
conditions:
  - {label: 'hand holding, 1000 S/s'}
  - label: hand released, Coulomb friction
    params:
      haptic_device:
        operator: {grip: false}
        friction: {coulomb: [0.2, 0.03]}
short: {x: 4, y: 2, duration: 0.8, conditions: [0]}
demo: {x: 8, y: 4, duration: 1.0, conditions: [0]}
