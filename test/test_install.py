"""
A colcon install (not symlinked) finds its own files and runs, with nothing else on the path.

The package is built into a temporary workspace; the installed `sim_cell` runs from another
folder with only the install's site-packages providing modal_servo (the source checkout's
editable install is taken off the import system), and publishes a cloud over DDS.
"""

import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from dds import dds_env, spin_until, stop

rclpy = pytest.importorskip("rclpy")
pytest.importorskip("colcon_core")
from rclpy.qos import qos_profile_sensor_data  # noqa: E402
from sensor_msgs.msg import PointCloud2  # noqa: E402

SOURCE = Path(__file__).resolve().parents[1]
# run a script with modal_servo taken only from `site` (argv: site, script, args...)
ONLY_THE_INSTALL = (
    "import runpy, sys\n"
    "sys.meta_path[:] = [f for f in sys.meta_path if 'editable' not in repr(f).lower()]\n"
    "sys.path.insert(0, sys.argv[1])\n"
    "for name in [n for n in sys.modules if n.split('.')[0] == 'modal_servo']:\n"
    "    del sys.modules[name]\n"
    "sys.argv = sys.argv[2:]\n"
    "runpy.run_path(sys.argv[0], run_name='__main__')\n"
)


@pytest.fixture(scope="module")
def install(tmp_path_factory):
    """Return the install/modal_servo folder of a fresh colcon build of this checkout."""
    ws = tmp_path_factory.mktemp("ws")
    shutil.copytree(
        SOURCE, ws / "src" / "modal_servo",
        ignore=shutil.ignore_patterns(".venv", ".git", "build", "install", "log", "__pycache__"),
    )
    done = subprocess.run(
        [sys.executable, "-m", "colcon", "build", "--packages-select", "modal_servo"],
        cwd=ws, capture_output=True, text=True, timeout=300,
    )
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    return ws / "install" / "modal_servo"


def installed(install: Path, script: str, *args: str) -> list:
    site = next((install / "lib").glob("python3*/site-packages"))
    return [sys.executable, "-c", ONLY_THE_INSTALL, str(site),
            str(install / "lib" / "modal_servo" / script), *args]


def test_the_installed_package_finds_its_config_from_anywhere(install, tmp_path):
    env = dict(dds_env(), AMENT_PREFIX_PATH=str(install))
    probe = (
        "from modal_servo.core.params import config_dir\n"
        "import modal_servo, sys\n"
        "print(modal_servo.__file__)\n"
        "print(config_dir())\n"
    )
    script = tmp_path / "probe.py"
    script.write_text(probe)
    site = next((install / "lib").glob("python3*/site-packages"))
    out = subprocess.run(
        [sys.executable, "-c", ONLY_THE_INSTALL, str(site), str(script)],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=60,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    module, config = out.stdout.split()
    assert Path(module).is_relative_to(install) and not Path(module).is_relative_to(SOURCE)
    assert Path(config) == install / "share" / "modal_servo" / "config"


def test_the_installed_command_line_has_every_command(install, tmp_path):
    from modal_servo.cli import COMMANDS

    done = subprocess.run(installed(install, "modal-servo", "--help"), cwd=tmp_path,
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr[-2000:]
    assert all(command in done.stdout for command, _, _ in COMMANDS)


def test_the_installed_demo_processes_run(install, tmp_path, ros):
    """The installed sim_cell publishes a cloud, servo_node its status; bag_recorder records."""
    from std_msgs.msg import String

    node, executor = ros
    clouds, statuses = [], []
    node.create_subscription(PointCloud2, "points", clouds.append, qos_profile_sensor_data)
    node.create_subscription(String, "/modal_servo/status", statuses.append, 10)
    env = dict(dds_env(), AMENT_PREFIX_PATH=str(install))
    procs = [
        subprocess.Popen(installed(install, exe), cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                         stderr=subprocess.STDOUT, text=True, start_new_session=True)
        for exe in ("sim_cell", "servo_node")
    ]
    bag = tmp_path / "bag"
    procs.append(subprocess.Popen(
        installed(install, "bag_recorder", "-o", str(bag), "/points"), cwd=tmp_path, env=env,
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True))
    try:
        got = spin_until(executor, lambda: (clouds and statuses)
                         or any(p.poll() is not None for p in procs), 90.0)
        time.sleep(0.1)
    finally:
        for proc in procs:
            stop(proc)
    output = "\n".join(proc.stdout.read()[-2000:] for proc in procs)
    assert got and clouds and statuses, output
    assert clouds[0].width * clouds[0].height > 100
    assert (bag / "metadata.yaml").is_file(), output  # closed cleanly on SIGINT
