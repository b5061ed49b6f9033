# Static two-spring holds under open-loop impedance control (Wen's thesis, section 5.3.2).
# The operator's hand holds the handle at each point in turn; the hand aims beyond the point by
# F_e / k_h so that the tool settles on it. The first 8 points are those of Table 5.2; the VE's
# start point (0.411, 0.0597) m is the one that best reproduces Table 5.2's theoretical magnitudes
# (virtual_env README). Error per point as in Table 5.2: | |F_meas| - |F_VE| | / |F_VE|.
name: static_holds
title: Static two-spring holds, open-loop impedance
reference: Wen's thesis Table 5.2 and Figs 5.5-5.7
controller: impedance
sample_rate: 1000.0
params:
  virtual_env: {model: two_spring, x0: [0.411, 0.0597], B: 0.0}
  impedance_controller: {variant: open_loop}
  haptic_device:
    operator: {k_h: 2000.0, b_h: 150.0}
operator:
  profile: hold
  compensate: true
  hold_s: 1.0
  points:
    - [0.3624, 0.07919]
    - [0.353, 0.09599]
    - [0.343, 0.1046]
    - [0.3443, 0.1167]
    - [0.3379, 0.1186]
    - [0.3504, 0.09359]
    - [0.3608, 0.1089]
    - [0.3528, 0.1286]
    - [0.3400, 0.0750]
    - [0.3300, 0.1300]
theory: ve_wrench
settle_s: 0.5
report: holds
short: {points: 2, hold_s: 0.6}
demo: {hold_s: 1.0}
