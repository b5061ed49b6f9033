# The M-B sweep of mb_sweep.yaml under admittance control (Keemink et al. 2018): the measured force drives
# the virtual_env object (M, B, K) whose motion the velocity loop tracks; same operator and
# metrics, for a side-by-side table with the impedance results.
name: admittance_mb_sweep
title: M-B sweep at K = 200 N/m, admittance control
reference: Wen's thesis Table 5.3 (admittance counterpart)
controller: admittance
sample_rate: 1000.0
params:
  virtual_env: {model: mbk, K: 200.0, M: 2.0, B: 40.0}
  admittance_controller: {virtual_dynamics_source: virtual_env}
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
short: {duration: 0.6, settle_s: 0.2, sweep: [0, -1]}
demo: {duration: 1.0, settle_s: 0.3, sweep: [0, 3, 5, 6, 11, 12]}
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
