"""Signal layer between the haptic control graph and real or simulated hardware.

Force-sensor conditioning, torque guard, UDP rig bridge, rosbag2 recording, the one-process
workstation, ``haptic_ctl`` and ``haptic_monitor``: the nodes and cores a lab's loop runs, with
errors derived from :class:`hil_bridge.errors.SignalLayerError`. The experiment workbench
that runs and analyses experiments on them is the subpackage :mod:`hil_bridge.workbench`.
"""
