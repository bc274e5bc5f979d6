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
    "tf2_ros": "tf2_ros",
    "launch": "launch",
    "launch_ros": "launch_ros",
    "numpy": "python3-numpy",
    "scipy": "python3-scipy",
    "yaml": "python3-yaml",
    "matplotlib": "python3-matplotlib",
    "open3d": "python3-open3d-pip",
}
KEYLESS = {"skfem": "scikit-fem", "mcap": "mcap", "rosbags": "rosbags"}  # PyPI only, documented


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
    assert {KEYS[m] for m in used if m in KEYS} == listed
    text = (ROOT / "package.xml").read_text()
    requirements = (ROOT / "requirements.txt").read_text().split()
    for module, pypi in KEYLESS.items():
        assert module in used and pypi in text and pypi in requirements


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
    }
    local = {p.stem for p in (ROOT / "test").glob("*.py")}  # the tests' own helper modules
    assert used - local <= set(test_keys), used - local - set(test_keys)
    assert {test_keys[m] for m in used - local} <= listed
