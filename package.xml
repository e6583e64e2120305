<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>auv_dive</name>
  <version>0.1.0</version>
  <description>
    Adaptive neural-network backstepping diving (depth) control for the REMUS 100 AUV:
    a 6-DOF simulator node, a controller node, MCAP recording, replay, reports and
    Monte Carlo robustness campaigns.
  </description>
  <maintainer email="auv-dive@example.org">auv_dive maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <!-- launch/dive.launch.py (ros2 launch auv_dive dive.launch.py) -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ros2launch</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-pyarrow</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <!-- mcap, mcap-ros2-support, rosbags and dask[distributed] have no rosdep keys on
       Ubuntu 24.04: they come from requirements.txt (pip). -->
  <exec_depend>python3-dask</exec_depend>

  <test_depend>ament_copyright</test_depend>
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
