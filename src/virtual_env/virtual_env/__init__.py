"""Virtual environments of the haptic workstation.

M-B-K environment, two-spring mass and virtual wall, in impedance and admittance causality.
The ROS-free core is :mod:`virtual_env.params`, :mod:`virtual_env.models` and
:mod:`virtual_env.environment`; :mod:`virtual_env.ve_node` is the ROS 2 node.
"""
