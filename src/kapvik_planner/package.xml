<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>kapvik_planner</name>
  <version>0.1.0</version>
  <description>LSPB and time-optimal (toppra) trajectory planner between named configurations of the Kapvik arm, with its ROS 2 service and action.</description>
  <maintainer email="maintainers@kapvik-arm.org">Kapvik arm maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>action_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>kapvik_common</exec_depend>
  <exec_depend>kapvik_description</exec_depend>
  <exec_depend>kapvik_dynamics</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>kapvik_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-ompl-pip</exec_depend>
  <!-- toppra (PyPI, pinned in requirements/runtime.txt): no rosdep key -->
  <exec_depend>python3-toppra-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
