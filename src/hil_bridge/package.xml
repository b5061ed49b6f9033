<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hil_bridge</name>
  <version>0.1.0</version>
  <description>Signal layer between the haptic control graph and real or simulated hardware: force-sensor conditioning, torque guard, UDP rig bridge, rosbag2 recording, workstation, haptic_ctl and haptic_monitor; and the experiment workbench (hil_bridge.workbench: haptic_experiment, scenarios, analysis, reports, stability maps, fault suites).</description>
  <maintainer email="haptic-workstation@example.org">Haptic workstation maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>haptic_msgs</exec_depend>
  <exec_depend>haptic_device_sim</exec_depend>
  <exec_depend>virtual_env</exec_depend>
  <exec_depend>haptic_controllers</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- rosbags: PyPI only (requirements/), hence the rosdep pip key -->
  <exec_depend>python3-rosbags-pip</exec_depend>
  <!-- python-control: Z-width boundaries; dask.distributed: stability maps on a cluster -->
  <exec_depend>python3-control</exec_depend>
  <exec_depend>python3-dask</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
