"""Write a sequence as a ROS 1 or ROS 2 bag with rosbags' own writers (``vsvio export-bag``).

The inverse of ``vsvio import-bag`` for data already on the frame grid: the camera as
``sensor_msgs/Image``, the IMU as ``sensor_msgs/Imu`` at the frame-grid times (10 samples a
frame gap, in the axes the sequence stores), and the ground truth, when there is some, as
``geometry_msgs/PoseStamped`` camera poses (import them with ``--gt-frame camera``). Every
message's header stamp equals its bag time. It lets a simulated drive stand in for a robot
recording, and lets vsvio data be replayed in ROS tools.
"""

from __future__ import annotations

import logging
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vsvio.data.frame_grid import frame_grid
from vsvio.data.sequence import Sequence
from vsvio.errors import DataError

logger = logging.getLogger(__name__)

STORAGES = ("ros1", "sqlite3", "mcap")
ENCODINGS = ("rgb8", "bgr8", "mono8")
DEFAULT_START_NS = 1_600_000_000_000_000_000  # a plausible wall-clock epoch (2020-09-13)


@dataclass
class BagTopics:
    """Topic names of an exported bag."""

    image: str = "/camera/image_raw"
    imu: str = "/imu/data"
    gt: str = "/ground_truth/pose"


def storage_for(path: str | os.PathLike, storage: str | None) -> str:
    """``storage``, or the one the path asks for: ``.bag`` → ros1, else mcap (ROS 2's default)."""
    if storage is None:
        return "ros1" if Path(path).suffix == ".bag" else "mcap"
    if storage not in STORAGES:
        raise DataError(f"--storage {storage!r}: choose one of {', '.join(STORAGES)}")
    if (storage == "ros1") != (Path(path).suffix == ".bag"):
        raise DataError(f"{path}: a ROS 1 bag is a .bag file, a ROS 2 bag a folder without .bag")
    return storage


def _typestore(storage: str) -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS1_NOETIC if storage == "ros1" else Stores.LATEST)


def _header(types: Any, ns: int, frame_id: str, ros1: bool) -> Any:
    stamp = types["builtin_interfaces/msg/Time"](sec=int(ns // 10**9), nanosec=int(ns % 10**9))
    extra = {"seq": 0} if ros1 else {}  # ROS 1 headers carry a sequence number
    return types["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id, **extra)


def _image_msg(types: Any, header: Any, image: np.ndarray, encoding: str) -> Any:
    if encoding == "mono8":
        # ITU-R 601 luma, as Pillow's convert("L"); grey repeated to 3 channels returns itself
        pixels = np.rint(image[..., :3] @ np.array([0.299, 0.587, 0.114])).astype(np.uint8)
    elif encoding == "bgr8":
        pixels = np.ascontiguousarray(image[..., ::-1])
    else:
        pixels = np.ascontiguousarray(image)
    height, width = pixels.shape[:2]
    channels = 1 if pixels.ndim == 2 else pixels.shape[2]
    return types["sensor_msgs/msg/Image"](
        header=header,
        height=height,
        width=width,
        encoding=encoding,
        is_bigendian=0,
        step=width * channels,
        data=pixels.reshape(-1),
    )


def _imu_msg(types: Any, header: Any, sample: np.ndarray) -> Any:
    vector, quaternion = types["geometry_msgs/msg/Vector3"], types["geometry_msgs/msg/Quaternion"]
    unknown = np.zeros(9)
    no_orientation = unknown.copy()
    no_orientation[0] = -1.0  # sensor_msgs/Imu: covariance[0] = -1 means "no orientation"
    ax, ay, az, wx, wy, wz = (float(v) for v in sample)
    return types["sensor_msgs/msg/Imu"](
        header=header,
        orientation=quaternion(x=0.0, y=0.0, z=0.0, w=1.0),
        orientation_covariance=no_orientation,
        angular_velocity=vector(x=wx, y=wy, z=wz),
        angular_velocity_covariance=unknown,
        linear_acceleration=vector(x=ax, y=ay, z=az),
        linear_acceleration_covariance=unknown,
    )


def _pose_msg(types: Any, header: Any, pose: np.ndarray) -> Any:
    from scipy.spatial.transform import Rotation

    qx, qy, qz, qw = Rotation.from_matrix(pose[:3, :3]).as_quat()
    tx, ty, tz = (float(v) for v in pose[:3, 3])
    return types["geometry_msgs/msg/PoseStamped"](
        header=header,
        pose=types["geometry_msgs/msg/Pose"](
            position=types["geometry_msgs/msg/Point"](x=tx, y=ty, z=tz),
            orientation=types["geometry_msgs/msg/Quaternion"](
                x=float(qx), y=float(qy), z=float(qz), w=float(qw)
            ),
        ),
    )


def export_bag(
    sequence: Sequence,
    path: str | os.PathLike,
    storage: str | None = None,
    topics: BagTopics | None = None,
    encoding: str = "rgb8",
    start_ns: int = DEFAULT_START_NS,
    force: bool = False,
) -> Path:
    """Write ``sequence`` as a bag at ``path`` (atomically).

    Args:
        sequence: a sequence with images; its ground truth is written when it has one.
        path: a ``.bag`` file (ROS 1) or a folder (ROS 2).
        storage: ``ros1``, ``sqlite3`` or ``mcap``; from ``path`` when ``None``.
        topics: topic names (:class:`BagTopics` defaults).
        encoding: ``rgb8``, ``bgr8`` or ``mono8``.
        start_ns: the stamp of frame 0.
        force: replace an existing ``path``.

    Returns:
        ``path``.
    """
    from vsvio.data.bag import _require_rosbags

    _require_rosbags()
    from rosbags.rosbag1 import Writer as Writer1
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2 import Writer as Writer2

    path = Path(path)
    storage = storage_for(path, storage)
    if encoding not in ENCODINGS:
        raise DataError(f"--encoding {encoding!r}: choose one of {', '.join(ENCODINGS)}")
    if not sequence.has_images:
        raise DataError(f"sequence {sequence.name}: has no images to export")
    if path.exists() and not force:
        raise DataError(f"{path}: already exists; pass --force to replace it")
    topics = topics or BagTopics()
    ros1 = storage == "ros1"
    store = _typestore(storage)
    types = store.types
    serialize = store.serialize_ros1 if ros1 else store.serialize_cdr

    rel = sequence.timestamps - sequence.timestamps[0]
    frame_ns = int(start_ns) + np.round(rel * 1e9).astype(np.int64)
    imu_ns = frame_grid(frame_ns)
    # One time-ordered stream of (ns, topic order, index): readers expect bag time to rise.
    events = [(int(ns), 1, i) for i, ns in enumerate(imu_ns)]
    events += [(int(ns), 0, i) for i, ns in enumerate(frame_ns)]
    if sequence.poses is not None:
        events += [(int(ns), 2, i) for i, ns in enumerate(frame_ns)]
    events.sort()

    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f".{path.name}.partial-", dir=path.parent) as tmp:
        target = Path(tmp) / path.name  # the ROS 2 writer names its file after the folder
        if ros1:
            writer = Writer1(target)
        else:
            plugin = StoragePlugin.SQLITE3 if storage == "sqlite3" else StoragePlugin.MCAP
            writer = Writer2(target, version=9, storage_plugin=plugin)
        with writer:
            image_type, imu_type = "sensor_msgs/msg/Image", "sensor_msgs/msg/Imu"
            pose_type = "geometry_msgs/msg/PoseStamped"
            conns = [
                writer.add_connection(topics.image, image_type, typestore=store),
                writer.add_connection(topics.imu, imu_type, typestore=store),
            ]
            if sequence.poses is not None:
                conns.append(writer.add_connection(topics.gt, pose_type, typestore=store))
            for ns, kind, i in events:
                if kind == 0:
                    header = _header(types, ns, "camera", ros1)
                    msg, typ = (
                        _image_msg(types, header, sequence.load_image(i), encoding),
                        image_type,
                    )
                elif kind == 1:
                    msg, typ = (
                        _imu_msg(types, _header(types, ns, "imu", ros1), sequence.imu[i]),
                        imu_type,
                    )
                else:
                    header = _header(types, ns, "world", ros1)
                    msg, typ = _pose_msg(types, header, sequence.poses[i]), pose_type
                writer.write(conns[kind], ns, serialize(msg, typ))
        if path.exists():
            import shutil

            shutil.rmtree(path) if path.is_dir() else path.unlink()
        os.replace(target, path)
    logger.info("wrote %s bag %s (%d frames)", storage, path, len(sequence))
    return path
