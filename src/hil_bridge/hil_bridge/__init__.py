"""Signal layer between the haptic control graph and real or simulated hardware.

Force-sensor conditioning, torque guard, UDP rig bridge, rosbag2 recording, experiments and
analysis.
"""
