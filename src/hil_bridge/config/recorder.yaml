# recorder (executable recorder_node): rosbag2 recording (MCAP, metadata version 9) of the loop.
#   ros2 run hil_bridge recorder_node --ros-args --params-file recorder.yaml -p output:=run1
# The defaults are the declaration's (hil_bridge/params.py; table in the package README): the
# loop's topics, MCAP, and a bag folder named after the start time (recording_YYYYmmdd_HHMMSS)
# unless -p output:=... names one. This file sets only what differs from them, each value saying
# why on its line; today nothing does. /**/recorder: applies in any namespace.
/**/recorder:
  ros__parameters: {}
