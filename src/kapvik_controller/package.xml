<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>kapvik_controller</name>
  <version>0.1.0</version>
  <description>100 Hz computed-torque controller of the Kapvik arm, with joint_trajectory_controller's interface.</description>
  <maintainer email="maintainers@kapvik-arm.org">Kapvik arm maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>kapvik_common</exec_depend>
  <exec_depend>kapvik_description</exec_depend>
  <exec_depend>kapvik_dynamics</exec_depend>
  <exec_depend>kapvik_planner</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>control_msgs</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>kapvik_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
