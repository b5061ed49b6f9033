# Identification of the hand and total impedances through the ROS graph (Lee et al. 2004, eqs 9-11):
# the VE's multisine model injects the multisine of eq 9 as F_e, the open-loop controller commands
# it (tau = J^T F_e, so F_cmd = F_e), VE off otherwise. Two experiments per pose with the
# directions [1, 1] and [1, -1] (the columns of an invertible direction matrix), 2 s periods
# (0.5 Hz lines, odd bins to 29.5 Hz), 8 periods of which the first 4 are transients, amplitude
# 0.6 N sqrt(1 + (f / 4 Hz)^2) per line, Coulomb friction off (the identification targets).
# The hand holds still at the start point, the pose's tool position (q = (0.3, 1.1), (0, pi/2),
# (-0.4, 2.1) rad). `haptic_experiment isotropic graph` runs it and fits the models from the bags
# (hil_bridge/workbench/isotropic_graph.py); `haptic_experiment run isotropic_identify` records
# them with the generic motion report only.
name: isotropic_identify
title: Impedance identification by multisine, open loop (through the graph)
reference: Lee et al. 2004, eqs 9-11
controller: impedance
sample_rate: 1000.0
params:
  virtual_env: {model: multisine, multisine_period_samples: 2000,
                multisine_bins: [1, 3, 5, 7, 9, 11, 13, 15, 17, 19, 21, 23, 25, 27, 29, 31, 33,
                                 35, 37, 39, 41, 43, 45, 47, 49, 51, 53, 55, 57, 59],
                multisine_amplitude: 0.6, multisine_corner_hz: 4.0, multisine_seed: 1}
  impedance_controller: {variant: open_loop}
  haptic_device:
    friction: {coulomb: [0.0, 0.0]}
operator:
  profile: hold
  points: [[0.2207, 0.1603]]
  hold_s: 16.0
settle_s: 8.0
theory: ve_wrench
report: motion
isotropic: {skip_periods: 4, kind: identify}
short: {sweep: [2], duration: 1.0}
sweep:
  - {label: 'q=(0.3, 1.1) d=[1, 1]', pose: [0.3, 1.1], experiment: 0,
     operator: {points: [[0.23808849615692984, 0.2231889013273078]]},
     params: {virtual_env: {multisine_direction: [1.0, 1.0]}}}
  - {label: 'q=(0.3, 1.1) d=[1, -1]', pose: [0.3, 1.1], experiment: 1,
     operator: {points: [[0.23808849615692984, 0.2231889013273078]]},
     params: {virtual_env: {multisine_direction: [1.0, -1.0]}}}
  - {label: 'q=(0, pi/2) d=[1, 1]', pose: [0.0, 1.5707963267948966], experiment: 0,
     operator: {points: [[0.2207, 0.1603]]},
     params: {virtual_env: {multisine_direction: [1.0, 1.0]}}}
  - {label: 'q=(0, pi/2) d=[1, -1]', pose: [0.0, 1.5707963267948966], experiment: 1,
     operator: {points: [[0.2207, 0.1603]]},
     params: {virtual_env: {multisine_direction: [1.0, -1.0]}}}
  - {label: 'q=(-0.4, 2.1) d=[1, 1]', pose: [-0.4, 2.1], experiment: 0,
     operator: {points: [[0.18262438894086414, 0.07301924096801153]]},
     params: {virtual_env: {multisine_direction: [1.0, 1.0]}}}
  - {label: 'q=(-0.4, 2.1) d=[1, -1]', pose: [-0.4, 2.1], experiment: 1,
     operator: {points: [[0.18262438894086414, 0.07301924096801153]]},
     params: {virtual_env: {multisine_direction: [1.0, -1.0]}}}
