"""
rosbag2 MCAP bags through rosbags: writer with QoS metadata, tolerant reader, type lookup.

Serialized CDR bytes go straight through (no decode/re-encode on the record path).
"""

from __future__ import annotations

import importlib
from pathlib import Path

from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import Reader, Writer
from rosbags.rosbag2.enums import StoragePlugin
from rosbags.typesys import Stores, get_typestore

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


class BagError(RuntimeError):
    """A bag that cannot be read; the message names the file and what was recovered."""


def message_class(type_name: str):
    """'sensor_msgs/msg/PointCloud2' -> the rclpy message class."""
    pkg, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def _time(duration) -> QosTime:
    ns = int(getattr(duration, "nanoseconds", 0))
    if ns <= 0 or ns >= 2**63 - 1:
        return QosTime(2147483647, 4294967295)  # rosbag2's "infinite"
    return QosTime(ns // 10**9, ns % 10**9)


def rosbags_qos(profile) -> Qos:
    """Convert an rclpy QoSProfile to rosbags Qos for metadata.yaml (offered_qos_profiles)."""
    return Qos(
        history=QosHistory(int(profile.history)),
        depth=int(profile.depth),
        reliability=QosReliability(int(profile.reliability)),
        durability=QosDurability(int(profile.durability)),
        deadline=_time(profile.deadline),
        lifespan=_time(profile.lifespan),
        liveliness=QosLiveliness(int(profile.liveliness)),
        liveliness_lease_duration=_time(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


BAG_VERSION = 9  # rosbag2 metadata version of Jazzy's `ros2 bag record`


def open_writer(path) -> Writer:
    """Open a rosbag2 MCAP writer with Jazzy's metadata version; close it with `close_writer`."""
    path = Path(path)
    if path.exists():
        raise BagError(f"{path}: already exists; choose a new bag folder")
    writer = Writer(path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    return writer


def close_writer(writer: Writer):
    """Close the bag; its metadata.yaml names the distribution (rosbags writes its own name)."""
    writer.close()
    meta = writer.metapath
    meta.write_text(meta.read_text().replace("ros_distro: rosbags", "ros_distro: jazzy"))


def flush(writer: Writer):
    """
    Close the pending MCAP chunk and flush it to disk.

    So a crash loses at most what came since.
    """
    storage = getattr(writer, "storage", None)  # rosbags' McapWriter (no public flush)
    if (
        storage is not None
        and getattr(storage, "chunk", None) is not None
        and storage.chunk.bio.tell()
    ):
        storage.close_chunk()
        storage.bio.flush()


def read_messages(path, topics=None):
    """
    Yield (topic, msgtype, timestamp_ns, raw bytes) in time order.

    Raises BagError naming the file.
    """
    path = Path(path)
    try:
        with Reader(path) as reader:
            conns = [c for c in reader.connections if topics is None or c.topic in topics]
            for conn, timestamp, raw in reader.messages(connections=conns):
                yield conn.topic, conn.msgtype, timestamp, raw
    except BagError:
        raise
    except Exception as exc:  # rosbags raises several error types for damaged bags
        yield from _recover(path, topics, exc)


def _recover(path: Path, topics, error):
    """
    Stream a bag whose metadata.yaml or MCAP summary is missing (recorder killed).

    Read the MCAP records in order up to the first damaged byte.
    """
    from mcap.stream_reader import StreamReader
    from mcap.records import Channel, Message, Schema

    files = sorted(path.glob("*.mcap")) if path.is_dir() else [path]
    if not files:
        raise BagError(f"{path}: not a bag ({error})")
    count = 0
    channels, schemas = {}, {}
    for file in files:
        try:
            with open(file, "rb") as fh:
                for record in StreamReader(fh, skip_magic=False).records:
                    if isinstance(record, Schema):
                        schemas[record.id] = record.name
                    elif isinstance(record, Channel):
                        channels[record.id] = (record.topic, schemas.get(record.schema_id, ""))
                    elif isinstance(record, Message) and record.channel_id in channels:
                        topic, msgtype = channels[record.channel_id]
                        if topics is None or topic in topics:
                            count += 1
                            yield topic, msgtype, record.log_time, record.data
        except (
            Exception
        ) as exc:  # McapError, EOFError, struct.error, ...: whatever the damage raises
            raise BagError(
                f"{file}: damaged after {count} readable messages "
                f"({str(exc) or type(exc).__name__})"
            ) from None


def topic_qos(path) -> dict:
    """Map each topic to the rosbags Qos offered when recorded (empty list when unknown)."""
    try:
        with Reader(Path(path)) as reader:
            return {
                c.topic: list(getattr(c.ext, "offered_qos_profiles", []) or [])
                for c in reader.connections
            }
    except Exception:  # damaged bag: defaults; read_messages reports the damage
        return {}


def topic_types(path) -> dict:
    """Map each topic to its message type name (empty when the metadata cannot be read)."""
    try:
        with Reader(Path(path)) as reader:
            return {c.topic: c.msgtype for c in reader.connections}
    except Exception:  # damaged bag: publishers are made as messages arrive
        return {}
