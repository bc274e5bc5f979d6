"""
Import direction: the layers of modal_servo and what each may use.

core (numpy/scipy) <- msgs (message <-> numpy) and sim (the simulated cell) <- bag (rosbag2
files, offline replay) <- ros (rclpy nodes) <- tools (demo, bench, study, soak, sweep) <- cli
(argparse). Inside core: runtime (ShapeServo, session, status) -> control (the laws, noise, gate)
-> model (graph, features, frames) -> params (the parameter table); perception (the segmenter,
its defaults from params) stands apart from the rest. Inside sim: cells (scenarios, the loop) ->
physics (FEM, objects, camera). Inside ros: harness (probes, the demo driver, process helpers) ->
the nodes. Nothing imports the command line, and the core imports no ROS module.
"""

import ast
import subprocess
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "modal_servo"
CORE = {"core.params", "core.model", "core.control", "core.runtime", "core.perception"}
SIM = {"sim.physics", "sim.cells"}
ROS_ROOMS = {"ros", "ros.harness"}
MAY_USE = {  # layer -> the package's layers its modules may import
    "core.params": {"core.params"},
    "core.model": {"core.model", "core.params"},
    "core.control": {"core.control", "core.model", "core.params"},
    "core.runtime": {"core.runtime", "core.control", "core.model", "core.params"},
    "core.perception": {"core.perception", "core.params"},
    "core": CORE,  # core/__init__.py: what the rooms hold
    "msgs": CORE | {"msgs"},
    "sim": CORE | SIM,
    "sim.physics": CORE | {"sim.physics"},
    "sim.cells": CORE | SIM,
    "bag": CORE | {"msgs", "bag"},
    "ros": CORE | SIM | {"msgs", "bag", "ros"},
    "ros.harness": CORE | SIM | ROS_ROOMS | {"msgs", "bag"},
    "tools": CORE | SIM | ROS_ROOMS | {"msgs", "bag", "tools"},
    "cli": CORE | SIM | ROS_ROOMS | {"msgs", "bag", "tools"},
    "__main__": {"cli"},
}
ROOMED = ("core", "sim", "ros")  # layers split into rooms (subpackages)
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


def room(parts) -> str:
    """Return the layer of a module's dotted parts under modal_servo ('core.model', 'tools')."""
    if parts[0] in ROOMED and len(parts) > 1 and f"{parts[0]}.{parts[1]}" in MAY_USE:
        return f"{parts[0]}.{parts[1]}"
    return parts[0]


def layer(path: Path) -> str:
    return room(path.relative_to(PACKAGE).with_suffix("").parts)


def imported_layers(path: Path):
    """(layer of modal_servo each import reaches, top-level names of the other imports)."""
    mine, others = set(), set()
    here = path.relative_to(PACKAGE.parent).with_suffix("").parts[:-1]
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level:
            base = here[: len(here) - (node.level - 1)]
            target = list(base) + (node.module.split(".") if node.module else [])
            mine |= {room(t[1:]) for t in [target + [a.name] for a in node.names] if len(t) > 1}
        elif isinstance(node, ast.ImportFrom) and node.module:
            parts = node.module.split(".")
            if parts[0] == "modal_servo" and len(parts) > 1:
                mine |= {room(parts[1:] + [a.name]) for a in node.names}
            else:
                others.add(parts[0])
        elif isinstance(node, ast.Import):
            for a in node.names:
                parts = a.name.split(".")
                if parts[0] == "modal_servo" and len(parts) > 1:
                    mine.add(room(parts[1:]))
                else:
                    others.add(parts[0])
    return mine, others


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


def test_every_folder_of_modules_is_a_package():
    """A folder without __init__.py imports from a checkout but is left out of an install."""
    folders = {p.parent for p in PACKAGE.rglob("*.py")}
    assert sorted(str(f.relative_to(PACKAGE)) for f in folders
                  if not (f / "__init__.py").exists()) == []


MAX_FUNCTION_LINES = 60
MAX_MODULES_PER_FOLDER = 12  # modules beside a folder's __init__.py


def test_no_function_is_longer_than_a_screen():
    """Every function and method of the package, its signature and docstring included."""
    long = []
    for path in PACKAGE.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                lines = node.end_lineno - node.lineno + 1
                if lines > MAX_FUNCTION_LINES:
                    long.append(f"{path.relative_to(PACKAGE)}:{node.lineno} {node.name} {lines}")
    assert long == []


def test_no_folder_is_crowded():
    """A folder of more modules than this wants splitting by concept, as core/ was."""
    folders = {p.parent for p in PACKAGE.rglob("*.py")}
    crowded = {str(f.relative_to(PACKAGE)): n for f in folders
               if (n := len([p for p in f.glob("*.py") if p.name != "__init__.py"]))
               > MAX_MODULES_PER_FOLDER}
    assert crowded == {}
