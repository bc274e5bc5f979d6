"""
Console helpers shared by the commands.

A progress bar, JSON output, and the servo parameters every command takes (--params, --set).
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path


class Progress:
    """One-line progress bar on stderr (off a terminal: a line every 10 % only)."""

    def __init__(self, label: str, width: int = 30):
        self.label, self.width = label, width
        self.tty = sys.stderr.isatty()
        self._last_decile = -1
        self._start = time.perf_counter()

    def __call__(self, fraction: float, text: str = ""):
        fraction = min(max(fraction, 0.0), 1.0)
        decile = int(fraction * 10)
        if not self.tty and decile == self._last_decile:
            return
        self._last_decile = decile
        bar = "#" * int(fraction * self.width)
        line = f"{self.label} [{bar:<{self.width}}] {100 * fraction:5.1f}% {text}"
        sys.stderr.write(("\r" + line) if self.tty else (line + "\n"))
        sys.stderr.flush()

    def done(self):
        if self.tty:
            sys.stderr.write("\n")


def write_json(path, data):
    if path:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(json.dumps(data, indent=2, default=float) + "\n")


def add_servo_arguments(parser):
    """--params and --set: servo parameters a command applies over its own defaults."""
    parser.add_argument(
        "--params",
        help="servo parameters YAML (modal_servo: ros__parameters: ..., as config/servo.yaml)",
    )
    parser.add_argument(
        "--set", action="append", metavar="NAME=VALUE", help="override one servo parameter"
    )


def servo_overrides(args) -> dict:
    """Return flat servo values from args.params (YAML) then args.set (NAME=VALUE), if given."""
    import yaml

    from ...core.params import load_yaml

    values = load_yaml(args.params) if getattr(args, "params", None) else {}
    for item in getattr(args, "set", None) or []:
        name, _, text = item.partition("=")
        values[name.strip()] = yaml.safe_load(text)
    return values
