"""
The launch files (ros2 launch cannot run here).

They are installed, compile, and, run against a stand-in of the launch API, start the executables,
node names and parameters that exist.
"""

import ast
import sys
import types
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest

from modal_servo.core.params import NODE_NAME, PARAMETER_TABLE
from modal_servo.ros.sim_cell_node import SIM_PARAMETERS

LAUNCH = Path(__file__).resolve().parents[1] / "launch"
FILES = ("servo.launch.py", "sim_demo.launch.py", "realsense_moveit.launch.py")


class Recorded:
    """Any launch action or substitution: keeps its arguments."""

    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


class LaunchConfiguration(Recorded):
    def perform(self, context):
        return context[self.args[0]]


@pytest.fixture
def launch_api(monkeypatch):
    """Stand-ins for launch and launch_ros: LaunchDescription keeps its list, Node its keywords."""
    api = {
        "launch": {"LaunchDescription": Recorded},
        "launch.actions": {
            name: Recorded
            for name in ("DeclareLaunchArgument", "OpaqueFunction", "IncludeLaunchDescription",
                         "ExecuteProcess", "TimerAction")
        },
        "launch.launch_description_sources": {"PythonLaunchDescriptionSource": Recorded},
        "launch.substitutions": {
            "LaunchConfiguration": LaunchConfiguration,
            "PathJoinSubstitution": Recorded,
        },
        "launch_ros": {},
        "launch_ros.actions": {"Node": Recorded},
        "launch_ros.substitutions": {"FindPackageShare": Recorded},
    }
    for name, attrs in api.items():
        module = types.ModuleType(name)
        module.__dict__.update(attrs)
        monkeypatch.setitem(sys.modules, name, module)


def run(file, **given):
    """Return the nodes a launch file starts with the arguments `given` (others: defaults)."""
    namespace = {"__name__": "launch_file"}
    exec(compile((LAUNCH / file).read_text(), str(LAUNCH / file), "exec"), namespace)
    description = namespace["generate_launch_description"]()
    entities = description.args[0]
    declared = {
        e.kwargs.get("name", e.args[0] if e.args else None): e.kwargs["default_value"]
        for e in entities
        if "default_value" in e.kwargs
    }
    assert set(given) <= set(declared), set(given) - set(declared)
    context = {
        name: value if isinstance(value, str) else "/share/modal_servo/config/servo.yaml"
        for name, value in declared.items()
    }
    context.update(given)
    nodes = []
    for entity in entities:
        if "function" in entity.kwargs:
            nodes += entity.kwargs["function"](context)
    return [n.kwargs for n in nodes]


def parameters(node):
    """Return the parameter dicts a Node is given, merged (files are paths)."""
    out = {}
    for p in node.get("parameters", []):
        if isinstance(p, dict):
            out.update(p)
    return out


def test_launch_files_compile_and_are_installed():
    for file in FILES:
        ast.parse((LAUNCH / file).read_text())
    setup = (Path(__file__).resolve().parents[1] / "setup.py").read_text()
    assert 'f"share/{PACKAGE}/launch", glob("launch/*.launch.py")' in setup


def test_servo_launch_starts_the_servo_node_with_known_parameters(launch_api):
    executables = {
        e.name
        for e in metadata.distribution("modal_servo").entry_points
        if e.group == "console_scripts"
    }
    nodes = run(
        "servo.launch.py",
        points="/camera/object_points",
        camera_frame="cam",
        camera_to_base="0.5 0 0.6 0 0 0 1",
        twist_stamped="true",
    )
    servo = [n for n in nodes if n["package"] == "modal_servo"]
    assert (
        len(servo) == 1 and servo[0]["executable"] in executables and servo[0]["name"] == NODE_NAME
    )
    values = parameters(servo[0])
    assert set(values) - {"use_sim_time"} <= set(PARAMETER_TABLE)
    assert values["frames.camera_to_base"] == [0.5, 0, 0.6, 0, 0, 0, 1]
    assert values["twist_stamped"] is True and values["frames.camera_frame"] == "cam"
    assert ("points", "/camera/object_points") in servo[0]["remappings"]
    tf = [n for n in nodes if n["package"] == "tf2_ros"]
    assert len(tf) == 1 and tf[0]["executable"] == "static_transform_publisher"
    assert tf[0]["arguments"][-4:] == ["--frame-id", "base_link", "--child-frame-id", "cam"]
    # without a calibration given, no static transform and the params file's extrinsic
    nodes = run("servo.launch.py")
    assert [n["package"] for n in nodes] == ["modal_servo"]
    assert "frames.camera_to_base" not in parameters(nodes[0])
    with pytest.raises(ValueError, match="camera_to_base"):
        run("servo.launch.py", camera_to_base="1 2 3")
    # with a segmenter parameter file, segmenter_node feeds the servo's points from the raw cloud
    from modal_servo.core.params import SEGMENTER_DEFAULTS

    nodes = run("servo.launch.py", segmenter_params="/seg.yaml", points="/object",
                raw_points="/camera/points", camera_to_base="0.5 0 0.6 0 0 0 1")
    seg = [n for n in nodes if n["executable"] == "segmenter_node"]
    assert len(seg) == 1 and seg[0]["executable"] in executables
    assert set(parameters(seg[0])) - {"use_sim_time"} <= set(SEGMENTER_DEFAULTS)
    assert parameters(seg[0])["frames.camera_to_base"] == [0.5, 0, 0.6, 0, 0, 0, 1]
    assert ("points", "/object") in seg[0]["remappings"]
    assert ("raw_points", "/camera/points") in seg[0]["remappings"]


def test_servo_launch_drives_two_arms_each_on_its_own_topics(launch_api):
    nodes = run("servo.launch.py", manipulators="left right", twist_stamped="true",
                ee_pose="/left/tool_pose /right/tool_pose",
                twist_cmd="/left/servo_node/delta_twist_cmds /right/servo_node/delta_twist_cmds")
    servo = nodes[-1]
    assert parameters(servo)["manipulators"] == ["left", "right"]
    assert set(servo["remappings"]) == {
        ("points", "points"),
        ("left/ee_pose", "/left/tool_pose"), ("right/ee_pose", "/right/tool_pose"),
        ("left/twist_cmd", "/left/servo_node/delta_twist_cmds"),
        ("right/twist_cmd", "/right/servo_node/delta_twist_cmds"),
    }
    # named arms on their default topics: left/ee_pose, left/twist_cmd, ...
    servo = run("servo.launch.py", manipulators="left,right")[-1]
    assert servo["remappings"] == [("points", "points")]
    # one arm, as before: the two topics remapped as given
    servo = run("servo.launch.py", ee_pose="/tool", twist_cmd="/cmd")[-1]
    assert "manipulators" not in parameters(servo)
    assert set(servo["remappings"]) == {("points", "points"), ("ee_pose", "/tool"),
                                        ("twist_cmd", "/cmd")}
    with pytest.raises(ValueError, match="ee_pose: 1 topics for the 2 manipulators"):
        run("servo.launch.py", manipulators="left right", ee_pose="/only_one")
    with pytest.raises(ValueError, match="manipulators"):
        run("servo.launch.py", manipulators="left left")


def test_sim_demo_launch_starts_what_the_demo_starts(launch_api, tmp_path):
    from modal_servo.core.params import load_yaml

    executables = {
        e.name
        for e in metadata.distribution("modal_servo").entry_points
        if e.group == "console_scripts"
    }
    nodes = run("sim_demo.launch.py", bag=str(tmp_path / "bag"))
    assert [n["executable"] for n in nodes] == ["sim_cell", "servo_node", "bag_recorder"]
    assert all(n["package"] == "modal_servo" and n["executable"] in executables for n in nodes)
    assert nodes[1]["name"] == NODE_NAME
    assert set(parameters(nodes[0])) <= set(SIM_PARAMETERS)
    servo_values = load_yaml(nodes[1]["parameters"][0])
    assert servo_values["autostart"] is True and set(servo_values) <= set(PARAMETER_TABLE)
    assert servo_values["frames.camera_frame"] == SIM_PARAMETERS["frames.camera_frame"][0]
    assert parameters(nodes[0])["lockstep"] is False  # as the demo: both on their timers
    assert parameters(nodes[0])["clock"] is True and parameters(nodes[1])["use_sim_time"] is True
    assert servo_values["controller.tick_on_cloud"] is False
    lockstep = run("sim_demo.launch.py", lockstep="true")
    assert parameters(lockstep[0])["lockstep"] is True
    assert load_yaml(lockstep[1]["parameters"][0])["controller.tick_on_cloud"] is True
    assert [n["executable"] for n in run("sim_demo.launch.py")] == ["sim_cell", "servo_node"]


def test_a_launch_argument_left_out_leaves_the_params_files_value(launch_api, tmp_path):
    """The YAML's frames.source, twist_stamped, base frame and clock win over defaults."""
    params = tmp_path / "servo.yaml"
    params.write_text("modal_servo:\n  ros__parameters:\n    frames:\n      source: tf\n"
                      "      base_frame: fr3_link0\n    twist_stamped: true\n")
    nodes = run("servo.launch.py", params_file=str(params), camera_frame="cam",
                camera_to_base="0.5 0 0.6 0 0 0 1")
    servo = [n for n in nodes if n["executable"] == "servo_node"][0]
    given = parameters(servo)
    assert servo["parameters"][0] == str(params)
    assert not {"frames.source", "twist_stamped", "frames.base_frame", "use_sim_time"} & set(given)
    tf = [n for n in nodes if n["package"] == "tf2_ros"][0]
    assert tf["arguments"][-4:] == ["--frame-id", "fr3_link0", "--child-frame-id", "cam"]
    nodes = run("servo.launch.py", params_file=str(params), frames_source="parameter",
                namespace="left", log_level="debug")
    assert parameters(nodes[0])["frames.source"] == "parameter"  # given: it wins
    assert nodes[0]["namespace"] == "left"
    assert nodes[0]["arguments"] == ["--ros-args", "--log-level", "debug"]


def test_launch_overrides_take_only_what_was_given_and_name_a_bad_value():
    from modal_servo.ros.launch_arguments import launch_overrides

    assert launch_overrides({"twist_stamped": "", "frames_source": " ", "base_frame": ""}) == {}
    assert launch_overrides({"twist_stamped": "True", "use_sim_time": "false"}) == {
        "twist_stamped": True, "use_sim_time": False}
    with pytest.raises(ValueError, match="frames_source"):
        launch_overrides({"frames_source": "tff"})
    with pytest.raises(ValueError, match="camera_to_base"):
        launch_overrides({"camera_to_base": "0 0 x 0 0 0 1"})


def test_sim_cells_camera_transform_is_its_camera_pose():
    from scipy.spatial.transform import Rotation

    from modal_servo.core.model.frames import transform_points
    from modal_servo.msgs.messages import transform_matrix
    from modal_servo.ros.sim_cell_node import camera_transform

    pose = np.eye(4)
    pose[:3, :3] = Rotation.from_rotvec([0.3, -1.2, 0.4]).as_matrix()
    pose[:3, 3] = [0.1, -0.25, 0.4]
    tf = camera_transform("base_link", "camera_optical_frame", pose, None)
    assert (tf.header.frame_id, tf.child_frame_id) == ("base_link", "camera_optical_frame")
    point = np.array([[0.01, 0.02, 0.5]])
    np.testing.assert_allclose(transform_points(transform_matrix(tf.transform), point),
                               transform_points(pose, point), atol=1e-12)


def test_the_realsense_moveit_bringup_wires_camera_segmenter_servo_and_moveit(launch_api):
    from modal_servo.core.params import SEGMENTER_DEFAULTS

    executables = {
        e.name
        for e in metadata.distribution("modal_servo").entry_points
        if e.group == "console_scripts"
    }
    for robot, base, ee in (("ur", "base_link", "tool0"), ("fr3", "fr3_link0", "fr3_hand_tcp")):
        actions = run("realsense_moveit.launch.py", robot=robot,
                      camera_link="0.5 0 0.6 0 0.5 0 0.866")
        nodes = {a.get("executable"): a for a in actions if "executable" in a}
        seg, servo = nodes["segmenter_node"], nodes["servo_node"]
        assert {"segmenter_node", "servo_node"} <= executables
        assert set(parameters(seg)) - {"use_sim_time"} <= set(SEGMENTER_DEFAULTS)
        assert set(parameters(servo)) - {"use_sim_time"} <= set(PARAMETER_TABLE)
        camera = ("raw_points", "/camera/camera/depth/color/points")
        assert camera in seg["remappings"]
        assert parameters(seg)["frames.camera_frame"] == "camera_depth_optical_frame"
        # the segmenter's output is the servo's input
        assert dict(seg["remappings"])["points"] == dict(servo["remappings"])["points"]
        values = parameters(servo)
        assert values["frames.base_frame"] == base and values["frames.ee_frame"] == ee
        assert values["frames.source"] == "tf" and values["twist_stamped"] is True
        assert values["moveit.status_topic"] == "/servo_node/status"
        assert ("twist_cmd", "/servo_node/delta_twist_cmds") in servo["remappings"]
        tf = nodes["static_transform_publisher"]
        assert tf["arguments"][-4:] == ["--frame-id", base, "--child-frame-id", "camera_link"]
        timer = [a for a in actions if "period" in a][0]
        call = timer["actions"][0].kwargs["cmd"]
        assert call[3:] == ["/servo_node/switch_command_type",
                            "moveit_msgs/srv/ServoCommandType", "{command_type: 1}"]
    camera = [a for a in actions if "launch_arguments" in a]
    assert len(camera) == 1  # realsense2_camera, with its point cloud on
    assert dict(camera[0]["launch_arguments"])["pointcloud.enable"] == "true"
    assert not [a for a in run("realsense_moveit.launch.py", camera_link="0 0 1 0 0 0 1",
                               start_camera="false") if "launch_arguments" in a]
    with pytest.raises(ValueError, match="camera_link"):
        run("realsense_moveit.launch.py")
