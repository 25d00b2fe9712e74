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
  image k), reordered to vsvio's ``ax ay az wx wy wz`` (:func:`vsvio.data.streams.align`,
  shared with TUM-VI and ROS bags). The axes stay those of the IMU (body) frame of the
  ADIS16448 (on the real rig x points up, so gravity shows on ``ax``);
  ``build_dataset(..., imu_frame="vehicle")`` rotates them into KITTI's x-forward/z-up
  convention through ``calib["T_cam_imu"] = inv(T_BS(cam0)) · T_BS(imu0)``.
* **Ground truth**: the body pose interpolated to image times (linear position, slerp
  rotation) and turned into camera poses ``T_WB · T_BS(cam0)``, in the ground truth's world
  frame (not re-based to the first frame; the KITTI metric and ATE do not depend on it).
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

import numpy as np

from vsvio.data.extrinsics import Rig, read_sensor_yaml
from vsvio.data.image_files import check_headers
from vsvio.data.sequence import Sequence, SequenceSet
from vsvio.data.streams import NS, GroundTruth, SensorStreams, align
from vsvio.data.text_io import read_text
from vsvio.errors import DataError

logger = logging.getLogger(__name__)

GT_FOLDER = "state_groundtruth_estimate0"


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
    lines = read_text(path, "csv").splitlines()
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
    """``cam0/data.csv`` → frame times ``(N,)`` ns and image paths, every row checked.

    A row's file must be named by its own timestamp (``<ns>.png``), as the ASL format
    writes it; a row whose name and time disagree, or a frame listed twice, would pair an
    image with another moment's IMU and pose.
    """
    csv = cam_dir / "data.csv"
    if not csv.exists():
        raise DataError(f"{csv}: camera list is missing")
    ns: list[int] = []
    paths: list[Path] = []
    seen: dict[int, int] = {}
    for line_no, line in enumerate(read_text(csv, "camera list").splitlines(), start=1):
        if not line.strip() or line.startswith("#"):
            continue
        fields = [f.strip() for f in line.split(",")]
        if len(fields) != 2:
            raise DataError(f"{csv}:{line_no}: expected 'timestamp,filename'")
        try:
            stamp = int(fields[0])
        except ValueError:
            raise DataError(f"{csv}:{line_no}: bad timestamp {fields[0][:40]!r}") from None
        name = fields[1]
        if Path(name).stem != fields[0] or Path(name).name != name:
            raise DataError(
                f"{csv}:{line_no}: file {name[:60]!r} is not named by its timestamp "
                f"{fields[0]} (expected {fields[0]}.png)"
            )
        if stamp in seen:
            raise DataError(
                f"{csv}:{line_no}: frame {fields[0]} is listed twice (first on line {seen[stamp]})"
            )
        if ns and stamp < ns[-1]:
            raise DataError(f"{csv}:{line_no}: frame timestamps do not increase")
        seen[stamp] = line_no
        path = cam_dir / "data" / name
        if not path.is_file():
            raise DataError(f"{path}: image file is missing (listed in {csv}:{line_no})")
        ns.append(stamp)
        paths.append(path)
    stamps = np.asarray(ns, dtype=np.int64)
    if len(stamps) < 2:
        raise DataError(f"{csv}: needs at least 2 frames, has {len(stamps)}")
    _warn_uneven(stamps, csv)
    return stamps, paths


def _warn_uneven(frame_ns: np.ndarray, csv: Path) -> None:
    """Warn about frame gaps far from the median (EuRoC drops the odd frame).

    Not an error here: the IMU is resampled at the true frame times, so each window still
    covers its own gap; the model just sees a longer one.
    """
    gaps = np.diff(frame_ns).astype(np.float64)
    median = float(np.median(gaps))
    bad = np.flatnonzero((gaps < 0.5 * median) | (gaps > 1.5 * median))
    if bad.size:
        k = int(bad[0]) + 1
        logger.warning(
            "%s: %d uneven frame gap(s); frame %d comes %.4g s after frame %d (median %.4g s)",
            csv, bad.size, k, gaps[k - 1] * NS, k - 1, median * NS,
        )  # fmt: skip


def _intrinsics(entry: object, path: Path) -> tuple[float, float, float, float]:
    """``intrinsics: [fu, fv, cu, cv]`` of a camera ``sensor.yaml``."""
    try:
        values = np.asarray(entry, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        values = np.array([])
    if values.size != 4 or not np.isfinite(values).all():
        raise DataError(f"{path}: intrinsics must be 4 finite numbers [fu, fv, cu, cv]")
    fu, fv, cu, cv = (float(v) for v in values)
    return fu, fv, cu, cv


def read_asl_streams(seq_dir: Path, gt_folder: str = GT_FOLDER) -> tuple[SensorStreams, list[Path]]:
    """The streams of one ASL-format sequence (the folder holding ``mav0``).

    EuRoC and TUM-VI agree on ``cam0/data.csv``, ``imu0/data.csv`` and the first eight
    columns of their ground truth (``ns, p xyz, q wxyz``); they differ in the ground truth's
    folder (``gt_folder``) and in where the extrinsics live.

    Returns:
        ``(streams, image paths of every cam0 frame)``; ``streams.gt`` is ``None`` when
        ``mav0/GT_FOLDER/data.csv`` is absent.
    """
    mav = Path(seq_dir) / "mav0"
    frame_ns, image_paths = _read_frames(mav / "cam0")
    imu_csv = mav / "imu0" / "data.csv"
    if not imu_csv.exists():
        raise DataError(f"{imu_csv}: IMU file is missing")
    imu_ns, imu_wa = _read_csv_numbers(imu_csv, 7)
    gt = None
    gt_csv = mav / gt_folder / "data.csv"
    if gt_csv.exists():
        gt_ns, values = _read_csv_numbers(gt_csv, 8)
        # ASL stores q as w, x, y, z; scipy and ROS want x, y, z, w
        gt = GroundTruth(gt_ns, values[:, :3], values[:, [4, 5, 6, 3]], source=str(gt_csv))
    # vsvio's channel order is accelerometer first, then gyro; ASL stores the gyro first
    imu = imu_wa[:, [3, 4, 5, 0, 1, 2]]
    return SensorStreams(frame_ns, imu_ns, imu, gt, source=str(seq_dir)), image_paths


def euroc_rig(seq_dir: Path) -> Rig:
    """Extrinsics and intrinsics from the EuRoC ``sensor.yaml`` files (identity when absent).

    The ground truth (``state_groundtruth_estimate0``) tracks the frame its own ``T_BS``
    names, the camera is at ``T_BS(cam0)`` and the IMU at ``T_BS(imu0)``, all in the body
    frame.
    """
    mav = Path(seq_dir) / "mav0"
    t_bs_cam = sensor_extrinsic(mav / "cam0" / "sensor.yaml")
    t_bs_imu = sensor_extrinsic(mav / "imu0" / "sensor.yaml")
    t_bs_gt = sensor_extrinsic(mav / GT_FOLDER / "sensor.yaml")
    camera_matrix = None
    cam_yaml = mav / "cam0" / "sensor.yaml"
    if cam_yaml.exists():
        intr = read_sensor_yaml(cam_yaml).get("intrinsics")
        if intr is not None:
            fu, fv, cu, cv = _intrinsics(intr, cam_yaml)
            camera_matrix = np.array([[fu, 0.0, cu], [0.0, fv, cv], [0.0, 0.0, 1.0]])
    return Rig(
        t_cam_imu=np.linalg.inv(t_bs_cam) @ t_bs_imu,
        t_gt_cam=np.linalg.inv(t_bs_gt) @ t_bs_cam,
        camera_matrix=camera_matrix,
    )


def asl_sequence(
    name: str,
    streams: SensorStreams,
    image_paths: list[Path],
    rig: Rig,
    require_poses: bool = False,
    extra_calib: dict[str, np.ndarray] | None = None,
) -> Sequence:
    """A :class:`Sequence` from ASL streams: :func:`~vsvio.data.streams.align`, then the rig."""
    aligned = align(streams, require_poses)
    poses = None if aligned.gt_poses is None else aligned.gt_poses @ rig.t_gt_cam
    calib = {**(extra_calib or {})}
    if rig.camera_matrix is not None:
        calib["K"] = rig.camera_matrix
    calib.update({k: v for k, v in rig.calib().items() if k != "P2"})
    images = [image_paths[i] for i in aligned.index]
    check_headers(images)
    return Sequence(name, images, aligned.imu, aligned.frame_ns * NS, poses, calib)


def load_euroc_sequence(seq_dir: Path, name: str, require_poses: bool = False) -> Sequence:
    """Load one ASL-format sequence (the folder holding ``mav0``).

    Raises:
        DataError: naming the file for missing or inconsistent data.
    """
    mav = Path(seq_dir) / "mav0"
    streams, image_paths = read_asl_streams(seq_dir, GT_FOLDER)
    if streams.gt is None and require_poses:
        raise DataError(f"{mav / GT_FOLDER / 'data.csv'}: no ground truth")
    rig = euroc_rig(seq_dir)
    extra = {
        "T_BS_cam0": sensor_extrinsic(mav / "cam0" / "sensor.yaml"),
        "T_BS_imu0": sensor_extrinsic(mav / "imu0" / "sensor.yaml"),
    }
    return asl_sequence(name, streams, image_paths, rig, require_poses, extra)


class EuRoC(SequenceSet):
    """EuRoC MAV data: ``root`` is one sequence (holding ``mav0``) or a folder of them.

    Args:
        root: dataset folder.
        sequences: names (sub-folder names) to load; all when ``None``.
        require_poses: a sequence without ground truth is an error.
    """

    name = "euroc"
    label = "EuRoC"

    def __init__(
        self,
        root: str | os.PathLike,
        sequences: list[str] | None = None,
        require_poses: bool = False,
    ) -> None:
        self.root = Path(root)
        found = self._sequence_folders(self.root)
        names = list(found) if sequences is None else list(sequences)
        missing = [n for n in names if n not in found]
        if missing:
            raise DataError(
                f"{self.root}: no {self.label} sequence {missing[0]!r}; the dataset has "
                f"{', '.join(found)}"
            )
        self.sequences: dict[str, Sequence] = {
            n: self.load_sequence(found[n], n, require_poses) for n in names
        }

    @staticmethod
    def load_sequence(seq_dir: Path, name: str, require_poses: bool) -> Sequence:
        return load_euroc_sequence(seq_dir, name, require_poses)

    @classmethod
    def discover(cls, root: str | os.PathLike) -> list[str]:
        """The names of the sequences under ``root``."""
        return list(cls._sequence_folders(Path(root)))

    @classmethod
    def _sequence_folders(cls, root: Path) -> dict[str, Path]:
        """name → folder holding ``mav0``: ``root`` itself, or its sub-folders."""
        if not root.is_dir():
            raise DataError(f"{root}: dataset folder does not exist")
        if (root / "mav0").is_dir():
            return {root.name: root}
        found = {p.name: p for p in sorted(root.iterdir()) if (p / "mav0").is_dir()}
        if not found:
            from vsvio.data.detect import layout_hint

            raise DataError(
                f"{root}: no {cls.label} sequence (no mav0/ folder)"
                + layout_hint(root, "tumvi" if cls.label == "TUM-VI" else "euroc")
            )
        return found
