<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>modal_servo</name>
  <version>0.2.0</version>
  <description>Modal-graph 3D shape servoing of deformable objects from raw segmented point clouds
    (Yang, Sui, Zhong, Liu): correspondence-free modal features, adaptive robust (ISS) controller,
    simulated robot-camera cell and MCAP bag tools.</description>
  <maintainer email="modal-servo@example.com">modal_servo developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <!-- frames.source: tf (the Python module tf2_ros is in tf2_ros_py), and the launch file's
       static transform of the hand-eye calibration (tf2_ros) -->
  <exec_depend>tf2_ros_py</exec_depend>
  <exec_depend>tf2_ros</exec_depend>
  <!-- sim_cell latches its camera on /tf_static -->
  <exec_depend>tf2_msgs</exec_depend>
  <!-- the installed config/ and scenarios, found through the ament index -->
  <exec_depend>ament_index_python</exec_depend>
  <!-- moveit.status_topic: MoveIt Servo's moveit_msgs/ServoStatus -->
  <exec_depend>moveit_msgs</exec_depend>
  <!-- the typed status and ServoToShape action (this repository's second package; servo_node
       runs without it, with the JSON status only) -->
  <exec_depend>modal_servo_interfaces</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-open3d-pip</exec_depend>
  <!-- bag recording and replay -->
  <exec_depend>python3-rosbags-pip</exec_depend>
  <!-- No rosdep key exists for these three (rosdistro rosdep/python.yaml); install them from
       PyPI: pip install scikit-fem mcap distributed (setup.sh does, docs/robot.md "Installing on a ROS 2 Jazzy machine").
       scikit-fem: the graph's modes in servo_node at run time, and the simulated cell's FEM;
       mcap: bag recording and replay; distributed: modal-servo sweep cluster only. -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-catkin-pkg-modules</test_depend>
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>action_msgs</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
