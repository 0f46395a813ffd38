<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>controller_node</name>
  <version>0.1.0</version>
  <description>AMB controller of the rotor-drop bench on the hardware-in-the-loop boundary: the paper's discrete PID per axis (x1, y1, x2, y2) on the eq. 1 voltage chain, amplifier gain and saturation, power relay with the /amb/fail and /amb/restore services (std_srvs/Trigger). Ships the ROS-free controller library amb_control and the controller core that sim_node's embedded placement runs too.</description>
  <maintainer email="bench@example.invalid">AMB bench developers</maintainer>
  <license>Apache-2.0</license>

  <!-- never sim_node: sim_node depends on this package (embedded placement) -->
  <exec_depend>amb_common</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <!-- amb_control.lti: controller files (YAML), conversion and discretisation (scipy.signal) -->
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
