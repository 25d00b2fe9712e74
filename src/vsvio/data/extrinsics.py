"""The camera-to-IMU extrinsic of a rig, and the IMU turned into KITTI's vehicle convention.

``T_A_B`` maps points of frame B into frame A (``p_A = T_A_B @ p_B``), as in Kalibr. A
sequence that knows its rig carries ``T_cam_imu`` (IMU → camera) in ``calib["T_cam_imu"]``:
the line ``T_cam_imu: 12 numbers`` (the top 3×4, row-major) of ``calib.txt``, or, for EuRoC
and TUM-VI, what their sensor YAML files say. Without it, a KITTI-layout IMU is taken to be
in the vehicle convention already, as KITTI's and the simulator's are.

The **vehicle convention** the shipped models were trained in is KITTI's: x forward, y left,
z up. For another rig it is defined from the camera, whose axes are x right, y down,
z forward: forward is the optical axis, left is −x, up is −y. ``ImuFrame.VEHICLE`` rotates
the accelerometer and the gyro by ``R_vehicle_imu = R_VEHICLE_CAM · R_cam_imu``. It is a
rotation only: the vehicle frame sits at the IMU, so no lever-arm term is added, and a camera
mounted pitched down gives a vehicle frame pitched down by as much (the IMU then reads gravity
partly on x, as a KITTI car on a slope does).
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path

import numpy as np

from vsvio.data.sequence import Sequence
from vsvio.errors import DataError

logger = logging.getLogger(__name__)

CALIB_KEY = "T_cam_imu"
ORTHONORMAL_TOL = 1e-3


def _r_vehicle_cam() -> np.ndarray:
    # The simulated car's IMU frame *is* the KITTI vehicle convention, so its camera-in-IMU
    # rotation is the one definition of "camera axes in vehicle coordinates".
    from vsvio.sim.extrinsics import R_IMU_CAM

    return np.array(R_IMU_CAM)


class ImuFrame(str, Enum):
    """Which axes the IMU columns of a loaded sequence are in."""

    IMU = "imu"  # as recorded (or as stored in imus/NN.mat)
    VEHICLE = "vehicle"  # KITTI's x forward, y left, z up


def parse_imu_frame(value: str | ImuFrame) -> ImuFrame:
    """``"imu"`` / ``"vehicle"`` → :class:`ImuFrame`; anything else is a :class:`DataError`."""
    try:
        return ImuFrame(value)
    except ValueError:
        choices = ", ".join(f.value for f in ImuFrame)
        raise DataError(f"unknown IMU frame {value!r}; choose one of: {choices}") from None


def as_transform(mat: np.ndarray, where: str) -> np.ndarray:
    """A ``(3, 4)`` or ``(4, 4)`` rigid transform as ``(4, 4)``, checked to be a rotation."""
    mat = np.asarray(mat, dtype=np.float64)
    if mat.shape not in ((3, 4), (4, 4)) or not np.isfinite(mat).all():
        raise DataError(f"{where}: expected a finite 3×4 or 4×4 transform, got shape {mat.shape}")
    out = np.eye(4)
    out[:3] = mat[:3]
    rot = out[:3, :3]
    if (
        np.abs(rot @ rot.T - np.eye(3)).max() > ORTHONORMAL_TOL
        or abs(np.linalg.det(rot) - 1) > ORTHONORMAL_TOL
    ):
        raise DataError(f"{where}: the rotation part is not a rotation matrix")
    return out


def calib_t_cam_imu(calib: dict[str, np.ndarray], where: str = "calib") -> np.ndarray | None:
    """``T_cam_imu`` ``(4, 4)`` of a sequence's calibration, or ``None`` when it has none."""
    if CALIB_KEY not in calib:
        return None
    return as_transform(calib[CALIB_KEY], f"{where}: {CALIB_KEY}")


def vehicle_rotation(t_cam_imu: np.ndarray) -> np.ndarray:
    """``R_vehicle_imu`` ``(3, 3)``: IMU axes → vehicle axes, through the camera."""
    return _r_vehicle_cam() @ np.asarray(t_cam_imu, dtype=np.float64)[:3, :3]


def rotate_imu(imu: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """Express ``(M, 6)`` ``ax ay az wx wy wz`` in other axes: ``a' = R a``, ``w' = R w``."""
    imu = np.asarray(imu, dtype=np.float64)
    rotation = np.asarray(rotation, dtype=np.float64)
    return np.concatenate([imu[:, :3] @ rotation.T, imu[:, 3:] @ rotation.T], axis=1)


def imu_to_vehicle(imu: np.ndarray, t_cam_imu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The IMU in vehicle axes, and the extrinsic of those axes (``T_cam_vehicle``, 4×4).

    The vehicle frame shares the IMU's origin, so ``T_cam_vehicle`` keeps the translation and
    its rotation is ``R_VEHICLE_CAMᵀ``: converting twice changes nothing the second time.
    """
    t_cam_imu = as_transform(t_cam_imu, CALIB_KEY)
    r_vi = vehicle_rotation(t_cam_imu)
    t_cam_vehicle = t_cam_imu.copy()
    t_cam_vehicle[:3, :3] = t_cam_imu[:3, :3] @ r_vi.T
    return rotate_imu(imu, r_vi), t_cam_vehicle


def sequence_in_frame(seq: Sequence, frame: str | ImuFrame) -> Sequence:
    """``seq`` with its IMU in ``frame`` (a new object; ``seq`` is not changed).

    ``ImuFrame.IMU`` returns ``seq``. ``ImuFrame.VEHICLE`` rotates by the sequence's
    ``T_cam_imu``; a sequence without one is KITTI-layout data whose IMU is in the vehicle
    convention already, and comes back as it is.
    """
    frame = parse_imu_frame(frame)
    if frame is ImuFrame.IMU:
        return seq
    t_cam_imu = calib_t_cam_imu(seq.calib, f"sequence {seq.name}")
    if t_cam_imu is None:
        logger.debug("sequence %s: no T_cam_imu; its IMU is taken as vehicle-frame", seq.name)
        return seq
    imu, t_cam_vehicle = imu_to_vehicle(seq.imu, t_cam_imu)
    calib = {**seq.calib, CALIB_KEY: t_cam_vehicle[:3]}
    return dataclasses.replace(seq, imu=imu, calib=calib)


@dataclass
class Rig:
    """What an import knows about the sensors.

    Attributes:
        t_cam_imu: ``(4, 4)`` IMU → camera, or ``None`` when unknown.
        t_gt_cam: ``(4, 4)`` camera → the frame the ground truth tracks, so that a camera
            pose is ``P_gt · t_gt_cam`` (identity when the ground truth is the camera's).
        camera_matrix: ``(3, 3)`` pinhole intrinsics of the (unrectified) images, or ``None``.
    """

    t_cam_imu: np.ndarray | None = None
    t_gt_cam: np.ndarray = field(default_factory=lambda: np.eye(4))
    camera_matrix: np.ndarray | None = None

    def calib(self) -> dict[str, np.ndarray]:
        """``calib.txt`` entries: ``P2 = K [I | 0]`` and ``T_cam_imu`` (3×4), where known."""
        out: dict[str, np.ndarray] = {}
        if self.camera_matrix is not None:
            out["P2"] = np.hstack([self.camera_matrix, np.zeros((3, 1))])
        if self.t_cam_imu is not None:
            out[CALIB_KEY] = np.asarray(self.t_cam_imu, dtype=np.float64)[:3]
        return out


def read_sensor_yaml(path: Path) -> dict:
    """Parse an ASL ``sensor.yaml`` (its ``%YAML:1.0`` line is OpenCV's, not YAML's)."""
    import yaml

    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise DataError(f"{path}: cannot read sensor file ({exc})") from None
    body = "\n".join(line for line in text.splitlines() if not line.startswith("%"))
    try:
        content = yaml.safe_load(body) or {}
    except yaml.YAMLError as exc:
        raise DataError(f"{path}: not valid YAML ({exc})") from None
    if not isinstance(content, dict):
        raise DataError(f"{path}: expected a mapping of sensor fields")
    return content


def _matrix(value: object, where: str) -> np.ndarray:
    """A YAML 4×4: nested rows (Kalibr), 16 numbers, or an OpenCV/ASL ``{data: [...]}``."""
    if isinstance(value, dict):
        value = value.get("data")
    try:
        mat = np.asarray(value, dtype=np.float64).reshape(4, 4)
    except (TypeError, ValueError):
        raise DataError(f"{where}: expected a 4×4 matrix") from None
    return as_transform(mat, where)


def _intrinsics(entry: dict, where: str) -> np.ndarray | None:
    values = entry.get("intrinsics")
    if values is None:
        return None
    try:
        fu, fv, cu, cv = (float(v) for v in values)
    except (TypeError, ValueError):
        raise DataError(f"{where}: intrinsics must be [fu, fv, cu, cv]") from None
    return np.array([[fu, 0.0, cu], [0.0, fv, cv], [0.0, 0.0, 1.0]])


def read_rig_yaml(path: str | Path, image_topic: str | None = None) -> Rig:
    """The rig of a calibration file.

    Reads a Kalibr ``camchain-imucam.yaml`` (``camN: {T_cam_imu, intrinsics, rostopic}``; the
    camera whose ``rostopic`` is ``image_topic``, else ``cam0``), a file with a top-level
    ``T_cam_imu``, or an ASL ``sensor.yaml`` of the camera (``T_BS``, camera → body, with the
    IMU as the body frame, as in EuRoC). ``t_gt_cam`` is set for ground truth of the IMU.

    Raises:
        DataError: an unreadable file, or one without any of these.
    """
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: calibration file does not exist")
    content = read_sensor_yaml(path)
    cams = {k: v for k, v in content.items() if k.startswith("cam") and isinstance(v, dict)}
    if cams:
        by_topic = [k for k, v in cams.items() if image_topic and v.get("rostopic") == image_topic]
        name = by_topic[0] if by_topic else ("cam0" if "cam0" in cams else sorted(cams)[0])
        entry, where = cams[name], f"{path}: {name}"
    else:
        entry, where = content, str(path)
    if CALIB_KEY in entry:
        t_cam_imu = _matrix(entry[CALIB_KEY], f"{where}.{CALIB_KEY}")
        t_imu_cam = np.linalg.inv(t_cam_imu)
    elif "T_BS" in entry:
        t_imu_cam = _matrix(entry["T_BS"], f"{where}.T_BS")
        t_cam_imu = np.linalg.inv(t_imu_cam)
    else:
        raise DataError(f"{where}: no {CALIB_KEY} (Kalibr) or T_BS (ASL sensor.yaml) entry")
    return Rig(t_cam_imu=t_cam_imu, t_gt_cam=t_imu_cam, camera_matrix=_intrinsics(entry, where))
