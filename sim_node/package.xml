<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>sim_node</name>
  <version>0.1.0</version>
  <description>Plant of the AMB rotor-drop bench: rigid rotor on two AMBs dropping onto double- or single-decker catcher bearings (ROS-free model amb_plant, ROS 2 node sim_node).</description>
  <maintainer email="bench@example.invalid">AMB bench developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>amb_common</exec_depend>
  <!-- the embedded placement runs controller_node's controller (amb_control, controller core) -->
  <exec_depend>controller_node</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <!-- /tf_static with a ROS install (the PyPI wheels have no tf2_msgs: there /amb/frames only) -->
  <exec_depend>tf2_msgs</exec_depend>
  <!-- amb-bench qualify sets sim_node's excitation parameter (SetParameters) -->
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <!-- the launch file (bench.launch.py) -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <!-- no rosdep key: numba, dask, distributed, pyarrow (pip, requirements-ros.txt) -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
