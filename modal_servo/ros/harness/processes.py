"""Child processes of the tools: localhost-only DDS environments, start and stop, memory."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path


def dds_env(domain_id: int | None = None) -> dict:
    """Environment that keeps DDS on this host, with its own domain id."""
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_DOMAIN_ID"] = str(domain_id if domain_id is not None else random.randint(100, 199))
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env


def use_localhost_dds(domain_id: int | None = None, keep_existing: bool = False) -> dict:
    """
    dds_env, applied to this process too (its own rclpy node joins the same domain).

    With keep_existing, an ROS_DOMAIN_ID already set wins over domain_id.
    """
    if keep_existing and os.environ.get("ROS_DOMAIN_ID"):
        domain_id = int(os.environ["ROS_DOMAIN_ID"])
    env = dds_env(domain_id)
    os.environ.update({k: env[k] for k in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID")})
    return env


class Processes:
    """Child processes that are stopped (SIGINT, then SIGKILL) on exit."""

    def __init__(self, env, log_dir: Path):
        self.env, self.log_dir, self.procs = env, log_dir, []

    def start(self, name: str, module: str, *args: str):
        log = open(self.log_dir / f"{name}.log", "w")
        proc = subprocess.Popen(
            [sys.executable, "-m", module, *args],
            env=self.env,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        self.procs.append((name, proc, log))
        return proc

    def check(self):
        for name, proc, _ in self.procs:
            if proc.poll() is not None:
                tail = (self.log_dir / f"{name}.log").read_text()[-2000:]
                raise RuntimeError(f"{name} exited with code {proc.returncode}:\n{tail}")

    def stop(self, timeout: float = 10.0):
        for _, proc, _ in reversed(self.procs):
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        deadline = time.monotonic() + timeout
        for _, proc, log in reversed(self.procs):
            try:
                proc.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            log.close()


def rss_kb(pid="self") -> int:
    """Return the VmRSS of a process (kB) from /proc, 0 when it is gone (bench and soak)."""
    try:
        with open(f"/proc/{pid}/status") as fh:
            return next(int(line.split()[1]) for line in fh if line.startswith("VmRSS:"))
    except (OSError, StopIteration):
        return 0


def child_processes(pid: int) -> list[tuple[int, str]]:
    """Return (pid, command line) of the living children of `pid`, from any of its threads."""
    import glob

    children = []
    for path in glob.glob(f"/proc/{pid}/task/*/children"):
        try:
            with open(path) as fh:
                children += [int(c) for c in fh.read().split()]
        except OSError:
            pass
    found = []
    for child in children:
        try:
            with open(f"/proc/{child}/cmdline", "rb") as fh:
                found.append((child, fh.read().replace(b"\0", b" ").decode(errors="replace")))
        except OSError:
            pass
    return found


def spawned_children(pid: int) -> list[int]:
    """Child processes of `pid` started by multiprocessing's spawn (servo_node's start worker)."""
    return [child for child, command in child_processes(pid) if "spawn_main" in command]
