"""
The processes of `modal-servo demo`: the simulated cell, the servo node and the recorder.

    ros2 launch modal_servo sim_demo.launch.py [scenario:=sheet_pull_right] [bag:=demo_bag]

As the demo: the servo's parameters are config/servo.yaml with the scenario's overrides and the
simulated camera's extrinsic; sim_cell makes the goal by itself after make_goal_after seconds and
the servo starts on its own once goal, cloud and pose are in (autostart). Every node runs on
sim_cell's clock (/clock, use_sim_time), so a machine slower than real time slows the loop. What
the demo adds, the progress line, the noise-free Chamfer distance in its JSON and the report, is
not a node: watch /sim_cell/metrics (JSON, true_cd_mm) and /modal_servo/status instead, or run
`modal-servo report` on the bag.
"""

import tempfile
from pathlib import Path

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

ARGUMENTS = {  # name: (default, description)
    "scenario": (
        "sheet_pull_right",
        "scenario name (config/scenarios) or path to a scenario YAML",
    ),
    "make_goal_after": ("3.0", "s before sim_cell makes the goal"),
    "lockstep": ("false", "true: sim_cell steps on servo_node's answer to each frame and the "
                 "servo ticks on each cloud (as demo --lockstep); false: both on their timers"),
    "bag": ("", "record the demo's topics into this new bag folder; empty: no recording"),
}


def demo_actions(context):
    """sim_cell, servo_node (autostart) and, with bag, bag_recorder."""
    from modal_servo.tools.demo import RECORDED, arm_topics, demo_arms, servo_params_file
    from modal_servo.sim.cells.scenario import load_scenario

    def arg(name):
        return LaunchConfiguration(name).perform(context)

    scenario = load_scenario(arg("scenario"))
    lockstep = arg("lockstep").lower() == "true"
    arms = demo_arms(scenario)  # one arm per gripper of the scenario, as the servo's params say
    params = servo_params_file(
        scenario,
        {"autostart": True, "controller.tick_on_cloud": lockstep},
        Path(tempfile.mkdtemp(prefix="modal_servo_launch_")),
    )
    actions = [
        Node(
            package="modal_servo",
            executable="sim_cell",
            name="sim_cell",
            output="screen",
            parameters=[
                {
                    "scenario": arg("scenario"),
                    "make_goal_after": float(arg("make_goal_after")),
                    "lockstep": lockstep,
                    "clock": True,  # the simulation's time on /clock: the others use_sim_time
                    "manipulators": arms,
                }
            ],
        ),
        Node(
            package="modal_servo",
            executable="servo_node",
            name="modal_servo",
            output="screen",
            parameters=[str(params), {"use_sim_time": True}],
        ),
    ]
    if arg("bag"):
        actions.append(
            Node(
                package="modal_servo",
                executable="bag_recorder",
                name="bag_recorder",
                output="screen",
                arguments=["-o", arg("bag"), *RECORDED, *arm_topics(arms)],
                parameters=[{"use_sim_time": True}],
            )
        )
    return actions


def generate_launch_description():
    return LaunchDescription(
        [
            DeclareLaunchArgument(name, default_value=default, description=text)
            for name, (default, text) in ARGUMENTS.items()
        ]
        + [OpaqueFunction(function=demo_actions)]
    )
