<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>kapvik_bringup</name>
  <version>0.1.0</version>
  <description>Bring-up of the Kapvik arm stack: the kapvik CLI and the scenario runner.</description>
  <maintainer email="maintainers@kapvik-arm.org">Kapvik arm maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>action_msgs</exec_depend>
  <exec_depend>control_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>kapvik_recording</exec_depend>
  <exec_depend>kapvik_common</exec_depend>
  <exec_depend>kapvik_description</exec_depend>
  <exec_depend>kapvik_dynamics</exec_depend>
  <exec_depend>kapvik_encoder_sim</exec_depend>
  <exec_depend>kapvik_planner</exec_depend>
  <exec_depend>kapvik_controller</exec_depend>
  <exec_depend>kapvik_foxglove_bridge</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>kapvik_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-distributed</exec_depend>
  <exec_depend>domain_coordinator</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
