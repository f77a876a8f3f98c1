<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>aeropend_msgs_util</name>
  <version>0.1.0</version>
  <description>Recorder, live Foxglove bridge, bag reader, QoS profiles and message helpers shared by the aeropend nodes.</description>
  <maintainer email="aeropend@example.org">aeropend developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- mcap, mcap-ros2-support, foxglove-sdk, threadpoolctl: no apt package, so no
       rosdep key here (rosdep's pip keys would install some unpinned, system-wide): pinned
       in requirements-ros.txt at the repository's root. -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
