# Slow motion on the two-spring environment under open-loop impedance (Wen's thesis, Fig 5.8):
# the hand moves the handle slowly through the springs' field along straight segments.
name: slow_motion
title: Slow motion on the two springs, open-loop impedance
reference: Wen's thesis Fig 5.8
controller: impedance
sample_rate: 1000.0
params:
  virtual_env: {model: two_spring, x0: [0.411, 0.0597], B: 0.0}
  impedance_controller: {variant: open_loop}
  haptic_device:
    operator: {k_h: 2000.0, b_h: 150.0}
operator:
  profile: waypoints
  start: [0.3624, 0.07919]
  points: [[0.3450, 0.1100], [0.3550, 0.1250], [0.3624, 0.07919]]
  speed: 0.03
duration: 4.0
settle_s: 0.3
theory: ve_wrench
report: motion
short: {duration: 0.8, settle_s: 0.2}
demo: {duration: 3.0}
