"""Impedance and admittance controllers of the haptic workstation.

Impedance: open loop, model feed-forward, force feedback, model-based computed torque, inertia
reduction. Admittance: the framework and options of Keemink et al. (2018).
"""
