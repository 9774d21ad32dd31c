<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <!-- The ROS package is delta_ros (`ros2 run delta_ros controller`); it installs the
       Python packages delta_core, delta_ros and hardware, as `pip install .` does.
       Version and licence are those of pyproject.toml (a test keeps them equal). -->
  <name>delta_ros</name>
  <version>0.1.0</version>
  <description>Kinematics, dynamics, control, ROS 2 nodes and stepper-board link for 3RUS / 3PUS Delta parallel robots</description>
  <!-- placeholder: pyproject.toml names no author; put the real maintainer here before a release -->
  <maintainer email="delta-robots@users.noreply.github.com">delta-robots maintainers</maintainer>
  <license>BSD-3-Clause</license>

  <!-- what the nodes import (a test checks this list against the sources) -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>rmw_fastrtps_cpp</exec_depend>
  <!-- the launch files -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <!-- the Python dependencies of pyproject.toml that rosdep installs from the
       distribution; numba >= 0.60 (newer than Ubuntu 24.04's) comes from pip -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-serial</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <!-- the suite also needs hypothesis and pytest-xdist from pip (the dev extra) -->
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
