# virtual_env (executable ve_node): M-B-K environment, two-spring mass and virtual wall.
#   ros2 run virtual_env ve_node --ros-args --params-file ve.yaml
# The defaults are the declaration's (virtual_env/params.py; table in the package README): a unit
# mass, no damping or stiffness, the two springs of Wen's thesis section 5.3.1 (458 N/m, 0.10 m,
# 60 deg) and a 2000 N/m wall. This file sets only what differs from them, each value saying why.
# /**/virtual_env: applies in any namespace (-r __ns:=/arm1).
/**/virtual_env:
  ros__parameters:
    # The M-B-K environment of Wen's thesis section 5.4.3: K = 200 N/m, M = 2 kg, critically
    # damped B = 2 sqrt(K M) = 40 N s/m.
    M: 2.0                       # [kg] the thesis' virtual object mass (section 5.4.3)
    B: 40.0                      # [N s/m] critical damping 2 sqrt(K M) (section 5.4.3)
    K: 200.0                     # [N/m] the thesis' stiffness (section 5.4.3)
