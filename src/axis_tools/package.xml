<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>axis_tools</name>
  <version>0.2.0</version>
  <description>Tools around the hydraulic servo axis graph: in-process simulator, recorder node, MCAP writer and reader, playback, report and figures, launch and parameter helpers.</description>
  <maintainer email="maintainer@example.com">Project maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>axis_common</exec_depend>
  <exec_depend>hydraulic_plant</exec_depend>
  <exec_depend>ppc_controller</exec_depend>
  <exec_depend>reference_gen</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
