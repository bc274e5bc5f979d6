"""
Start modal_servo's servo_node on a real cell, as `ros2 run modal_servo servo_node` would.

    ros2 launch modal_servo servo.launch.py params_file:=my_servo.yaml \
        points:=/camera/object_points ee_pose:=/robot/tool_pose \
        camera_frame:=camera_color_optical_frame \
        camera_to_base:='0.52 0.0 0.61 0.707 -0.707 0.0 0.0'

camera_to_base (x y z qx qy qz qw, the hand-eye calibration: the camera frame's pose in the base
frame) sets frames.camera_to_base and also publishes it as a static transform base -> camera, so
that RViz and other nodes see the same camera. With frames_source:=tf the node looks the camera up
in TF instead. For MoveIt Servo: twist_stamped:=true twist_cmd:=/servo_node/delta_twist_cmds
(docs/robot.md, "MoveIt Servo"). segmenter_params:=FILE also starts segmenter_node, from
raw_points to the servo's points (docs/robot.md, "From the camera's raw cloud"). Two arms, each
behind its own MoveIt Servo:

    ros2 launch modal_servo servo.launch.py manipulators:='left right' twist_stamped:=true \
        ee_pose:='/left/tool_pose /right/tool_pose' \
        twist_cmd:='/left/servo_node/delta_twist_cmds /right/servo_node/delta_twist_cmds'
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

ARGUMENTS = {  # name: (default, description); an empty default: the params file's value
    "params_file": (
        PathJoinSubstitution([FindPackageShare("modal_servo"), "config", "servo.yaml"]),
        "servo parameters (YAML keyed modal_servo: ros__parameters:)",
    ),
    "namespace": ("", "namespace of the nodes"),
    "log_level": ("info", "log level of the nodes (debug, info, warn, error, fatal)"),
    "points": ("points", "the segmented object cloud (sensor_msgs/PointCloud2)"),
    "ee_pose": ("ee_pose", "the end-effector pose in the base frame (geometry_msgs/PoseStamped); "
                           "with manipulators, one topic per arm"),
    "twist_cmd": ("twist_cmd", "where the velocity commands go; with manipulators, one topic per "
                               "arm"),
    "manipulators": ("", "'left right': the arms holding the object, one grasp each; empty: the "
                         "params file's (one arm)"),
    "twist_stamped": ("", "true: publish TwistStamped (MoveIt Servo) instead of Twist; empty: "
                          "the params file's"),
    "base_frame": ("", "frames.base_frame; empty: the params file's"),
    "camera_frame": ("", "frames.camera_frame: the clouds' frame_id; empty: the params file's"),
    "camera_to_base": (
        "",
        "'x y z qx qy qz qw': frames.camera_to_base and a static transform base -> camera_frame; "
        "empty: the params file's",
    ),
    "frames_source": ("", "frames.source, parameter or tf; empty: the params file's"),
    "use_sim_time": ("", "true: run on /clock (a bag played with bag_player --clock); empty: the "
                         "params file's"),
    "segmenter_params": ("", "a segmenter_node parameter file: also start segmenter_node, from "
                             "raw_points to the servo's points; empty: the points come segmented"),
    "raw_points": ("raw_points", "the camera's raw cloud, for the segmenter"),
}
CHOICES = {"log_level": ["debug", "info", "warn", "error", "fatal"]}


def servo_actions(context):
    """Start the servo node, and with camera_to_base the hand-eye static transform."""
    from modal_servo.ros.launch_arguments import (
        SEGMENTER_SHARED,
        arm_remappings,
        base_frame,
        launch_overrides,
    )

    def arg(name):
        return LaunchConfiguration(name).perform(context)

    given = {name: arg(name) for name in ARGUMENTS if name != "params_file"}
    overrides = launch_overrides(given)
    arms, arm_topics = arm_remappings(given)
    if arms:
        overrides["manipulators"] = arms
    common = {"namespace": arg("namespace") or None,
              "arguments": ["--ros-args", "--log-level", arg("log_level")]}
    actions = []
    if "frames.camera_to_base" in overrides and arg("camera_frame"):
        pose = overrides["frames.camera_to_base"]
        names = ("--x", "--y", "--z", "--qx", "--qy", "--qz", "--qw")
        actions.append(
            Node(
                package="tf2_ros",
                executable="static_transform_publisher",
                name="modal_servo_hand_eye",
                namespace=common["namespace"],
                arguments=[a for pair in zip(names, map(str, pose)) for a in pair]
                + ["--frame-id", base_frame(given, arg("params_file")),
                   "--child-frame-id", arg("camera_frame")],
            )
        )
    if arg("segmenter_params"):  # the object's points from the camera's raw cloud
        same = {k: v for k, v in overrides.items() if k in SEGMENTER_SHARED}  # as the servo's
        actions.append(Node(package="modal_servo", executable="segmenter_node", name="segmenter",
                            output="screen", parameters=[arg("segmenter_params"), same],
                            remappings=[("raw_points", arg("raw_points")),
                                        ("points", arg("points"))], **common))
    actions.append(
        Node(
            package="modal_servo",
            executable="servo_node",
            name="modal_servo",
            output="screen",
            parameters=[arg("params_file"), overrides],
            remappings=[("points", arg("points"))] + arm_topics,
            **common,
        )
    )
    return actions


def generate_launch_description():
    return LaunchDescription(
        [
            DeclareLaunchArgument(name, default_value=default, description=text,
                                  **({"choices": CHOICES[name]} if name in CHOICES else {}))
            for name, (default, text) in ARGUMENTS.items()
        ]
        + [OpaqueFunction(function=servo_actions)]
    )
