"""Import direction: only the entry points import the command line."""

import re
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "modal_servo"
IMPORTS_CLI = re.compile(
    r"^\s*(from\s+(\.+|modal_servo\.?)\s*cli\b"
    r"|from\s+\.+\s+import\s+cli\b|import\s+modal_servo\.cli\b)",
    re.M,
)


def test_nothing_below_the_cli_imports_it():
    offenders = [
        str(p.relative_to(PACKAGE))
        for p in PACKAGE.rglob("*.py")
        if p.name not in ("cli.py", "__main__.py") and IMPORTS_CLI.search(p.read_text())
    ]
    assert offenders == []


CORE = (
    "config",
    "controller",
    "feature_noise",
    "features",
    "fit",
    "frames",
    "gate",
    "graph",
    "local_jacobian",
    "metrics",
    "regions",
    "servo",
    "superquadric",
    "tetmesh",
)


def test_the_core_loads_without_rclpy_or_messages():
    """The numpy/scipy core: importing every core module pulls in no ROS module."""
    import subprocess
    import sys

    code = (
        "import sys, numpy as np\n"
        + "".join(f"import modal_servo.{m}\n" for m in CORE)
        + "ros = sorted(m for m in sys.modules if m.split('.')[0] in "
        "('rclpy', 'sensor_msgs', 'geometry_msgs', 'std_msgs', 'rosidl_runtime_py'))\n"
        "print(ros)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout
    assert out.strip() == "[]"
