"""Bags for the import tests, written straight with rosbags' own writers (not through vsvio)."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
from PIL import Image
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_typestore

STORAGES = ("ros1", "sqlite3", "mcap")
TOPICS = {"image": "/cam0/image_raw", "imu": "/imu0", "gt": "/gt"}


def bag_path(folder: Path, storage: str) -> Path:
    return folder / ("robot.bag" if storage == "ros1" else f"robot_{storage}")


def _raw_image(types, header, pixels: np.ndarray, encoding: str):
    if encoding in ("bgr8", "bgra8"):
        pixels = pixels[..., ::-1]  # the test arrays are RGB
    if encoding == "bgra8":
        pixels = np.concatenate([pixels, np.full(pixels.shape[:2] + (1,), 255, np.uint8)], axis=2)
    if encoding == "mono16":
        pixels = pixels.astype(">u2")  # big-endian on purpose: the reader must honour the flag
    height, width = pixels.shape[:2]
    row = pixels.nbytes // height
    padded = np.zeros((height, row + 4), np.uint8)  # 4 bytes of row padding: step > width
    padded[:, :row] = np.ascontiguousarray(pixels).view(np.uint8).reshape(height, row)
    return types["sensor_msgs/msg/Image"](
        header=header,
        height=height,
        width=width,
        encoding=encoding,
        is_bigendian=1 if encoding == "mono16" else 0,
        step=row + 4,
        data=padded.reshape(-1),
    )


def _compressed_image(types, header, pixels: np.ndarray, fmt: str):
    buf = io.BytesIO()
    Image.fromarray(pixels).save(buf, format="PNG" if fmt == "png" else "JPEG", quality=95)
    return types["sensor_msgs/msg/CompressedImage"](
        header=header, format=fmt, data=np.frombuffer(buf.getvalue(), np.uint8)
    )


def _gt_message(types, gt_type: str, header, position, quat):
    p = types["geometry_msgs/msg/Point"](x=position[0], y=position[1], z=position[2])
    q = types["geometry_msgs/msg/Quaternion"](x=quat[0], y=quat[1], z=quat[2], w=quat[3])
    pose = types["geometry_msgs/msg/Pose"](position=p, orientation=q)
    cov = np.zeros(36)
    if gt_type == "geometry_msgs/msg/PoseStamped":
        return types[gt_type](header=header, pose=pose)
    if gt_type == "geometry_msgs/msg/TransformStamped":
        v = types["geometry_msgs/msg/Vector3"](x=position[0], y=position[1], z=position[2])
        transform = types["geometry_msgs/msg/Transform"](translation=v, rotation=q)
        return types[gt_type](header=header, child_frame_id="body", transform=transform)
    with_cov = types["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=cov)
    if gt_type == "nav_msgs/msg/Odometry":
        twist = types["geometry_msgs/msg/TwistWithCovariance"](
            twist=types["geometry_msgs/msg/Twist"](
                linear=types["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                angular=types["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
            ),
            covariance=cov,
        )
        return types[gt_type](header=header, child_frame_id="body", pose=with_cov, twist=twist)
    return types[gt_type](header=header, pose=with_cov)


def write_bag(
    path: Path,
    storage: str,
    frame_ns: np.ndarray,
    images: list[np.ndarray],
    imu_ns: np.ndarray,
    imu: np.ndarray,
    gt: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    encoding: str = "mono8",
    gt_type: str = "geometry_msgs/msg/PoseStamped",
    receive_delay_ns: dict[str, np.ndarray] | None = None,
    imu_messages: bool = True,
) -> Path:
    """Write a bag of camera, IMU and (optionally) ground-truth messages.

    Args:
        frame_ns, images: header stamps and ``(H, W)`` / ``(H, W, 3)`` uint8 (uint16 for
            ``mono16``) pixels; ``encoding`` ``jpeg``/``png`` writes CompressedImage.
        imu_ns, imu: header stamps and ``(M, 6)`` ``ax ay az wx wy wz``.
        gt: ``(ns, positions (G, 3), quaternions xyzw (G, 4))``.
        receive_delay_ns: per topic kind (``image``, ``imu``, ``gt``), bag time − header time.
        imu_messages: ``False`` declares the IMU topic but writes none of its messages.
    """
    ros1 = storage == "ros1"
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    types = store.types
    serialize = store.serialize_ros1 if ros1 else store.serialize_cdr
    delays = receive_delay_ns or {}

    def header(ns: int, frame: str):
        stamp = types["builtin_interfaces/msg/Time"](sec=int(ns // 10**9), nanosec=int(ns % 10**9))
        extra = {"seq": 0} if ros1 else {}
        return types["std_msgs/msg/Header"](stamp=stamp, frame_id=frame, **extra)

    compressed = encoding in ("jpeg", "png")
    image_type = "sensor_msgs/msg/CompressedImage" if compressed else "sensor_msgs/msg/Image"
    events = [("image", i, int(ns)) for i, ns in enumerate(frame_ns)]
    if imu_messages:
        events += [("imu", i, int(ns)) for i, ns in enumerate(imu_ns)]
    if gt is not None:
        events += [("gt", i, int(ns)) for i, ns in enumerate(gt[0])]
    timed = []
    for kind, i, ns in events:
        delay = delays.get(kind, 0)
        timed.append((ns + int(delay if np.isscalar(delay) else delay[i]), kind, i, ns))
    timed.sort()

    if ros1:
        writer = Writer1(path)
    else:
        plugin = StoragePlugin.SQLITE3 if storage == "sqlite3" else StoragePlugin.MCAP
        writer = Writer2(path, version=9, storage_plugin=plugin)
    with writer:
        conns = {
            "image": writer.add_connection(TOPICS["image"], image_type, typestore=store),
            "imu": writer.add_connection(TOPICS["imu"], "sensor_msgs/msg/Imu", typestore=store),
        }
        if gt is not None:
            conns["gt"] = writer.add_connection(TOPICS["gt"], gt_type, typestore=store)
        vec, quat = types["geometry_msgs/msg/Vector3"], types["geometry_msgs/msg/Quaternion"]
        for bag_ns, kind, i, ns in timed:
            if kind == "image":
                h = header(ns, "cam0")
                msg = (
                    _compressed_image(types, h, images[i], encoding)
                    if compressed
                    else _raw_image(types, h, images[i], encoding)
                )
                typ = image_type
            elif kind == "imu":
                ax, ay, az, wx, wy, wz = (float(v) for v in imu[i])
                msg = types["sensor_msgs/msg/Imu"](
                    header=header(ns, "imu"),
                    orientation=quat(x=0.0, y=0.0, z=0.0, w=1.0),
                    orientation_covariance=np.array([-1.0] + [0.0] * 8),
                    angular_velocity=vec(x=wx, y=wy, z=wz),
                    angular_velocity_covariance=np.zeros(9),
                    linear_acceleration=vec(x=ax, y=ay, z=az),
                    linear_acceleration_covariance=np.zeros(9),
                )
                typ = "sensor_msgs/msg/Imu"
            else:
                position = [float(v) for v in gt[1][i]]
                q = [float(v) for v in gt[2][i]]
                msg, typ = _gt_message(types, gt_type, header(ns, "world"), position, q), gt_type
            writer.write(conns[kind], bag_ns, serialize(msg, typ))
    return path
