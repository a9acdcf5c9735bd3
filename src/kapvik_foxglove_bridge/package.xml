<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>kapvik_foxglove_bridge</name>
  <version>0.1.0</version>
  <description>Live view of the Kapvik arm graph in Foxglove: a WebSocket server (foxglove-sdk) that advertises every topic with its ros2msg schema and passes the CDR bytes through, adds /tf from the true joint states and the URDF, and subscribes in ROS only to what a client watches; when allowed, the official foxglove_bridge's command capabilities (services, parameters, client publishing) and the simulated time.</description>
  <maintainer email="maintainers@kapvik-arm.org">Kapvik arm maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>kapvik_common</exec_depend>
  <exec_depend>kapvik_description</exec_depend>
  <exec_depend>kapvik_recording</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>python3-mcap-ros2-support</exec_depend>
  <!-- foxglove-sdk (PyPI, pinned in requirements/runtime.txt): no rosdep key -->
  <exec_depend>python3-foxglove-sdk-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-websockets</test_depend>
  <test_depend>python3-rosbags-pip</test_depend>
  <test_depend>std_srvs</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
