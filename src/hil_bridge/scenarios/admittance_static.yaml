# The static two-spring holds of static_holds.yaml under admittance control (Keemink et al. 2018): the
# measured force drives the virtual_env's two-spring object, whose motion the velocity loop
# tracks. Same points and measures, for a side-by-side table with the impedance holds. The hand is
# softer than in static_holds (800 N/m): with 2000 N/m the coupled hand and admittance loop rings
# and diverges within a few holds. Expect the measured force below the VE force at the tool: the
# PI velocity loop holds the hand's force F only with a position lag |x_tool - x_object| = F / k_i
# (k_i = 2000 N/m), and the springs are evaluated at the object, the theory at the tool.
name: admittance_static
title: Static two-spring holds, admittance control
reference: Wen's thesis Table 5.2 (admittance counterpart)
controller: admittance
sample_rate: 1000.0
params:
  virtual_env: {model: two_spring, x0: [0.411, 0.0597], B: 40.0}
  admittance_controller: {virtual_dynamics_source: virtual_env}
  haptic_device:
    operator: {k_h: 800.0, b_h: 120.0}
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
