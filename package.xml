<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>pgmpc_ros</name>
  <version>0.1.0</version>
  <description>
    Policy-guided economic model predictive control (PG-MPC) for battery and grid dispatch:
    the controller, its baselines and the paper's energy example, with ROS 2 nodes.
  </description>
  <maintainer email="maintainers@pgmpc-ros.invalid">pgmpc_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <!--
    Every key below is a Jazzy rosdep key (test/rosdep_keys.yaml names the ros/rosdistro file
    each was found in; test/test_package_xml.py holds this file to that list).
    Dependencies without a rosdep key are installed with pip after rosdep:
      python3 -m pip install 'clarabel>=0.9' 'highspy>=1.7' 'rosbags>=0.10' 'tzdata>=2023.3'
    and for the tests:
      python3 -m pip install 'mcap>=1.1' 'mcap-ros2-support>=0.5' 'do-mpc>=4.6'
  -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-cvxpy-pip</exec_depend>
  <exec_depend>casadi-pip</exec_depend>

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>ament_copyright</test_depend>
  <test_depend>ament_xmllint</test_depend>
  <test_depend>python3-catkin-pkg</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
