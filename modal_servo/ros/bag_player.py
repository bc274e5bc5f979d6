"""
bag_player: replay a rosbag2 bag (MCAP, ours or `ros2 bag record`'s) with its recorded timing.

    bag_player BAG [--rate R] [--loop] [--start-offset S] [--topics T ...] [--remap FROM:=TO ...]
               [--clock [HZ]] [--delay S]

Serialized messages are published as recorded, each topic with the QoS it was offered with when
recorded (latched topics stay latched). --clock publishes the bag's time on /clock at HZ (40 by
default, as `ros2 bag play --clock`), for nodes run with use_sim_time. ~/pause and ~/resume
(std_srvs/Trigger) pause the playback and its clock.
"""

from __future__ import annotations

import argparse
import sys
import time

import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger

from ..bag.io import BagError, message_class, read_messages, topic_qos


def to_rclpy_qos(qos_list) -> QoSProfile:
    """Merge the recorded publishers' rosbags Qos list into one subscriber-friendly profile."""
    profile = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST)
    if qos_list:
        q = qos_list[0]
        profile.depth = max(1, int(q.depth))
        profile.reliability = (
            ReliabilityPolicy.BEST_EFFORT
            if q.reliability.name == "BEST_EFFORT"
            else ReliabilityPolicy.RELIABLE
        )
        profile.durability = (
            DurabilityPolicy.TRANSIENT_LOCAL
            if q.durability.name == "TRANSIENT_LOCAL"
            else DurabilityPolicy.VOLATILE
        )
    return profile


class BagPlayer(Node):
    def __init__(self, opts):
        super().__init__("bag_player")
        self.opts = opts
        self.remap = dict(r.split(":=", 1) for r in opts.remap)
        self.topics = set(opts.topics) if opts.topics else None
        self.qos = topic_qos(opts.bag)
        self.publishers_ = {}
        self.clock_pub = self.create_publisher(Clock, "/clock", 10) if opts.clock else None
        self._clock_sent = -1e9  # monotonic s of the last /clock message
        self.paused = False
        self.create_service(Trigger, "~/pause", self._pause)
        self.create_service(Trigger, "~/resume", self._resume)

    def _pause(self, request, response):
        self.paused = True
        response.success, response.message = True, "paused"
        return response

    def _resume(self, request, response):
        self.paused = False
        response.success, response.message = True, "resumed"
        return response

    def _publisher(self, topic, msgtype):
        if topic not in self.publishers_:
            out = self.remap.get(topic, topic)
            self.publishers_[topic] = self.create_publisher(
                message_class(msgtype), out, to_rclpy_qos(self.qos.get(topic, []))
            )
        return self.publishers_[topic]

    def create_all_publishers(self):
        """One publisher per recorded topic (selected ones), before the first message is sent."""
        from ..bag.io import topic_types

        for topic, msgtype in topic_types(self.opts.bag).items():
            if self.topics is None or topic in self.topics:
                self._publisher(topic, msgtype)

    def wait_for_subscribers(self, timeout: float):
        """
        Wait (at most `timeout` s) until some subscriber has matched, then 0.5 s for the rest.

        So the first messages are not sent before anyone listens.
        """
        end = time.monotonic() + timeout
        matched_at = None
        while time.monotonic() < end:
            rclpy.spin_once(self, timeout_sec=0.05)
            if matched_at is None and any(
                p.get_subscription_count() for p in self.publishers_.values()
            ):
                matched_at = time.monotonic()
            if matched_at is not None and time.monotonic() - matched_at > 0.5:
                return

    def play_once(self) -> int:
        """
        Publish every selected message at its recorded time (scaled by --rate).

        Returns the count.
        """
        start_wall = None
        first_stamp = None
        count = 0
        for topic, msgtype, stamp, raw in read_messages(self.opts.bag, self.topics):
            if first_stamp is None:
                first_stamp = stamp
            offset = (stamp - first_stamp) * 1e-9 - self.opts.start_offset
            if offset < 0:
                continue
            if start_wall is None:
                start_wall = time.monotonic()
            while True:
                rclpy.spin_once(self, timeout_sec=0)
                if self.paused:
                    start_wall += 0.01
                    time.sleep(0.01)
                    continue
                self._publish_clock(first_stamp, start_wall)
                wait = start_wall + offset / self.opts.rate - time.monotonic()
                if wait <= 0:
                    break
                time.sleep(min(wait, 0.01))
            self._publisher(topic, msgtype).publish(bytes(raw))
            count += 1
        return count

    def _publish_clock(self, first_stamp: int, start_wall: float):
        """
        /clock at --clock Hz (wall time).

        The bag time reached by now, in ns of the bag's stamps.
        """
        now = time.monotonic()
        if self.clock_pub is None or now - self._clock_sent < 1.0 / self.opts.clock:
            return
        self._clock_sent = now
        bag_ns = first_stamp + int(
            1e9 * (self.opts.start_offset + (now - start_wall) * self.opts.rate)
        )
        c = Clock()
        c.clock.sec, c.clock.nanosec = divmod(bag_ns, 10**9)
        self.clock_pub.publish(c)


def main(args=None):
    rclpy.init(args=args)
    argv = rclpy.utilities.remove_ros_args(args if args is not None else sys.argv)[1:]
    p = argparse.ArgumentParser(prog="bag_player", description=__doc__.split("\n")[0])
    p.add_argument("bag")
    p.add_argument("--rate", type=float, default=1.0)
    p.add_argument("--loop", action="store_true")
    p.add_argument("--start-offset", type=float, default=0.0, help="seconds into the bag to start")
    p.add_argument("--topics", nargs="*", default=None)
    p.add_argument("--remap", nargs="*", default=[], metavar="FROM:=TO")
    p.add_argument(
        "--clock",
        nargs="?",
        type=float,
        const=40.0,
        default=None,
        metavar="HZ",
        help="publish the bag's time on /clock at HZ (default 40) for use_sim_time",
    )
    p.add_argument(
        "--delay",
        type=float,
        default=2.0,
        help="wait up to this many seconds for subscribers before playing",
    )
    opts = p.parse_args(argv)
    if not opts.rate > 0:
        p.error("--rate must be > 0")
    if opts.clock is not None and not opts.clock > 0:
        p.error("--clock must be > 0 Hz")
    code = 0
    node = None
    try:
        node = BagPlayer(opts)
        node.create_all_publishers()
        node.wait_for_subscribers(opts.delay)
        while True:
            n = node.play_once()
            node.get_logger().info(f"played {n} messages from {opts.bag}")
            if not opts.loop or n == 0:
                break
    except BagError as exc:
        print(f"bag_player: {exc}", file=sys.stderr)
        code = 2
    except KeyboardInterrupt:
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
