<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>aeropend_bringup</name>
  <version>0.1.0</version>
  <description>Scenarios, the scenario runner, the by-hand graph, bag tools and the aeropend CLI.</description>
  <maintainer email="aeropend@example.org">aeropend developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>aeropend_msgs_util</exec_depend>
  <exec_depend>aeropend_plant</exec_depend>
  <exec_depend>aeropend_control</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- foxglove-sdk (layouts, the live bridge's client side): no apt package, so no rosdep
       key here: pinned in requirements-ros.txt at the repository's root. -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
