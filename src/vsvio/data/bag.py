"""ROS 1 (``.bag``) and ROS 2 (sqlite3 ``.db3`` or ``.mcap``) bags, read through rosbags.

vsvio has no bag reader of its own: :class:`rosbags.highlevel.AnyReader` opens every format
and deserialises with the message definitions stored in the bag. This module turns three
topics into :class:`~vsvio.data.streams.SensorStreams`:

* the camera, ``sensor_msgs/Image`` (``mono8``, ``rgb8``, ``bgr8``, ``rgba8``, ``bgra8``,
  ``mono16``) or ``sensor_msgs/CompressedImage`` (JPEG or PNG);
* the IMU, ``sensor_msgs/Imu``;
* optionally the ground truth, ``geometry_msgs/PoseStamped``, ``TransformStamped``,
  ``PoseWithCovarianceStamped`` or ``nav_msgs/Odometry``.

Times are the messages' header stamps (the sensor's clock), or with ``Stamps.RECEIVE`` the
times the bag recorded them. :func:`read_bag` is the first pass (stamps, IMU, poses; it
checks every image's encoding); :func:`iter_images` is the second, which decodes only the
frames an import keeps.
"""

from __future__ import annotations

import io
import logging
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import Any

import numpy as np

from vsvio.data.sequence import grey16_to_uint8
from vsvio.data.streams import NS, GroundTruth, SensorStreams
from vsvio.errors import DataError, VSVIOError

logger = logging.getLogger(__name__)

IMAGE = "sensor_msgs/msg/Image"
COMPRESSED = "sensor_msgs/msg/CompressedImage"
IMU = "sensor_msgs/msg/Imu"
POSE_TYPES = (
    "geometry_msgs/msg/PoseStamped",
    "geometry_msgs/msg/PoseWithCovarianceStamped",
    "geometry_msgs/msg/TransformStamped",
    "nav_msgs/msg/Odometry",
)
#: raw encoding → (channels, bytes per channel, stored as BGR). 8UC1/8UC3 follow OpenCV.
RAW_ENCODINGS: dict[str, tuple[int, int, bool]] = {
    "mono8": (1, 1, False),
    "8uc1": (1, 1, False),
    "rgb8": (3, 1, False),
    "bgr8": (3, 1, True),
    "8uc3": (3, 1, True),
    "rgba8": (4, 1, False),
    "bgra8": (4, 1, True),
    "mono16": (1, 2, False),
    "16uc1": (1, 2, False),
}
COMPRESSED_FORMATS = ("jpeg", "jpg", "png")
CLOCK_JUMP_S = 0.5  # header and receive clocks that move apart by more than this jumped
INSTALL_HINT = 'reading ROS bags needs the rosbags package: pip install -e ".[ros]" from a clone'


class Stamps(str, Enum):
    """Which time a message is placed at."""

    HEADER = "header"  # header.stamp: when the sensor measured it
    RECEIVE = "receive"  # when the recorder wrote it to the bag


@dataclass
class ClockJump:
    """A step in the offset between a topic's header stamps and its receive times."""

    topic: str
    message: int
    at_s: float  # header time of the message, seconds after the first camera frame
    jump_s: float


@dataclass
class BagStreams:
    """What the first pass over a bag found.

    Attributes:
        streams: camera, IMU and ground-truth streams, in nanoseconds of the chosen clock.
        image_messages: ``(N,)`` ordinal, among the camera topic's messages, of each frame.
        topics: every topic of the bag → its message type.
        clock_jumps: header/receive clock jumps on the three topics.
        duplicates: topic → messages dropped because they repeat the previous stamp.
    """

    streams: SensorStreams
    image_messages: np.ndarray
    topics: dict[str, str]
    clock_jumps: list[ClockJump] = field(default_factory=list)
    duplicates: dict[str, int] = field(default_factory=dict)


def _require_rosbags() -> None:
    try:
        import rosbags  # noqa: F401
    except ImportError:
        raise DataError(INSTALL_HINT) from None


def _why(exc: Exception) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) < 200 else text[:197] + "…"


@contextmanager
def open_bag(path: str | Path) -> Iterator[Any]:
    """An open :class:`rosbags.highlevel.AnyReader`; unreadable bags are :class:`DataError`.

    ``path`` is a ROS 1 ``.bag`` file, a ROS 2 bag folder (with ``metadata.yaml``), or a bare
    ``.db3`` / ``.mcap`` file.
    """
    _require_rosbags()
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    path = Path(path)
    if not path.exists():
        raise DataError(f"{path}: bag does not exist")
    try:
        # Bags written before ROS 2 Iron carry no message definitions: fall back to the
        # standard ones (sensor_msgs and geometry_msgs have not changed).
        reader = AnyReader([path], default_typestore=get_typestore(Stores.LATEST))
        reader.open()
    except Exception as exc:  # rosbags, sqlite and mcap raise many types for a bad file
        raise DataError(f"{path}: cannot read bag ({_why(exc)})") from None
    try:
        yield reader
    finally:
        try:
            reader.close()
        except Exception:  # closing a damaged bag may fail again; the error is reported
            logger.debug("closing %s failed", path, exc_info=True)


def _messages(reader: Any, connections: list, path: Path) -> Iterator[tuple[Any, int, Any]]:
    """``(connection, receive ns, message)``; a damaged record is a :class:`DataError`."""
    stream = reader.messages(connections=connections)
    count = 0
    while True:
        try:
            connection, receive_ns, raw = next(stream)
            message = reader.deserialize(raw, connection.msgtype)
        except StopIteration:
            return
        except VSVIOError:
            raise
        except Exception as exc:  # a truncated chunk or a corrupt page surfaces here
            raise DataError(f"{path}: cannot read message {count} ({_why(exc)})") from None
        count += 1
        yield connection, int(receive_ns), message


def _stamp_ns(message: Any) -> int:
    stamp = message.header.stamp
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _pose(message: Any, msgtype: str) -> tuple[list[float], list[float]]:
    if msgtype == "geometry_msgs/msg/TransformStamped":
        t, q = message.transform.translation, message.transform.rotation
    else:
        pose = message.pose.pose if msgtype != "geometry_msgs/msg/PoseStamped" else message.pose
        t, q = pose.position, pose.orientation
    return [t.x, t.y, t.z], [q.x, q.y, q.z, q.w]


def _check_encoding(message: Any, msgtype: str, where: str) -> None:
    if msgtype == IMAGE:
        if message.encoding.lower() not in RAW_ENCODINGS:
            raise DataError(
                f"{where}: unsupported image encoding {message.encoding!r} "
                f"(supported: {', '.join(RAW_ENCODINGS)}, or sensor_msgs/CompressedImage)"
            )
        return
    fmt = message.format.lower()
    if "compresseddepth" in fmt or not any(f in fmt for f in COMPRESSED_FORMATS):
        raise DataError(
            f"{where}: unsupported compressed image format {message.format!r} (JPEG or PNG)"
        )


def _clean_stamps(
    topic: str, header: np.ndarray, receive: np.ndarray, stamps: Stamps, where: str
) -> tuple[np.ndarray, np.ndarray, int]:
    """``(ns, kept message ordinals, duplicates)`` of one topic; refuses what goes back."""
    if stamps is Stamps.HEADER and not header.any():
        raise DataError(
            f"{where}: {topic} has no header stamps (all zero); use --stamps receive to take "
            "the bag's receive times"
        )
    ns = header if stamps is Stamps.HEADER else receive
    steps = np.diff(ns)
    back = np.flatnonzero(steps < 0)
    if back.size:
        k = int(back[0]) + 1
        raise DataError(
            f"{where}: {topic} {stamps.value} stamps go back by {-steps[k - 1] * NS:.6f} s at "
            f"message {k} (a clock jump); cannot align it"
            + (" (--stamps receive uses the bag's times)" if stamps is Stamps.HEADER else "")
        )
    keep = np.concatenate([[True], steps > 0])
    return ns[keep], np.flatnonzero(keep), int((~keep).sum())


def read_bag(
    path: str | Path,
    image_topic: str,
    imu_topic: str,
    gt_topic: str | None = None,
    stamps: str | Stamps = Stamps.HEADER,
) -> BagStreams:
    """First pass: the camera stamps, the IMU and the ground truth of a bag.

    Raises:
        DataError: a bag that cannot be read, a missing topic or one of the wrong type, a
            topic without messages, an unsupported image encoding, non-finite IMU values,
            or stamps that go back in time.
    """
    try:
        stamps = Stamps(stamps)
    except ValueError:
        raise DataError(f"--stamps {stamps!r}: choose header or receive") from None
    path = Path(path)
    wanted = {image_topic: (IMAGE, COMPRESSED), imu_topic: (IMU,)}
    if gt_topic is not None:
        wanted[gt_topic] = POSE_TYPES
    with open_bag(path) as reader:
        topics = {name: str(info.msgtype) for name, info in reader.topics.items()}
        for topic, types in wanted.items():
            if topic not in topics:
                have = ", ".join(f"{t} ({m.rsplit('/', 1)[-1]})" for t, m in sorted(topics.items()))
                raise DataError(f"{path}: no topic {topic!r} (the bag has: {have or 'none'})")
            if topics[topic] not in types:
                raise DataError(
                    f"{path}: topic {topic!r} is {topics[topic]}, expected " + " or ".join(types)
                )
        header: dict[str, list[int]] = {t: [] for t in wanted}
        receive: dict[str, list[int]] = {t: [] for t in wanted}
        imu_values: list[list[float]] = []
        positions: list[list[float]] = []
        quats: list[list[float]] = []
        connections = [c for c in reader.connections if c.topic in wanted]
        for connection, receive_ns, message in _messages(reader, connections, path):
            topic = connection.topic
            if topic == image_topic:
                where = f"{path}: {topic} message {len(header[topic])}"
                _check_encoding(message, connection.msgtype, where)
            elif topic == imu_topic:
                a, w = message.linear_acceleration, message.angular_velocity
                imu_values.append([a.x, a.y, a.z, w.x, w.y, w.z])
            else:
                p, q = _pose(message, connection.msgtype)
                positions.append(p)
                quats.append(q)
            header[topic].append(_stamp_ns(message))
            receive[topic].append(receive_ns)

    for topic in wanted:
        if not header[topic]:
            raise DataError(f"{path}: topic {topic!r} has no messages")
    cleaned, duplicates, jumps = {}, {}, []
    for topic in wanted:
        h = np.asarray(header[topic], dtype=np.int64)
        r = np.asarray(receive[topic], dtype=np.int64)
        ns, kept, dup = _clean_stamps(topic, h, r, stamps, str(path))
        cleaned[topic] = (ns, kept)
        if dup:
            duplicates[topic] = dup
            logger.warning("%s: %s repeats a stamp %d time(s); kept the first", path, topic, dup)
        if stamps is Stamps.HEADER:
            offset = np.diff(r - h)
            for k in np.flatnonzero(np.abs(offset) > CLOCK_JUMP_S / NS):
                jumps.append(ClockJump(topic, int(k) + 1, float(h[k + 1]), float(offset[k] * NS)))
    frame_ns, image_messages = cleaned[image_topic]
    for jump in jumps:
        jump.at_s = float((jump.at_s - frame_ns[0]) * NS)
        logger.warning(
            "%s: %s clock jump of %+.3f s at message %d (%.3f s)",
            path,
            jump.topic,
            jump.jump_s,
            jump.message,
            jump.at_s,
        )
    imu_ns, imu_kept = cleaned[imu_topic]
    imu = np.asarray(imu_values, dtype=np.float64)[imu_kept]
    bad = np.flatnonzero(~np.isfinite(imu).all(axis=1))
    if bad.size:
        raise DataError(
            f"{path}: {imu_topic} message {int(imu_kept[bad[0]])}: non-finite IMU value"
        )
    gt = None
    if gt_topic is not None:
        gt_ns, gt_kept = cleaned[gt_topic]
        gt = GroundTruth(
            gt_ns,
            np.asarray(positions)[gt_kept],
            np.asarray(quats)[gt_kept],
            source=f"{path}: {gt_topic}",
        )
    streams = SensorStreams(frame_ns, imu_ns, imu, gt, source=str(path))
    return BagStreams(streams, image_messages, topics, jumps, duplicates)


def iter_images(
    path: str | Path, image_topic: str, ordinals: Iterable[int]
) -> Iterator[np.ndarray]:
    """Second pass: decode the camera messages ``ordinals`` (increasing), in that order.

    Yields:
        ``(H, W)`` (grey) or ``(H, W, 3)`` (RGB) uint8 arrays.
    """
    path = Path(path)
    wanted = sorted(set(int(k) for k in ordinals))
    if not wanted:
        return
    with open_bag(path) as reader:
        connections = [c for c in reader.connections if c.topic == image_topic]
        position = 0
        for k, (connection, _, message) in enumerate(_messages(reader, connections, path)):
            if k != wanted[position]:
                continue
            yield decode_image(message, connection.msgtype, f"{path}: {image_topic} message {k}")
            position += 1
            if position == len(wanted):
                return
    raise DataError(f"{path}: {image_topic} has fewer messages than the first pass found")


def decode_image(message: Any, msgtype: str, where: str) -> np.ndarray:
    """One ``sensor_msgs/Image`` or ``CompressedImage`` → ``(H, W)`` or ``(H, W, 3)`` uint8.

    16-bit grey keeps its high byte (:func:`~vsvio.data.sequence.grey16_to_uint8`); BGR
    becomes RGB and alpha is dropped.
    """
    _check_encoding(message, msgtype, where)
    if msgtype == COMPRESSED:
        from PIL import Image

        try:
            with Image.open(io.BytesIO(bytes(message.data))) as img:
                img.load()
                return pil_pixels(img, where)
        except (OSError, SyntaxError, ValueError) as exc:
            raise DataError(f"{where}: cannot decode compressed image ({_why(exc)})") from None
    channels, size, bgr = RAW_ENCODINGS[message.encoding.lower()]
    height, width, step = int(message.height), int(message.width), int(message.step)
    data = np.asarray(message.data, dtype=np.uint8).reshape(-1)
    row = width * channels * size
    if height < 1 or width < 1 or step < row or data.size < height * step:
        raise DataError(
            f"{where}: {data.size} bytes do not hold a {height}×{width} {message.encoding} "
            f"image with step {step}"
        )
    rows = np.ascontiguousarray(data[: height * step].reshape(height, step)[:, :row])
    if size == 2:
        dtype = np.dtype(">u2" if message.is_bigendian else "<u2")
        pixels = grey16_to_uint8(rows.view(dtype).astype(np.uint16))
    else:
        pixels = rows
    pixels = pixels.reshape(height, width, channels)
    if channels == 1:
        return np.ascontiguousarray(pixels[:, :, 0])
    return np.ascontiguousarray(pixels[:, :, 2::-1] if bgr else pixels[:, :, :3])


def pil_pixels(img: Any, where: str) -> np.ndarray:
    """A decoded Pillow image → ``(H, W)`` grey or ``(H, W, 3)`` RGB uint8."""
    if img.mode in ("I;16", "I;16B", "I;16L", "I"):
        return grey16_to_uint8(np.array(img))
    if img.mode == "LA":
        img = img.convert("L")
    elif img.mode in ("P", "RGBA", "CMYK", "YCbCr"):
        img = img.convert("RGB")
    if img.mode not in ("L", "RGB"):
        raise DataError(f"{where}: unsupported image mode {img.mode!r}")
    return np.array(img, dtype=np.uint8)
