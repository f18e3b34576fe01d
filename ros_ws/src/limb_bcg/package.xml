<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>limb_bcg</name>
  <version>0.1.0</version>
  <description>limb-bcg nodes and model core: aortic blood pressure to force BCG to scale and wrist BCG, with per-beat I/J/K and J/K/L wave analysis (Yousefian et al., Sci Rep 2019).</description>
  <maintainer email="maintainers@limb-bcg.example.org">limb-bcg maintainers</maintainer>
  <license>Apache-2.0</license>

  <depend>bcg_msgs</depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- rosbags, mcap, mcap-ros2-support and wfdb come from PyPI (no rosdep keys) -->
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
