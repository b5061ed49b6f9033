# force_sensor: calibration, Butterworth low-pass and rotation of the strain-gauge force sensor.
#   ros2 run hil_bridge force_sensor_node --ros-args --params-file force_sensor.yaml
# The defaults are the declaration's (hil_bridge/params.py; table in the package README): Wen's
# thesis, a 2nd-order Butterworth at 20 Hz (section 4.6), K = 0.0165 and 0.0183 V/lb (section 5.2,
# there in V/N), zero-load output 0.0903 and 0.0902 V (Table 5.1). This file sets only what
# differs from them, each value saying why on its line; today nothing does (a rig's calibration
# goes in the file ~/calibrate writes, given as calibration_file).
# /**/force_sensor: applies in any namespace (-r __ns:=/arm1).
/**/force_sensor:
  ros__parameters: {}
