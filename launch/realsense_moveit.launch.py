"""
A real cell: a RealSense camera, segmenter_node, servo_node and MoveIt Servo on a UR or an FR3.

    ros2 launch modal_servo realsense_moveit.launch.py robot:=ur \
        camera_link:='0.52 0.0 0.61 0.0 0.5 0.0 0.866'

Wires (names checked against realsense-ros 4.56, Universal_Robots_ROS2_Driver and franka_ros2;
docs/robot.md):
- the camera's raw cloud, /camera/camera/depth/color/points (stamped camera_depth_optical_frame),
  -> segmenter_node -> the object's points -> servo_node;
- servo_node -> MoveIt Servo's /servo_node/delta_twist_cmds (TwistStamped in the robot's base
  frame), with MoveIt Servo switched to twist commands for you, and its /servo_node/status
  watched (a singularity or collision halt holds the servo);
- the hand-eye calibration as the static transform base -> camera_link (the camera driver
  publishes camera_link -> its optical frames itself), the camera and the end effector looked
  up in TF at each cloud's stamp (frames.source: tf).
The robot's driver and MoveIt Servo run beside it (docs/robot.md); start_camera:=false leaves the
camera driver to you.
"""

from launch import LaunchDescription
from launch.actions import (
    DeclareLaunchArgument,
    ExecuteProcess,
    IncludeLaunchDescription,
    OpaqueFunction,
    TimerAction,
)
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

SHARE = FindPackageShare("modal_servo")
ROBOTS = {  # robot: (base frame, end-effector frame); MoveIt: config/moveit_servo_*.yaml
    "ur": ("base_link", "tool0"),
    "fr3": ("fr3_link0", "fr3_hand_tcp"),
}
CAMERA_CLOUD = "/camera/camera/depth/color/points"  # realsense2_camera, default names
CAMERA_FRAME = "camera_depth_optical_frame"  # its point cloud's frame_id
ARGUMENTS = {  # name: (default, description)
    "robot": ("ur", "ur or fr3: the base and end-effector frames"),
    "camera_link": ("", "'x y z qx qy qz qw': the hand-eye calibration, camera_link's pose in the "
                        "robot's base frame (required)"),
    "start_camera": ("true", "also start realsense2_camera (rs_launch.py) with its point cloud"),
    "servo_params": (PathJoinSubstitution([SHARE, "config", "servo.yaml"]),
                     "servo_node parameters"),
    "segmenter_params": (PathJoinSubstitution([SHARE, "config", "segmenter.yaml"]),
                         "segmenter_node parameters"),
    "moveit_servo": ("/servo_node", "MoveIt Servo's node (its ~/delta_twist_cmds, ~/status and "
                                    "~/switch_command_type)"),
    "use_sim_time": ("false", "both nodes on /clock"),
}
CHOICES = {"robot": sorted(ROBOTS), "start_camera": ["true", "false"],
           "use_sim_time": ["true", "false"]}


def cell_actions(context):
    """Start the camera (optionally), the hand-eye transform, the segmenter and the servo."""
    from modal_servo.ros.launch_arguments import launch_overrides

    def arg(name):
        return LaunchConfiguration(name).perform(context)

    base, ee = ROBOTS[arg("robot")]
    if not arg("camera_link"):
        raise ValueError("camera_link: give the hand-eye calibration, 'x y z qx qy qz qw' of "
                         "camera_link in the robot's base frame")
    pose = launch_overrides({"camera_to_base": arg("camera_link")})["frames.camera_to_base"]
    sim_time = arg("use_sim_time") == "true"
    frames = {"frames.base_frame": base, "frames.source": "tf", "use_sim_time": sim_time}
    servo = arg("moveit_servo").rstrip("/")
    actions = []
    if arg("start_camera") == "true":
        actions.append(IncludeLaunchDescription(
            PythonLaunchDescriptionSource(PathJoinSubstitution(
                [FindPackageShare("realsense2_camera"), "launch", "rs_launch.py"])),
            launch_arguments={"pointcloud.enable": "true"}.items()))
    names = ("--x", "--y", "--z", "--qx", "--qy", "--qz", "--qw")
    actions.append(Node(
        package="tf2_ros", executable="static_transform_publisher", name="modal_servo_hand_eye",
        arguments=[a for pair in zip(names, map(str, pose)) for a in pair]
        + ["--frame-id", base, "--child-frame-id", "camera_link"]))
    actions.append(Node(
        package="modal_servo", executable="segmenter_node", name="segmenter", output="screen",
        parameters=[arg("segmenter_params"), {**frames, "frames.camera_frame": CAMERA_FRAME}],
        remappings=[("raw_points", CAMERA_CLOUD), ("points", "/modal_servo/object_points")]))
    actions.append(Node(
        package="modal_servo", executable="servo_node", name="modal_servo", output="screen",
        parameters=[arg("servo_params"), {
            **frames, "frames.ee_frame": ee, "twist_stamped": True,
            "moveit.status_topic": f"{servo}/status"}],
        remappings=[("points", "/modal_servo/object_points"),
                    ("twist_cmd", f"{servo}/delta_twist_cmds")]))
    actions.append(TimerAction(period=5.0, actions=[ExecuteProcess(
        cmd=["ros2", "service", "call", f"{servo}/switch_command_type",
             "moveit_msgs/srv/ServoCommandType", "{command_type: 1}"], output="screen")]))
    return actions


def generate_launch_description():
    return LaunchDescription(
        [
            DeclareLaunchArgument(name, default_value=default, description=text,
                                  **({"choices": CHOICES[name]} if name in CHOICES else {}))
            for name, (default, text) in ARGUMENTS.items()
        ]
        + [OpaqueFunction(function=cell_actions)]
    )
