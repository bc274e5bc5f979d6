"""The ament linters a ROS package is held to: ament_flake8 (line length 99) and ament_pep257."""
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PATHS = [str(ROOT / p) for p in ("modal_servo", "test", "launch", "setup.py")]


def test_flake8():
    main = pytest.importorskip("ament_flake8.main")
    rc, errors = main.main_with_errors(argv=PATHS)
    assert rc == 0, f"{len(errors)} flake8 errors:\n" + "\n".join(errors)


def test_pep257():
    main = pytest.importorskip("ament_pep257.main")
    assert main.main(argv=PATHS) == 0, "pep257 errors (printed above)"
