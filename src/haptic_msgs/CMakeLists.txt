cmake_minimum_required(VERSION 3.8)
project(haptic_msgs)

find_package(ament_cmake REQUIRED)
find_package(ament_cmake_python REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/AnalogReading.msg"
  "msg/VirtualEnvState.msg"
  "msg/ControllerState.msg"
  "msg/GuardStatus.msg"
  "msg/DeviceGroundTruth.msg"
  "msg/LoopTiming.msg"
  "msg/Grip.msg"
  "srv/Calibrate.srv"
  "srv/Ready.srv"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs
)

# haptic_common: the generic ROS and timing helpers every node of the workstation uses (stamps,
# parameter descriptors, node start-up, exact-stamp synchronisation, lockstep graphs, isolated
# contexts, the test harness). It lives here because every package already depends on haptic_msgs
# and it carries no science, so a rig deployment gets it without the simulator.
ament_python_install_package(haptic_common)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
