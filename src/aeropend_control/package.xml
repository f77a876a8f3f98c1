<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>aeropend_control</name>
  <version>0.1.0</version>
  <description>H-infinity and switched-integral controllers, reference profiles, offline simulation, metrics and the robustness study, and their ROS nodes.</description>
  <maintainer email="aeropend@example.org">aeropend developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>aeropend_plant</exec_depend>
  <exec_depend>aeropend_msgs_util</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <!-- python-control, slycot, cvxpy, Dask: no apt package, so no
       rosdep key here (rosdep's pip keys would install some unpinned, system-wide): pinned
       in requirements-ros.txt at the repository's root. -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
