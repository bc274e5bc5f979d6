"""
package.xml is valid (catkin_pkg) and its dependencies are what the code imports.

Every third-party import has a rosdep key listed, or is one of the documented keyless PyPI
packages, and nothing listed goes unused.
"""

import ast
import sys
from pathlib import Path

import pytest

catkin_pkg = pytest.importorskip("catkin_pkg.package")

ROOT = Path(__file__).resolve().parents[1]
KEYS = {  # top-level import -> rosdep key
    "rclpy": "rclpy",
    "rcl_interfaces": "rcl_interfaces",
    "sensor_msgs": "sensor_msgs",
    "geometry_msgs": "geometry_msgs",
    "std_msgs": "std_msgs",
    "std_srvs": "std_srvs",
    "diagnostic_msgs": "diagnostic_msgs",
    "rosgraph_msgs": "rosgraph_msgs",
    "tf2_ros": "tf2_ros_py",
    "ament_index_python": "ament_index_python",
    "tf2_msgs": "tf2_msgs",
    "moveit_msgs": "moveit_msgs",
    "modal_servo_interfaces": "modal_servo_interfaces",
    "rosbags": "python3-rosbags-pip",
    "launch": "launch",
    "launch_ros": "launch_ros",
    "numpy": "python3-numpy",
    "scipy": "python3-scipy",
    "yaml": "python3-yaml",
    "matplotlib": "python3-matplotlib",
    "open3d": "python3-open3d-pip",
}
KEYLESS = {  # PyPI only, documented (dask comes with distributed)
    "skfem": "scikit-fem", "mcap": "mcap", "distributed": "distributed", "dask": "distributed"
}
EXECUTABLES = {"tf2_ros": "servo.launch.py starts its static_transform_publisher"}  # not imported


def imported_modules(folders):
    """Top-level names of the non-standard-library modules the files under `folders` import."""
    names = set()
    for folder in folders:
        for path in (ROOT / folder).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.Import):
                    names |= {a.name.split(".")[0] for a in node.names}
                elif isinstance(node, ast.ImportFrom) and node.level == 0:
                    names.add(node.module.split(".")[0])
    return {n for n in names if n not in sys.stdlib_module_names and n != "modal_servo"}


def test_package_xml_is_valid_and_lists_what_the_code_imports():
    package = catkin_pkg.parse_package(ROOT / "package.xml")
    package.validate()
    assert package.name == "modal_servo"
    setup = (ROOT / "setup.py").read_text()
    assert f'version="{package.version}"' in setup
    listed = {d.name for d in package.exec_depends}
    used = imported_modules(["modal_servo", "launch"])
    assert used <= set(KEYS) | set(
        KEYLESS
    ), f"imports without a key or a note: {used - set(KEYS) - set(KEYLESS)}"
    assert {KEYS[m] for m in used if m in KEYS} | set(EXECUTABLES) == listed
    text = (ROOT / "package.xml").read_text()
    requirements = (ROOT / "requirements.txt").read_text().split()
    for module, pypi in KEYLESS.items():
        assert module in used and pypi in text and pypi in requirements


def test_the_interface_package_is_valid_and_generates_what_servo_node_uses():
    folder = ROOT / "modal_servo_interfaces"
    package = catkin_pkg.parse_package(folder / "package.xml")
    package.validate()
    assert package.name == "modal_servo_interfaces"
    assert package.version == catkin_pkg.parse_package(ROOT / "package.xml").version
    assert package.get_build_type() == "ament_cmake"
    assert "rosidl_interface_packages" in {g.name for g in package.member_of_groups}
    cmake = (folder / "CMakeLists.txt").read_text()
    for name in ("msg/ServoStatus.msg", "action/ServoToShape.action"):
        assert (folder / name).is_file() and f'"{name}"' in cmake


def test_test_dependencies_are_listed():
    package = catkin_pkg.parse_package(ROOT / "package.xml")
    listed = {d.name for d in package.test_depends}
    used = imported_modules(["test"]) - set(KEYS) - set(KEYLESS)
    test_keys = {
        "pytest": "python3-pytest",
        "hypothesis": "python3-hypothesis",
        "catkin_pkg": "python3-catkin-pkg-modules",
        "ament_flake8": "ament_flake8",
        "ament_pep257": "ament_pep257",
        "action_msgs": "action_msgs",
    }
    local = {p.stem for p in (ROOT / "test").glob("*.py")}  # the tests' own helper modules
    assert used - local <= set(test_keys), used - local - set(test_keys)
    assert {test_keys[m] for m in used - local} <= listed


# the parameters Jazzy's moveit_servo declares (moveit2 moveit_ros/moveit_servo/config/
# servo_parameters.yaml, generate_parameter_library, read at 73764104d2dc, 2.12.x)
MOVEIT_SERVO_JAZZY = {
    "thread_priority", "publish_period", "max_expected_latency", "move_group_name",
    "active_subgroup", "pose_command_in_topic", "cartesian_command_in_topic",
    "joint_command_in_topic", "command_in_type", "scale.linear", "scale.rotational", "scale.joint",
    "incoming_command_timeout", "apply_twist_commands_about_ee_frame",
    "pose_tracking.linear_tolerance", "pose_tracking.angular_tolerance", "status_topic",
    "command_out_topic", "command_out_type", "publish_joint_positions", "publish_joint_velocities",
    "publish_joint_accelerations", "monitored_planning_scene_topic", "joint_topic",
    "check_octomap_collisions", "is_primary_planning_scene_monitor", "use_smoothing",
    "smoothing_filter_plugin_name", "check_collisions", "self_collision_proximity_threshold",
    "scene_collision_proximity_threshold", "collision_check_rate", "lower_singularity_threshold",
    "hard_stop_singularity_threshold", "leaving_singularity_threshold_multiplier",
    "singularity_step_scale", "halt_all_joints_in_joint_mode", "halt_all_joints_in_cartesian_mode",
    "joint_limit_margins", "override_velocity_scaling_factor",
}


def test_the_moveit_servo_example_holds_only_what_jazzys_moveit_servo_declares():
    import yaml

    from modal_servo.core.params import config_dir, flatten

    doc = yaml.safe_load((config_dir() / "moveit_servo_ur.yaml").read_text())
    keys = flatten(doc["servo_node"]["ros__parameters"]["moveit_servo"])
    assert set(keys) <= MOVEIT_SERVO_JAZZY, set(keys) - MOVEIT_SERVO_JAZZY
    # a Float64MultiArray carries positions or velocities: moveit_servo exits at start with both
    if keys["command_out_type"] == "std_msgs/Float64MultiArray":
        assert keys["publish_joint_positions"] != keys["publish_joint_velocities"]


def test_a_moveit_servo_halt_is_told_from_a_deceleration():
    from modal_servo.msgs.messages import moveit_servo_halt

    assert moveit_servo_halt(0) == "" and moveit_servo_halt(1) == "" and moveit_servo_halt(4) == ""
    assert "HALT_FOR_COLLISION" in moveit_servo_halt(5, "Collision detected, emergency stop")
    assert moveit_servo_halt(2) and moveit_servo_halt(6) and moveit_servo_halt(-1)
