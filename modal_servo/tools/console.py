"""
Console helpers shared by the command line and the tools it runs.

A progress bar and JSON output (the command line parses --params / --set itself, so the tools
take plain values and never import it).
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
