<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>daq_node</name>
  <version>0.1.0</version>
  <description>Data acquisition of the AMB rotor-drop bench: eddy-current probe, fiber-optic stripe
    and infrared instruments sampled by three emulated NI-9215 boards (amb_daq, ROS-free), rosbag2
    compatible MCAP recording with pre-trigger, bag repair, the post-analysis report (amb-analyze)
    and the ROS 2 node daq_node.</description>
  <maintainer email="bench@example.invalid">AMB bench developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>amb_common</exec_depend>
  <!-- amb_plant: truth columns, probe model, metrics -->
  <exec_depend>sim_node</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <!-- no rosdep key: mcap, mcap-ros2-support, rosbags, foxglove-sdk (pip, requirements-ros.txt) -->
  <!-- not in rosdep as system packages on every platform: installed from PyPI (requirements.txt) -->
  <!-- mcap, rosbags, zstandard -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
