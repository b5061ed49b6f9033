# M-B sweep (Wen's thesis, section 5.4.3, Table 5.3, Figs 5.14-5.18): model-based closed-loop
# impedance, K = 200 N/m, M = 2 and 4 kg, B over the values of Table 5.3 plus the truly critically
# damped B = 2 sqrt(K M) (40 and 56.6 N s/m; the thesis calls B = 30 and 44 critical). The error is
# the force error over the motion, measured force against -(M a + B v + K (x - x0)) at the tool,
# beside the thesis-style error (filtered acceleration estimate) and the magnitude error
# (docs/chapter5.md). The law is the thesis' (eqs 3.11, 3.17-3.20: no friction compensation);
# the runs named 'project law' add the project's friction compensation (the simulated rig's
# friction, exactly). The runs named 'fc=...' sweep the force sensor's filter cut-off (project
# law, B = 30): the error follows sqrt(2) (f / f_c) M / Lambda.
name: mb_sweep
title: M-B sweep at K = 200 N/m, model-based impedance
reference: Wen's thesis Table 5.3 and Fig 5.18
controller: impedance
sample_rate: 1000.0
params:
  virtual_env: {model: mbk, K: 200.0, M: 2.0, B: 40.0}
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
report: mb_sweep
short: {duration: 0.6, settle_s: 0.2, sweep: [14, 0, 23]}
demo: {duration: 1.0, settle_s: 0.3, sweep: [0, 3, 5, 6, 11, 12, 15, 18, 22, 25]}
sweep:
  - {label: 'M=2 B=16', params: {virtual_env: {M: 2.0, B: 16.0}}}   # zeta 0.40
  - {label: 'M=2 B=20', params: {virtual_env: {M: 2.0, B: 20.0}}}   # zeta 0.50
  - {label: 'M=2 B=24', params: {virtual_env: {M: 2.0, B: 24.0}}}   # zeta 0.60
  - {label: 'M=2 B=30', params: {virtual_env: {M: 2.0, B: 30.0}}}   # zeta 0.75
  - {label: 'M=2 B=32', params: {virtual_env: {M: 2.0, B: 32.0}}}   # zeta 0.80
  - {label: 'M=2 B=40', params: {virtual_env: {M: 2.0, B: 40.0}}}   # zeta 1.00
  - {label: 'M=4 B=18', params: {virtual_env: {M: 4.0, B: 18.0}}}   # zeta 0.32
  - {label: 'M=4 B=24', params: {virtual_env: {M: 4.0, B: 24.0}}}   # zeta 0.42
  - {label: 'M=4 B=30', params: {virtual_env: {M: 4.0, B: 30.0}}}   # zeta 0.53
  - {label: 'M=4 B=32', params: {virtual_env: {M: 4.0, B: 32.0}}}   # zeta 0.57
  - {label: 'M=4 B=40', params: {virtual_env: {M: 4.0, B: 40.0}}}   # zeta 0.71
  - {label: 'M=4 B=44', params: {virtual_env: {M: 4.0, B: 44.0}}}   # zeta 0.78
  - {label: 'M=4 B=56.6', params: {virtual_env: {M: 4.0, B: 56.57}}}   # zeta 1.00
  - {label: 'M=4 B=60', params: {virtual_env: {M: 4.0, B: 60.0}}}   # zeta 1.06
  # the project's law: the same, with friction compensation (the simulated rig's friction)
  - {label: 'M=2 B=16 project law', params: {virtual_env: {M: 2.0, B: 16.0}, impedance_controller: &comp {viscous_friction: [0.05, 0.005], coulomb_friction: [0.2, 0.03]}}}
  - {label: 'M=2 B=30 project law', params: {virtual_env: {M: 2.0, B: 30.0}, impedance_controller: *comp}}
  - {label: 'M=2 B=40 project law', params: {virtual_env: {M: 2.0, B: 40.0}, impedance_controller: *comp}}
  - {label: 'M=4 B=18 project law', params: {virtual_env: {M: 4.0, B: 18.0}, impedance_controller: *comp}}
  - {label: 'M=4 B=30 project law', params: {virtual_env: {M: 4.0, B: 30.0}, impedance_controller: *comp}}
  - {label: 'M=4 B=60 project law', params: {virtual_env: {M: 4.0, B: 60.0}, impedance_controller: *comp}}
  # force filter cut-off sweep (project law, B = 30; f_c = 20 Hz is the run above)
  - {label: 'M=2 B=30 fc=10', params: {virtual_env: {M: 2.0, B: 30.0}, impedance_controller: *comp, force_sensor: {cutoff_hz: 10.0}}}
  - {label: 'M=2 B=30 fc=40', params: {virtual_env: {M: 2.0, B: 30.0}, impedance_controller: *comp, force_sensor: {cutoff_hz: 40.0}}}
  - {label: 'M=2 B=30 fc=100', params: {virtual_env: {M: 2.0, B: 30.0}, impedance_controller: *comp, force_sensor: {cutoff_hz: 100.0}}}
  - {label: 'M=4 B=30 fc=10', params: {virtual_env: {M: 4.0, B: 30.0}, impedance_controller: *comp, force_sensor: {cutoff_hz: 10.0}}}
  - {label: 'M=4 B=30 fc=40', params: {virtual_env: {M: 4.0, B: 30.0}, impedance_controller: *comp, force_sensor: {cutoff_hz: 40.0}}}
  - {label: 'M=4 B=30 fc=100', params: {virtual_env: {M: 4.0, B: 30.0}, impedance_controller: *comp, force_sensor: {cutoff_hz: 100.0}}}
