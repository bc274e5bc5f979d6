"""The ament linters a ROS package is held to: ament_flake8 (line length 99) and ament_pep257."""
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PATHS = [str(ROOT / p) for p in ("modal_servo", "test", "launch", "setup.py")]


def lint(module: str) -> subprocess.CompletedProcess:
    """
    Run an ament linter's main on PATHS in a process of its own.

    flake8 forks its workers: forked from this process, once rclpy and Fast DDS threads run in it
    (the node tests), they crashed collecting garbage and the pool re-forked them without end.
    """
    pytest.importorskip(module)
    code = f"import sys; from {module} import main; sys.exit(main(argv={PATHS!r}))"
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=600)


def test_flake8():
    out = lint("ament_flake8.main")
    assert out.returncode == 0, f"flake8 errors:\n{out.stdout[-6000:]}{out.stderr[-2000:]}"


def test_pep257():
    out = lint("ament_pep257.main")
    assert out.returncode == 0, f"pep257 errors:\n{out.stdout[-6000:]}{out.stderr[-2000:]}"
