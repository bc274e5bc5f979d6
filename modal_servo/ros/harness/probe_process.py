"""
Run a benchmark probe (`python -m <module> ...`, printing one JSON line) in a fresh process.

Fast DDS reads its XML profile once per process, so each transport setting needs its own. Also the
one summary every probe and the benchmark give of a latency: latency_stats.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np


def run_probe(module: str, argv: list, fastdds_profile: str | None = None) -> dict:
    """-> the probe's JSON result, with 'fastdds_profile' (the file, or 'default transports')."""
    env = dict(os.environ)
    if fastdds_profile:
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = env["FASTDDS_DEFAULT_PROFILES_FILE"] = (
            fastdds_profile
        )
    else:
        env.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)
        env.pop("FASTDDS_DEFAULT_PROFILES_FILE", None)
    out = subprocess.run(
        [sys.executable, "-m", module, *map(str, argv)],
        env=env,
        stdout=subprocess.PIPE,
        text=True,
        check=True,
    )
    result = json.loads(out.stdout.strip().splitlines()[-1])
    result["fastdds_profile"] = fastdds_profile or "default transports"
    return result


def latency_stats(samples_s) -> dict:
    """Return p50, p99 and max (ms) of durations in seconds; NaN for no durations."""
    a = 1e3 * np.asarray(samples_s, float)
    if a.size == 0:
        return {"p50": float("nan"), "p99": float("nan"), "max": float("nan")}
    return {
        "p50": float(np.percentile(a, 50)),
        "p99": float(np.percentile(a, 99)),
        "max": float(a.max()),
    }
