"""Virtual environments of the haptic workstation.

M-B-K environment, two-spring mass and virtual wall, in impedance and admittance causality.
"""
