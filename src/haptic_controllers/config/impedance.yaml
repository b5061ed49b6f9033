# Parameters of the impedance controller (node impedance_controller, executable impedance_node).
#   ros2 run haptic_controllers impedance_node --ros-args --params-file impedance.yaml
# Every parameter can be changed at runtime; a refused value keeps the previous one. Defaults,
# ranges and units: docs/parameters.md (generated from haptic_controllers/params.py).
/**:
  ros__parameters:
    sample_rate: 1000.0              # loop rate [Hz]
impedance_controller:
  ros__parameters:
    variant: open_loop               # open_loop | model_feedforward | force_feedback | model_based | positive_feedback | isotropic_force | siso_force
    K_F: 0.0                         # force-feedback gain (>= 0)
    force_feedback_feedforward: false  # force_feedback plus the model feed-forward
    inertia_compensation: 0.5        # fraction of I(q) qdd_hat fed forward (0..1); >= 0.9 breaks with the 20 Hz estimate
    # The node's defaults are no friction estimate ([0, 0]); this setup compensates the simulated
    # rig's friction (haptic_device friction.viscous and friction.coulomb).
    viscous_friction: [0.05, 0.005]  # viscous friction estimate [N m s/rad] (the simulated rig's)
    coulomb_friction: [0.2, 0.03]    # Coulomb friction estimate [N m] (the simulated rig's)
    coulomb_velocity: 0.01           # smoothing of sign(qd) [rad/s]
    acceleration_cutoff_hz: 20.0     # Butterworth cut-off of the acceleration estimate [Hz] (thesis 4.6)
    acceleration_filter_order: 2
    desired_acceleration_cutoff_hz: 0.0  # model_based: low-pass of the VE desired acceleration [Hz], 0 = off
    inertia_reduction: feedback      # positive_feedback: feedback (Z_c = m_c s^2) | feedforward (K_f)
    m_c: 0.0                         # compensated mass [kg], refused at or above m_m + m_h
    m_h: 0.0                         # hand mass assumed in the stability limit [kg]
    K_f: 0.0                         # feed-forward inertia reduction gain (the inertia-reduction paper)
    scale_environment: true          # environment scaled by 1 + K_f (the inertia-reduction paper, Fig 7)
    singularity_sigma_min: 0.01      # [m]
    singularity_damping: 0.01        # [m]
    # Force loops isotropic_force | siso_force (Lee et al. 2004, docs/isotropic_force.md)
    isotropic_model_file: ''         # identified models (haptic_experiment isotropic identify)
    force_loop_gain: 1.0             # isotropic_force: gain K of g(z)
    force_loop_lag_zero_hz: 0.0      # lag stage zero [Hz]; 0 and 0 = no lag stage
    force_loop_lag_pole_hz: 0.0      # lag stage pole [Hz] (< zero)
    force_loop_lowpass_hz: 0.0       # corner of the first-order low-pass stages [Hz]; 0 = none
    force_loop_lowpass_order: 1      # number of low-pass stages (0..4)
    siso_gains: [1.0, 1.0]           # siso_force: gain per Cartesian axis
