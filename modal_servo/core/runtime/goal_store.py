"""
The goal kept on disk: written at once and atomically, read back after a restart (goal.resume).

One binary little-endian PLY of the goal's points (base frame, m), its frame and the stamp in
header comments, so that any point-cloud tool opens it. It is written to a temporary file in the
same folder and renamed over the old one, so that a crash leaves the old goal or the new one,
never half of either.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

FILE = "goal.ply"


def store_folder(given: str) -> Path:
    """Return goal.store, or $ROS_HOME/modal_servo (~/.ros/modal_servo) when it is empty."""
    if given:
        return Path(given).expanduser()
    return Path(os.environ.get("ROS_HOME") or Path.home() / ".ros") / "modal_servo"


def write_goal(folder: Path, points: np.ndarray, frame_id: str, stamp_ns: int) -> Path:
    """Write the goal (l, 3) atomically; return its path."""
    pts = np.ascontiguousarray(points, dtype="<f4").reshape(-1, 3)
    header = (
        "ply\nformat binary_little_endian 1.0\n"
        f"comment modal_servo goal\ncomment frame_id {frame_id or '-'}\n"
        f"comment stamp_ns {int(stamp_ns)}\n"
        f"element vertex {len(pts)}\nproperty float x\nproperty float y\nproperty float z\n"
        "end_header\n"
    ).encode()
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / FILE
    temporary = folder / f".{FILE}.{os.getpid()}.tmp"
    with open(temporary, "wb") as fh:
        fh.write(header + pts.tobytes())
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(temporary, path)
    return path


def read_goal(folder: Path) -> tuple[np.ndarray, str, int] | None:
    """Return (points (l, 3), frame_id, stamp_ns) of the stored goal, or None if there is none."""
    path = folder / FILE
    if not path.is_file():
        return None
    data = path.read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    lines = data[:end].decode().splitlines()
    frame, stamp, count = "", 0, 0
    for line in lines:
        words = line.split()
        if words[:2] == ["comment", "frame_id"]:
            frame = "" if words[2] == "-" else words[2]
        elif words[:2] == ["comment", "stamp_ns"]:
            stamp = int(words[2])
        elif words[:2] == ["element", "vertex"]:
            count = int(words[2])
    points = np.frombuffer(data, dtype="<f4", count=3 * count, offset=end).reshape(-1, 3)
    return points.astype(float), frame, stamp
