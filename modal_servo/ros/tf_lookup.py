"""
frames.source = tf.

Transforms from tf2 at a message's stamp (tf2_ros comes with ROS 2 Jazzy, not from PyPI; without it
the node refuses frames.source = tf by name).
"""

from __future__ import annotations

import numpy as np

from ..msgs.messages import transform_matrix


class TfLookup:
    """
    `lookup(target, source, stamp_ns)` -> (4, 4) pose of `source` in `target` at that time.

    Raises LookupError saying why (unknown frame, no data yet, extrapolation). The listener spins
    on its own thread, so that a 500 Hz /tf is not decoded on the control thread and a lookup
    may wait up to `timeout` seconds (frames.tf_timeout) for a transform still on its way.
    """

    def __init__(self, node, timeout: float = 0.0):
        import tf2_ros  # ImportError: the caller names the parameter

        self.buffer = tf2_ros.Buffer(node=node)
        self.listener = tf2_ros.TransformListener(self.buffer, node, spin_thread=True)
        self.timeout = float(timeout)

    def __call__(self, target: str, source: str, stamp_ns: int) -> np.ndarray:
        from rclpy.duration import Duration
        from rclpy.time import Time

        try:
            t = self.buffer.lookup_transform(
                target, source, Time(nanoseconds=stamp_ns), Duration(seconds=self.timeout)
            )
        except (
            Exception
        ) as exc:  # tf2's LookupException, ExtrapolationException, ConnectivityException
            raise LookupError(
                f"no transform {source} -> {target} at {stamp_ns * 1e-9:.3f} s: {exc}"
            ) from exc
        return transform_matrix(t.transform)


def tf_lookup(node, timeout: float = 0.0) -> TfLookup:
    """Make a TfLookup on `node`; a ConfigError naming frames.source if tf2_ros is missing."""
    from ..core.params import ConfigError

    try:
        return TfLookup(node, timeout)
    except ImportError as exc:
        raise ConfigError(
            "frames.source = tf needs the Python tf2_ros (ROS 2 Jazzy's, apt install "
            f"ros-jazzy-tf2-ros-py, then source it); it is not importable here: {exc}"
        ) from exc
