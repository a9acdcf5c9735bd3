<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>kapvik_recording</name>
  <version>0.1.0</version>
  <description>MCAP recording of the Kapvik arm graph in rosbag2's layout: bag writer and reader, message schemas, recorder and replay nodes, /tf from the true joint states, plots of recorded runs.</description>
  <maintainer email="maintainers@kapvik-arm.org">Kapvik arm maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>kapvik_common</exec_depend>
  <exec_depend>kapvik_controller</exec_depend>
  <exec_depend>kapvik_description</exec_depend>
  <exec_depend>kapvik_dynamics</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-imageio</exec_depend>
  <exec_depend>python3-pil</exec_depend>
  <exec_depend>python3-mcap</exec_depend>
  <exec_depend>python3-mcap-ros2-support</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
