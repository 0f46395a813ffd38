<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>amb_common</name>
  <version>0.1.0</version>
  <description>Shared base of the AMB rotor-drop bench: the one parameter file paper.yaml with its loader (amb_params, ROS-free) and the ROS 2 helpers every node uses (amb_ros: parameter descriptors, the hardware-in-the-loop lockstep contract, diagnostics, the node runner).</description>
  <maintainer email="bench@example.invalid">AMB bench developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
