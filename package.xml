<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>biped_control</name>
  <version>0.1.0</version>
  <description>
    The ZMP-based biped control computer of Vukobratovic and Stepanenko (1972, Fig. 18) as a graph
    of rclpy nodes driving a MuJoCo biped; with the paper's synthesis of the nominal synergy
    (eqs. 1-18), compensation (eqs. 19-39), new ideal synergy (eqs. 40-67) and stability margin
    (eqs. 68-84).
  </description>
  <maintainer email="biped-control@example.org">biped_control maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- Exactly what biped_control/ and launch/ import (test/test_package_xml.py checks it).
       Every key is a rosdep key of ROS 2 Jazzy (rosdistro jazzy/distribution.yaml,
       rosdep/python.yaml); no middleware is pinned: any RMW implementation will do. -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <!-- the message classes' field types (nodes/recorder.py: the CDR length) -->
  <exec_depend>rosidl_parser</exec_depend>
  <!-- launch/graph.launch.py only; launch_graph itself needs neither -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-pil</exec_depend>
  <!-- MuJoCo and rosbags have no system package: their rosdep keys install them with pip
       (debian and ubuntu); .ci/requirements.txt pins the versions tested -->
  <exec_depend>python3-mujoco-pip</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>

  <!-- what test/ imports or runs (python -m flake8, python -m colcon) -->
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-flake8</test_depend>
  <test_depend>pydocstyle</test_depend>
  <test_depend>python3-colcon-common-extensions</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
