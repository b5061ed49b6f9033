# Z-width of open-loop impedance control (Bouri 2024, K-B plot after Colgate and Brown 1994;
# Colgate and Schenkel 1997): the virtual wall along x through the start pose, wall stiffness K
# x wall damping B. The tool starts in equilibrium push_n / K deep in the wall, pushed in by an
# operator force of push_n newtons, and is kicked into it by v0. Condition 0 is the one closest
# to the linear sampled-data model (hand holding, no Coulomb friction, no sensor noise, 1 kHz, no
# delay); the others change one thing each, as in Colgate and Brown's experiments.
name: zwidth_open_loop
title: Z-width of open-loop impedance control, wall along x at the start pose
reference: Bouri 2024 (K-B plot, Colgate and Brown 1994); Colgate and Schenkel 1997
kind: wall
controller: impedance
sample_rate: 1000.0
duration: 1.5
settle_s: 0.05
params:
  impedance_controller: {variant: open_loop}
  haptic_device:
    friction: {coulomb: [0.0, 0.0]}
    force_sensor: {noise_std_v: 0.0}
excitation: {normal: [-1.0, 0.0], push_n: 10.0, v0: 0.01}
grid:
  x: {param: K, scale: log, min: 100.0, max: 100000.0, n: 20}
  y: {param: B, scale: linear, min: 0.0, max: 42.0, n: 15}
refine: 4
conditions:
  - {label: 'linear: hand holding, 1000 S/s'}
  - {label: 500 S/s, sample_rate: 500.0}
  - {label: 200 S/s, sample_rate: 200.0}
  - label: delay 1 sample
    params: {haptic_device: {command_delay_steps: 1}}
  - label: delay 2 samples
    params: {haptic_device: {command_delay_steps: 2}}
  - label: resolver 16 x coarser
    params: {haptic_device: {resolver: {counts_per_rev: [38400, 25600]}}}
  - label: filtered velocity 30 Hz
    params: {virtual_env: {wall_velocity_cutoff_hz: 30.0}}
  - label: hand released, Coulomb friction
    params:
      haptic_device:
        operator: {grip: false}
        friction: {coulomb: [0.2, 0.03]}
short: {x: 5, y: 2, duration: 0.8, conditions: [0], refine: 0}
demo: {x: 5, y: 2, duration: 1.0, conditions: [0], refine: 0}
