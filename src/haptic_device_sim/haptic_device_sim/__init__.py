"""The simulated NSK direct-drive 2-link planar arm of the haptic workstation.

Pinocchio dynamics, motors, resolvers, strain-gauge force sensor, the operator's hand, and the
loop clock; and the arm model and loop helpers that the other packages share.
"""
