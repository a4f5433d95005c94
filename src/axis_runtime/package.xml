<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>axis_runtime</name>
  <version>0.3.0</version>
  <description>What runs beside an axis graph: the recorder node, MCAP and rosbag2 bag I/O, playback, the live bridge, the composed node, the launcher and the parameter CLI. No numba, Dask or matplotlib.</description>
  <maintainer email="maintainer@example.com">Project maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>axis_common</exec_depend>
  <exec_depend>hydraulic_plant</exec_depend>
  <exec_depend>ppc_controller</exec_depend>
  <exec_depend>reference_gen</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- No rosdep key in ros/rosdistro (rosdep/python.yaml) for these: the pip key convention
       python3-<name>-pip. mcap reads and writes the recordings, zstandard and lz4 are its chunk
       codecs; foxglove-sdk (module foxglove) serves live_bridge. -->
  <exec_depend>python3-mcap-pip</exec_depend>
  <exec_depend>python3-zstandard-pip</exec_depend>
  <exec_depend>python3-lz4-pip</exec_depend>
  <exec_depend>python3-foxglove-sdk-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
