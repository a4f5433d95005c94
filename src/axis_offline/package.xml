<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>axis_offline</name>
  <version>0.3.0</version>
  <description>Offline work on the axis: the compiled closed loop, the in-process simulator, the batch engine, robustness studies, robust tuning, the reproduction of the paper study, reports and figures.</description>
  <maintainer email="maintainer@example.com">Project maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>axis_common</exec_depend>
  <exec_depend>hydraulic_plant</exec_depend>
  <exec_depend>ppc_controller</exec_depend>
  <exec_depend>reference_gen</exec_depend>
  <exec_depend>axis_runtime</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-distributed</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-cma-pip</exec_depend>
  <exec_depend>python3-pythonfmu-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
