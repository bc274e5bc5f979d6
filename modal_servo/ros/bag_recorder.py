"""
bag_recorder: record topics from the live graph into a rosbag2 bag with MCAP storage.

    bag_recorder -o BAG_DIR [TOPIC ...]        (no topics: everything that appears)

Keeps each topic's type and offered QoS, receive timestamps (on the node clock: /clock under
use_sim_time), and the serialized bytes as they arrived. Callbacks only queue; a writer thread
writes, so large clouds never hold up other topics. Chunks are flushed to disk every second (a
SIGKILL loses at most that second; read_messages reads the rest); SIGINT/SIGTERM finalise the bag
cleanly. A write that fails (a full disk) stops the recording, not the node: the error is on
`~/status` (JSON) and `/diagnostics` each second, and the exit code is 1.
"""

from __future__ import annotations

import argparse
import json
import queue
import signal
import sys
import threading
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import String

from ..bag.io import (
    TYPESTORE,
    BagError,
    close_writer,
    flush,
    message_class,
    open_writer,
    rosbags_qos,
)

SKIP = {"/rosout", "/parameter_events"}


class BagRecorder(Node):
    def __init__(self, output: str, topics: list[str]):
        super().__init__("bag_recorder")
        self.wanted = {t if t.startswith("/") else "/" + t for t in topics}
        self.writer = open_writer(output)
        self.output = output
        self.connections = {}  # topic -> rosbags connection
        self.counts = {}
        self.problem = ""  # why the recording stopped (a write failed), once it has
        self.status_pub = self.create_publisher(String, "~/status", 10)
        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        # discovery and reports run on the steady clock: a /clock that stands still (use_sim_time
        # while a simulation is busy) must not stop the recording from finding its topics
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(1.0, self._report, clock=steady)
        self.pending = (
            queue.SimpleQueue()
        )  # (connection, receive stamp ns, bytes), or None to finish
        self.writer_thread = threading.Thread(
            target=self._write_loop, name="bag_writer", daemon=True
        )
        self.writer_thread.start()
        self.create_timer(0.2, self._discover, clock=steady)
        self._discover()

    def _discover(self):
        for topic, types in self.get_topic_names_and_types():
            if (
                topic in self.connections
                or topic in SKIP
                or (self.wanted and topic not in self.wanted)
            ):
                continue
            type_name = types[0]
            if type_name not in TYPESTORE.types:
                self.get_logger().warning(f"not recording {topic}: unknown type {type_name}")
                self.connections[topic] = None
                continue
            infos = self.get_publishers_info_by_topic(topic)
            if not infos:
                continue
            offered = [i.qos_profile for i in infos]
            qos = QoSProfile(depth=1000)
            qos.reliability = (
                ReliabilityPolicy.RELIABLE
                if all(q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
                else ReliabilityPolicy.BEST_EFFORT
            )
            qos.durability = (
                DurabilityPolicy.TRANSIENT_LOCAL
                if all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
                else DurabilityPolicy.VOLATILE
            )
            conn = self.writer.add_connection(
                topic,
                type_name,
                typestore=TYPESTORE,
                offered_qos_profiles=[rosbags_qos(q) for q in offered],
            )
            self.connections[topic] = conn
            self.counts[topic] = 0
            self.create_subscription(
                message_class(type_name),
                topic,
                lambda raw, c=conn, t=topic: self._on_message(c, t, raw),
                qos,
                raw=True,
            )
            self.get_logger().info(f"recording {topic} [{type_name}]")

    def _on_message(self, conn, topic, raw: bytes):
        if self.problem:  # nothing is queued once the recording has stopped
            return
        # the node clock: wall time, or /clock under use_sim_time (ros2 bag record --use-sim-time)
        self.pending.put((conn, self.get_clock().now().nanoseconds, raw))
        self.counts[topic] += 1

    def _write_loop(self):
        """Write in arrival order and flush a chunk every second (the writer's only user)."""
        next_flush = time.monotonic() + 1.0
        while True:
            try:
                item = self.pending.get(timeout=max(0.0, next_flush - time.monotonic()))
            except queue.Empty:
                item = ()
            if item is None:
                return
            try:
                if item and not self.problem:
                    self.writer.write(*item)
                if time.monotonic() >= next_flush and not self.problem:
                    flush(self.writer)
                    next_flush = time.monotonic() + 1.0
            except OSError as exc:  # a full disk, a quota, a lost mount
                self.problem = f"recording stopped, the bag is read up to its last chunk: {exc}"
                self.get_logger().error(self.problem)

    def _report(self):
        """Publish the recording's state on ~/status and /diagnostics (each second)."""
        total = sum(self.counts.values())
        state = {"recording": not self.problem, "output": self.output, "messages": total,
                 "topics": len(self.counts), "problem": self.problem}
        self.status_pub.publish(String(data=json.dumps(state)))
        status = DiagnosticStatus(
            level=DiagnosticStatus.ERROR if self.problem else DiagnosticStatus.OK,
            name="bag_recorder: recording",
            message=self.problem or f"{total} messages on {len(self.counts)} topics",
            hardware_id=self.output,
            values=[KeyValue(key=k, value=str(v)) for k, v in state.items()],
        )
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(array)

    def close(self):
        self.pending.put(None)
        self.writer_thread.join()
        try:
            close_writer(self.writer)
        except OSError as exc:
            self.problem = self.problem or f"the bag could not be closed: {exc}"
        total = sum(self.counts.values())
        self.get_logger().info(f"bag {self.output}: {total} messages on {len(self.counts)} topics")
        if self.problem:
            self.get_logger().error(self.problem)


def main(args=None):
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    argv = rclpy.utilities.remove_ros_args(args if args is not None else sys.argv)[1:]
    parser = argparse.ArgumentParser(prog="bag_recorder", description=__doc__.split("\n")[0])
    parser.add_argument("-o", "--output", required=True, help="bag folder to create")
    parser.add_argument("topics", nargs="*", help="topics to record (default: all)")
    opts = parser.parse_args(argv)
    try:
        node = BagRecorder(opts.output, opts.topics)
    except BagError as exc:
        print(f"bag_recorder: {exc}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    stop = {"now": False}

    def on_signal(signum, frame):
        stop["now"] = True

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    try:
        while rclpy.ok() and not stop["now"]:
            rclpy.spin_once(node, timeout_sec=0.1)
    finally:
        node.close()
        node.destroy_node()
        rclpy.try_shutdown()
    return 1 if node.problem else 0


if __name__ == "__main__":
    sys.exit(main())
