# virtual_env (executable ve_node): M-B-K environment, two-spring mass and virtual wall.
# Values of Wen's thesis: M-B-K of section 5.4.3 (K = 200 N/m, M = 2 kg, B = 40 N s/m critically
# damped: B = 2 sqrt(K M)), two springs of section 5.3.1 (458 N/m, 0.10 m, 60 deg).
# Per-axis values: a number or [x, y] (base_link). See the package README.
/**:
  ros__parameters:
    sample_rate: 1000.0          # [Hz], 50..10000
virtual_env:
  ros__parameters:
    model: mbk                   # mbk | two_spring | wall (switchable at runtime)
    M: 2.0                       # [kg] virtual object mass, > 0
    B: 40.0                      # [N s/m] mbk damping (and damping of the two-spring block)
    K: 200.0                     # [N/m] mbk stiffness
    # x0 [m] [x, y] is left at its default [], the tool position at the first sample
    spring_K: 458.0              # [N/m] each spring
    spring_rest_length: 0.10     # [m]
    spring_angle_deg: 60.0       # [deg] each spring to the x axis, +- this angle
    wall_position: [0.30, 0.0]   # [m] a point of the wall surface
    wall_normal: [-1.0, 0.0]     # outward normal (wall -> free space)
    wall_K: 2000.0               # [N/m]
    wall_B: 0.0                  # [N s/m] Colgate's discrete damper
    wall_velocity_cutoff_hz: 0.0 # [Hz] low-pass of the damper's velocity, 0 = backward difference
