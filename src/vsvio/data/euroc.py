"""EuRoC MAV datasets in ASL format, read by :class:`EuRoC`.

::

    SEQ/mav0/cam0/data.csv        "#timestamp [ns],filename"
    SEQ/mav0/cam0/data/*.png      752×480 8-bit grey (returned as 3 channels)
    SEQ/mav0/cam0/sensor.yaml     T_BS (camera → body), intrinsics [fu, fv, cu, cv]
    SEQ/mav0/imu0/data.csv        ns, w_x w_y w_z (rad/s), a_x a_y a_z (m/s²), 200 Hz
    SEQ/mav0/state_groundtruth_estimate0/data.csv   optional: ns, p xyz, q wxyz, v, biases

What the model sees from EuRoC:

* **Frames**: every cam0 frame (20 Hz) inside the IMU's (and, when present, the ground
  truth's) time span.
* **IMU**: resampled linearly onto the frame grid, 10 intervals per frame gap (sample 10k at
  image k), reordered to vsvio's ``ax ay az wx wy wz``. The axes stay those of the IMU
  (body) frame of the ADIS16448 (on the real rig x points up, so gravity shows on ``ax``);
  they are *not* rotated into KITTI's x-forward/z-up vehicle frame, so a model trained on
  KITTI sees a different axis convention and needs fine-tuning on EuRoC.
* **Ground truth**: the body pose interpolated to image times (linear position, slerp
  rotation) and turned into camera poses ``T_WB · T_BS(cam0)``, in the ground truth's world
  frame (not re-based to the first frame; the KITTI metric and ATE do not depend on it).
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

import numpy as np

from vsvio.data.sequence import IMU_PER_FRAME, Sequence, SequenceSet
from vsvio.errors import DataError

logger = logging.getLogger(__name__)

NS = 1e-9  # seconds per nanosecond
GT_FOLDER = "state_groundtruth_estimate0"


def read_sensor_yaml(path: Path) -> dict:
    """Parse an ASL ``sensor.yaml`` (its ``%YAML:1.0`` line is OpenCV's, not YAML's)."""
    import yaml

    try:
        text = path.read_text()
    except OSError as exc:
        raise DataError(f"{path}: cannot read sensor file ({exc})") from None
    body = "\n".join(line for line in text.splitlines() if not line.startswith("%"))
    try:
        content = yaml.safe_load(body) or {}
    except yaml.YAMLError as exc:
        raise DataError(f"{path}: not valid YAML ({exc})") from None
    if not isinstance(content, dict):
        raise DataError(f"{path}: expected a mapping of sensor fields")
    return content


def sensor_extrinsic(path: Path) -> np.ndarray:
    """``T_BS`` (sensor → body, 4×4) of a ``sensor.yaml``; identity when the file is absent."""
    if not path.exists():
        return np.eye(4)
    entry = read_sensor_yaml(path).get("T_BS")
    try:
        mat = np.asarray(entry["data"], dtype=np.float64).reshape(4, 4)
    except (TypeError, KeyError, ValueError):
        raise DataError(f"{path}: T_BS must be a 4×4 'data' list") from None
    if not np.isfinite(mat).all():
        raise DataError(f"{path}: non-finite value in T_BS")
    return mat


def _read_csv_numbers(path: Path, columns: int) -> tuple[np.ndarray, np.ndarray]:
    """An ASL csv of ``ns, v1, …``: ``(ns int64 (M,), values float64 (M, columns-1))``."""
    try:
        lines = path.read_text().splitlines()
    except OSError as exc:
        raise DataError(f"{path}: cannot read csv ({exc})") from None
    rows = [line.split(",") for line in lines if line.strip() and not line.startswith("#")]
    if not rows:
        raise DataError(f"{path}: no rows")
    widths = {len(r) for r in rows}
    if len(widths) != 1:
        raise DataError(f"{path}: rows have different numbers of columns {sorted(widths)}")
    table = np.char.strip(np.array(rows))
    if table.shape[1] < columns:
        raise DataError(f"{path}: {table.shape[1]} columns, expected at least {columns}")
    try:
        ns = table[:, 0].astype(np.int64)  # float64 cannot hold 19-digit nanoseconds
        values = table[:, 1:columns].astype(np.float64)
    except ValueError as exc:
        raise DataError(f"{path}: not a number ({exc})") from None
    bad = np.flatnonzero(~np.isfinite(values).all(axis=1))
    if bad.size:
        raise DataError(f"{path}: non-finite value in data row {int(bad[0]) + 1}")
    steps = np.diff(ns)
    if (steps <= 0).any():
        raise DataError(
            f"{path}: timestamps do not increase at data row {int(np.argmax(steps <= 0)) + 2}"
        )
    return ns, values


def _read_frames(cam_dir: Path) -> tuple[np.ndarray, list[Path]]:
    csv = cam_dir / "data.csv"
    if not csv.exists():
        raise DataError(f"{csv}: camera list is missing")
    ns: list[int] = []
    paths: list[Path] = []
    for line_no, line in enumerate(csv.read_text().splitlines(), start=1):
        if not line.strip() or line.startswith("#"):
            continue
        fields = [f.strip() for f in line.split(",")]
        if len(fields) < 2:
            raise DataError(f"{csv}:{line_no}: expected 'timestamp,filename'")
        try:
            ns.append(int(fields[0]))
        except ValueError:
            raise DataError(f"{csv}:{line_no}: bad timestamp {fields[0]!r}") from None
        path = cam_dir / "data" / fields[1]
        if not path.exists():
            raise DataError(f"{path}: image file is missing (listed in {csv}:{line_no})")
        paths.append(path)
    stamps = np.asarray(ns, dtype=np.int64)
    if len(stamps) < 2:
        raise DataError(f"{csv}: needs at least 2 frames, has {len(stamps)}")
    if (np.diff(stamps) <= 0).any():
        raise DataError(f"{csv}: frame timestamps do not increase")
    return stamps, paths


def frame_grid_ns(frame_ns: np.ndarray) -> np.ndarray:
    """IMU sample times on the frame grid: 10 per gap, sample 10k at frame k. ``(10(N-1)+1,)``."""
    start = frame_ns[:-1, None]
    gap = (frame_ns[1:] - frame_ns[:-1])[:, None]
    inner = start + (gap * np.arange(IMU_PER_FRAME)[None, :]) // IMU_PER_FRAME
    return np.concatenate([inner.reshape(-1), frame_ns[-1:]])


def _interp_poses(
    gt_ns: np.ndarray, positions: np.ndarray, quat_wxyz: np.ndarray, ref_ns: int, at_ns: np.ndarray
) -> np.ndarray:
    """Body poses ``(K, 4, 4)`` at ``at_ns``: linear position, slerp rotation."""
    from scipy.spatial.transform import Rotation, Slerp

    from vsvio.geometry import make_pose

    t_gt = (gt_ns - ref_ns) * NS
    t_at = (at_ns - ref_ns) * NS
    rot = Rotation.from_quat(quat_wxyz[:, [1, 2, 3, 0]])  # scipy wants x, y, z, w
    rots = Slerp(t_gt, rot)(t_at).as_matrix()
    pos = np.column_stack([np.interp(t_at, t_gt, positions[:, i]) for i in range(3)])
    return make_pose(rots, pos)


def load_euroc_sequence(seq_dir: Path, name: str, require_poses: bool = False) -> Sequence:
    """Load one ASL-format sequence (the folder holding ``mav0``).

    Raises:
        DataError: naming the file for missing or inconsistent data.
    """
    mav = Path(seq_dir) / "mav0"
    cam_dir, imu_dir, gt_dir = mav / "cam0", mav / "imu0", mav / GT_FOLDER
    frame_ns, image_paths = _read_frames(cam_dir)
    imu_csv = imu_dir / "data.csv"
    if not imu_csv.exists():
        raise DataError(f"{imu_csv}: IMU file is missing")
    imu_ns, imu_wa = _read_csv_numbers(imu_csv, 7)

    lo, hi = imu_ns[0], imu_ns[-1]
    gt_csv = gt_dir / "data.csv"
    gt = None
    if gt_csv.exists():
        gt_ns, gt_values = _read_csv_numbers(gt_csv, 8)
        gt = (gt_ns, gt_values[:, :3], gt_values[:, 3:7])
        lo, hi = max(lo, gt_ns[0]), min(hi, gt_ns[-1])
    elif require_poses:
        raise DataError(f"{gt_csv}: no ground truth")
    inside = np.flatnonzero((frame_ns >= lo) & (frame_ns <= hi))
    if inside.size < 2:
        raise DataError(f"{seq_dir}: fewer than 2 camera frames lie inside the IMU/GT time span")
    first, last = int(inside[0]), int(inside[-1])
    if first > 0 or last < len(frame_ns) - 1:
        logger.info(
            "%s: using frames %d…%d of %d (inside the IMU/GT time span)",
            seq_dir,
            first,
            last,
            len(frame_ns),
        )
    frame_ns = frame_ns[first : last + 1]
    image_paths = image_paths[first : last + 1]

    ref = int(frame_ns[0])
    grid = (frame_grid_ns(frame_ns) - ref) * NS
    t_imu = (imu_ns - ref) * NS
    gaps = np.diff(t_imu)
    nominal = float(np.median(gaps))
    if (gaps > 3 * nominal).any():
        worst = int(np.argmax(gaps))
        logger.warning(
            "%s: %d IMU dropout(s) bridged linearly, longest %.3f s at t=%.3f s",
            imu_csv,
            int((gaps > 3 * nominal).sum()),
            gaps[worst],
            t_imu[worst],
        )
    # vsvio channel order is accelerometer first, then gyro; ASL stores the gyro first
    imu_aw = imu_wa[:, [3, 4, 5, 0, 1, 2]]
    imu = np.column_stack([np.interp(grid, t_imu, imu_aw[:, i]) for i in range(6)])

    t_bs_cam = sensor_extrinsic(cam_dir / "sensor.yaml")
    poses = None
    if gt is not None:
        t_bs_gt = sensor_extrinsic(gt_dir / "sensor.yaml")
        body = _interp_poses(gt[0], gt[1], gt[2], ref, frame_ns) @ np.linalg.inv(t_bs_gt)
        poses = body @ t_bs_cam
    calib: dict[str, np.ndarray] = {"T_BS_cam0": t_bs_cam}
    cam_yaml = cam_dir / "sensor.yaml"
    if cam_yaml.exists():
        intr = read_sensor_yaml(cam_yaml).get("intrinsics")
        if intr is not None:
            fu, fv, cu, cv = (float(v) for v in intr)
            calib["K"] = np.array([[fu, 0.0, cu], [0.0, fv, cv], [0.0, 0.0, 1.0]])
    calib["T_BS_imu0"] = sensor_extrinsic(imu_dir / "sensor.yaml")
    return Sequence(name, image_paths, imu, frame_ns * NS, poses, calib)


class EuRoC(SequenceSet):
    """EuRoC MAV data: ``root`` is one sequence (holding ``mav0``) or a folder of them.

    Args:
        root: dataset folder.
        sequences: names (sub-folder names) to load; all when ``None``.
        require_poses: a sequence without ground truth is an error.
    """

    name = "euroc"

    def __init__(
        self,
        root: str | os.PathLike,
        sequences: list[str] | None = None,
        require_poses: bool = False,
    ) -> None:
        self.root = Path(root)
        if not self.root.is_dir():
            raise DataError(f"{self.root}: dataset folder does not exist")
        if (self.root / "mav0").is_dir():
            found = {self.root.name: self.root}
        else:
            found = {p.name: p for p in sorted(self.root.iterdir()) if (p / "mav0").is_dir()}
        if not found:
            raise DataError(f"{self.root}: no EuRoC sequence (no mav0/ folder)")
        names = list(found) if sequences is None else list(sequences)
        missing = [n for n in names if n not in found]
        if missing:
            raise DataError(f"{self.root}: no EuRoC sequence {missing[0]!r} (have {list(found)})")
        self.sequences: dict[str, Sequence] = {
            n: load_euroc_sequence(found[n], n, require_poses) for n in names
        }
