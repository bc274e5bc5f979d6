"""
config/sros2_policy.xml grants what the nodes really open, and only the operator may start.

The nodes run in-process; their endpoints are read from the ROS graph, so a topic or service
added to a node without its grant fails here (under SROS2's Enforce it would be refused).
"""

import time
import xml.etree.ElementTree as ET

import pytest

rclpy = pytest.importorskip("rclpy")

from modal_servo.core.params import NODE_NAME, config_dir  # noqa: E402

POLICY = config_dir() / "sros2_policy.xml"


# what an action grant stands for: (kind, verb) -> the endpoints under <action>/_action/
ACTION_ENDPOINTS = {
    "execute": {("services", "reply"): ("send_goal", "cancel_goal", "get_result"),
                ("topics", "publish"): ("feedback", "status")},
    "call": {("services", "request"): ("send_goal", "cancel_goal", "get_result"),
             ("topics", "subscribe"): ("feedback", "status")},
}


def grants(enclave: str, node: str) -> dict:
    """
    {(kind, verb): {absolute names}} of one profile, kind topics/services, verb publish...

    An action's grant is read as the services and topics it stands for (ACTION_ENDPOINTS), and
    also kept as ("actions", verb).
    """
    root = ET.parse(POLICY).getroot()
    found = root.findall(f"./enclaves/enclave[@path='{enclave}']/profiles/profile[@node='{node}']")
    assert len(found) == 1, f"{POLICY}: no single profile for node {node} in enclave {enclave}"
    profile = found[0]
    ns = profile.get("ns").rstrip("/")
    out = {}
    for group in profile:
        for verb, allowed in group.attrib.items():
            assert allowed == "ALLOW", f"{POLICY}: {group.tag} {verb}={allowed}"
            names = {
                f"{ns}/{node}/{n.text[2:]}" if n.text.startswith("~/") else f"{ns}/{n.text}"
                for n in group
            }
            out.setdefault((group.tag, verb), set()).update(names)
            if group.tag == "actions":
                for key, parts in ACTION_ENDPOINTS[verb].items():
                    out.setdefault(key, set()).update(
                        f"{name}/_action/{part}" for name in names for part in parts)
    return out


def endpoints(node) -> dict:
    """{(kind, verb): {names}} the node has opened, from the ROS graph."""
    name, ns = node.get_name(), node.get_namespace()
    return {
        ("topics", "publish"): {
            n for n, _ in node.get_publisher_names_and_types_by_node(name, ns)
        },
        ("topics", "subscribe"): {
            n for n, _ in node.get_subscriber_names_and_types_by_node(name, ns)
        },
        ("services", "reply"): {n for n, _ in node.get_service_names_and_types_by_node(name, ns)},
    }


def endpoints_shown(node, expected: set) -> dict:
    """Return endpoints(node) once the graph shows every name of `expected`; destroy the node."""
    try:
        end = time.monotonic() + 10.0  # the graph shows a node's endpoints a moment after
        while not expected <= set().union(*(opened := endpoints(node)).values()):
            if time.monotonic() > end:
                break
            time.sleep(0.1)
    finally:
        node.destroy_node()
    assert expected <= set().union(*opened.values()), "the graph never showed them all"
    return opened


def assert_granted(opened: dict, granted: dict):
    """Fail naming every endpoint opened that the profile does not grant."""
    for key, names in opened.items():
        missing = names - granted.get(key, set())
        assert not missing, f"{key}: not granted {sorted(missing)}"


@pytest.fixture
def ros_args():
    """Initialise rclpy with the given node arguments; shut it down after."""
    yield lambda *args: rclpy.init(args=["--ros-args", *args])
    rclpy.try_shutdown()


def test_servo_node_opens_only_what_its_enclave_grants(ros_args):
    from modal_servo.ros.servo_node import ServoNode

    ros_args("-p", "safety.require_enable:=true", "-p", "twist_stamped:=true")
    node = ServoNode()
    expected = {f"/{NODE_NAME}/start", "/points", "/enable", "/twist_cmd",
                f"/{NODE_NAME}/servo_to_shape/_action/send_goal"}
    opened = endpoints_shown(node, expected)
    assert_granted(opened, grants("/modal_servo/servo", NODE_NAME))


def test_segmenter_node_opens_only_what_its_enclave_grants(ros_args):
    from modal_servo.ros.segmenter_node import SegmenterNode

    ros_args()
    node = SegmenterNode()
    try:
        opened = endpoints(node)
    finally:
        node.destroy_node()
    assert_granted(opened, grants("/modal_servo/sensors", "segmenter"))


def test_task_runner_opens_only_what_its_profile_grants(ros_args):
    from modal_servo.ros.task_runner import TaskRunner

    ros_args()
    node = TaskRunner()
    expected = {"/task_runner/regrasped", "/goal_points",
                "/task_runner/run_task/_action/send_goal",
                f"/{NODE_NAME}/servo_to_shape/_action/feedback"}
    opened = endpoints_shown(node, expected)
    assert_granted(opened, grants("/modal_servo/operator", "task_runner"))


def test_only_the_operator_may_call_the_servo_or_hold_the_deadman():
    from modal_servo.tools.interface_doc import ACTIONS, SERVICES

    triggers = {f"/{NODE_NAME}/{name[2:]}" for name, _ in SERVICES}
    triggers |= {f"/{NODE_NAME}/{name[2:]}/_action/send_goal" for name, _, _ in ACTIONS}
    operator = grants("/modal_servo/operator", "modal_servo_operator")
    assert triggers <= operator[("services", "request")]
    assert "/enable" in operator[("topics", "publish")]
    others = (("/modal_servo/servo", NODE_NAME), ("/modal_servo/sensors", "segmenter"))
    for enclave, node in others:
        other = grants(enclave, node)
        assert not triggers & other.get(("services", "request"), set())
        assert "/enable" not in other.get(("topics", "publish"), set())
