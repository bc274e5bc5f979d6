"""
Import direction: the layers of modal_servo and what each may use.

core (numpy/scipy: graph, features, control laws, ShapeServo) <- msgs (message <-> numpy) and sim
(the simulated cell) <- bag (rosbag2 files, offline replay) <- ros (rclpy nodes) <- tools (demo,
bench, study, soak, sweep, probes) <- cli (argparse). Nothing imports the command line, and the
core imports no ROS module.
"""

import ast
import subprocess
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "modal_servo"
MAY_USE = {  # layer -> the package's layers its modules may import
    "core": {"core"},
    "msgs": {"core", "msgs"},
    "sim": {"core", "sim"},
    "bag": {"core", "msgs", "bag"},
    "ros": {"core", "msgs", "sim", "bag", "ros"},
    "tools": {"core", "msgs", "sim", "bag", "ros", "tools"},
    "cli": {"core", "msgs", "sim", "bag", "ros", "tools"},
    "__main__": {"cli"},
}
ROS = (
    "rclpy",
    "sensor_msgs",
    "geometry_msgs",
    "std_msgs",
    "std_srvs",
    "diagnostic_msgs",
    "rosgraph_msgs",
    "rcl_interfaces",
    "tf2_ros",
    "rosidl_runtime_py",
    "modal_servo_interfaces",
)


def layer(path: Path) -> str:
    rel = path.relative_to(PACKAGE)
    return rel.parts[0] if len(rel.parts) > 1 else rel.stem


def imported_layers(path: Path):
    """(layer of modal_servo each import reaches, top-level names of the other imports)."""
    mine, others = set(), set()
    here = path.relative_to(PACKAGE.parent).with_suffix("").parts[:-1]
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level:
            base = here[: len(here) - (node.level - 1)]
            target = list(base) + (node.module.split(".") if node.module else [])
            names = [target + [a.name] for a in node.names] if len(target) == 1 else [target]
            mine |= {t[1] for t in names if len(t) > 1}
        elif isinstance(node, ast.ImportFrom) and node.module:
            parts = node.module.split(".")
            (
                mine.add(parts[1])
                if parts[0] == "modal_servo" and len(parts) > 1
                else others.add(parts[0])
            )
        elif isinstance(node, ast.Import):
            for a in node.names:
                parts = a.name.split(".")
                (
                    mine.add(parts[1])
                    if parts[0] == "modal_servo" and len(parts) > 1
                    else others.add(parts[0])
                )
    return {m.removesuffix(".py") for m in mine}, others


def test_every_module_imports_only_the_layers_below_it():
    offenders = []
    for path in sorted(PACKAGE.rglob("*.py")):
        if path.name == "__init__.py" and path.parent == PACKAGE:
            continue
        mine, _ = imported_layers(path)
        bad = mine - MAY_USE[layer(path)]
        if bad:
            offenders.append(f"{path.relative_to(PACKAGE)} ({layer(path)}) imports {sorted(bad)}")
    assert offenders == []


def test_nothing_imports_the_command_line():
    offenders = [
        str(p.relative_to(PACKAGE))
        for p in PACKAGE.rglob("*.py")
        if p.name != "__main__.py" and "cli" in imported_layers(p)[0]
    ]
    assert offenders == []


def test_rclpy_only_in_the_ros_shell():
    """Core and sim import no ROS module at all; msgs, bag and tools no rclpy (messages only)."""
    offenders = []
    for name in ("core", "sim", "msgs", "bag", "tools"):
        for path in (PACKAGE / name).rglob("*.py"):
            _, others = imported_layers(path)
            forbidden = set(ROS) if name in ("core", "sim") else {"rclpy"}
            bad = others & forbidden
            if bad:
                offenders.append(f"{path.relative_to(PACKAGE)}: {sorted(bad)}")
    for path in (PACKAGE / "cli.py", PACKAGE / "__main__.py"):
        if "rclpy" in imported_layers(path)[1]:
            offenders.append(f"{path.name}: rclpy")
    assert offenders == []


def test_the_core_loads_without_rclpy_or_messages():
    """Importing every core module pulls in no ROS module (they are loaded, not only parsed)."""
    modules = sorted(
        "modal_servo." + ".".join(p.relative_to(PACKAGE.parent).with_suffix("").parts[1:])
        for p in (PACKAGE / "core").rglob("*.py")
        if p.name != "__init__.py"
    )
    code = (
        "import sys\n"
        + "".join(f"import {m}\n" for m in modules)
        + f"print(sorted(m for m in sys.modules if m.split('.')[0] in {ROS!r}))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout
    assert out.strip() == "[]"
