"""The experiment workbench of the haptic workstation (ROS-free apart from the runs themselves).

It runs and analyses experiments on the loop's nodes: ``haptic_experiment`` (:mod:`.experiment`),
the scenarios (:mod:`.scenario`), the analysis of recorded bags (:mod:`.analysis`,
:mod:`.bagstream`, :mod:`.bag_recovery`, :mod:`.bagplot`, :mod:`.finite`), the reports
(:mod:`.report`, :mod:`.chapter5`, :mod:`.rendered_impedance`), the stability maps and their
analytic boundaries (:mod:`.maps`, :mod:`.maps_report`, :mod:`.stability`, :mod:`.boundaries`),
the isotropic force control study (:mod:`.isotropic_study`) and the fault suites
(:mod:`.faults`, :mod:`.faults_modes`). The signal layer that a lab's loop runs (force sensor,
torque guard, UDP rig, recorder, workstation, ``haptic_ctl``, ``haptic_monitor``) is the parent
package :mod:`hil_bridge`; the workbench uses it, never the other way round apart from the
workstation's lookup of the nodes' shipped parameters. Errors derive from
:class:`.errors.WorkbenchError`.
"""
