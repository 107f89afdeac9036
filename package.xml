<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hyst_vsc_ros</name>
  <version>0.1.0</version>
  <description>
    Robust sliding-mode (variable structure) control of nonlinear plants driven by
    actuators with uncertain hysteresis, backlash or dead zone (Corradini, Orlando and
    Parlangeli): plant simulator, hysteresis actuator and controller as three rclpy nodes,
    with live uncertainty bounds, MCAP recording, replay and reports.
  </description>
  <maintainer email="hyst-vsc-ros@example.com">hyst_vsc_ros developers</maintainer>
  <license>Apache-2.0</license>

  <!-- Every key resolves in the public rosdep index (ros/rosdistro): ROS packages from
       jazzy/distribution.yaml, the rest from rosdep/python.yaml; test/test_rosdep_keys.py
       records where each was checked and fails for a key that was not. -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <!-- pip rule; brings the mcap package, which requires lz4 and zstandard -->
  <exec_depend>mcap-ros2-support</exec_depend>
  <!-- pip rule (rosbags) -->
  <exec_depend>python3-rosbags-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
