# Parameters of the admittance controller (node admittance_controller, executable admittance_node).
# Defaults: the baseline of Keemink et al. 2018 (Table 1), options off. Per-axis values
# are [x, y] in base_link. See the package README, "Admittance controller".
/**:
  ros__parameters:
    sample_rate: 1000.0              # [Hz], 50..10000
admittance_controller:
  ros__parameters:
    virtual_dynamics_source: internal   # internal | virtual_env (/virtual_env/state)
    m_v: [2.0, 2.0]                  # [kg] virtual inertia (> 0), eq 4
    b_v: [0.0, 0.0]                  # [Ns/m] virtual damping, guideline 4
    k_v: [0.0, 0.0]                  # [N/m] virtual stiffness, section 5.4
    rest_at_start: true              # spring rest position = tool position at the first sample
    rest_position: [0.0, 0.0]        # [m] used when rest_at_start is false
    k_p: 100.0                       # [Ns/m] velocity loop, eq 6
    k_i: 2000.0                      # [N/m]
    k_d: 0.0                         # [kg] band-limited D, guideline 6
    tau_d: 0.0                       # [s]
    G_f: 0.0                         # [-] force gain, guideline 1
    mu_ff: [0.0, 0.0]                # [kg] inertia feed-forward, guideline 1
    beta_ff: [0.0, 0.0]              # [Ns/m] damping feed-forward, guideline 1
    filter_order: 0                  # Butterworth force filter, 0 = off (guideline 2)
    cutoff_hz: 100.0                 # [Hz]
    mu_c: [0.0, 0.0]                 # [kg] post-sensor inertia compensation, guideline 3
    tau_c: 0.0                       # [s]
    k_a: 0.0                         # [s] phase lead on the velocity reference, guideline 5
    model:
      m_ps: [0.0, 0.0]               # [kg] post-sensor inertia (the handle beyond the sensor)
      joint_damping: [0.05, 0.005]   # [Nms/rad] joint viscous friction (device defaults)
    passivity_period: 0.1            # [s] re-evaluation of the conditions at the current q
    singularity_sigma_min: 0.02      # [m]
    singularity_damping: 0.02        # [m]
