"""TUM-VI, the TUM visual-inertial dataset, in its ASL-like export ("Euroc / DSO" download).

::

    SEQ/mav0/cam0/data.csv, data/*.png   20 Hz, 512×512 (or 1024×1024), 16-bit grey PNG
    SEQ/mav0/imu0/data.csv               200 Hz: ns, w xyz (rad/s), a xyz (m/s²), as EuRoC
    SEQ/mav0/mocap0/data.csv             ns, p xyz (m), q wxyz: the IMU's pose, 120 Hz
    SEQ/dso/camchain.yaml                Kalibr: cam0.T_cam_imu, intrinsics [fu fv cu cv]

Everything the two formats share goes through the EuRoC reader
(:func:`~vsvio.data.euroc.read_asl_streams`, then :func:`~vsvio.data.streams.align`). What
differs: the ground truth is ``mocap0`` and is the IMU's pose, the extrinsic comes from
``dso/camchain.yaml`` (EuRoC-style ``sensor.yaml`` files are the fallback), and frames are
16-bit (read as their high byte). The motion capture covers only the room: in the corridor,
magistrale, outdoors and slides sequences it has a long hole, so those load without poses
(with a warning; an error where poses are required). The camera is a fisheye
(equidistant model); ``calib["K"]`` holds only its pinhole part, and images are not
undistorted.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vsvio.data.euroc import EuRoC, asl_sequence, euroc_rig, read_asl_streams
from vsvio.data.extrinsics import Rig, read_rig_yaml
from vsvio.data.sequence import Sequence
from vsvio.errors import DataError

GT_FOLDER = "mocap0"
CAMCHAIN = Path("dso") / "camchain.yaml"


def tumvi_rig(seq_dir: Path) -> Rig:
    """The rig of one TUM-VI sequence; the ground truth is the IMU's pose."""
    camchain = Path(seq_dir) / CAMCHAIN
    if camchain.exists():
        return read_rig_yaml(camchain)
    rig = euroc_rig(seq_dir)  # ASL sensor.yaml files (identity when absent)
    return Rig(rig.t_cam_imu, np.linalg.inv(rig.t_cam_imu), rig.camera_matrix)


def load_tumvi_sequence(seq_dir: Path, name: str, require_poses: bool = False) -> Sequence:
    """Load one TUM-VI sequence (the folder holding ``mav0``).

    Raises:
        DataError: naming the file for missing or inconsistent data.
    """
    streams, image_paths = read_asl_streams(seq_dir, GT_FOLDER)
    if streams.gt is None and require_poses:
        raise DataError(f"{Path(seq_dir) / 'mav0' / GT_FOLDER / 'data.csv'}: no ground truth")
    return asl_sequence(name, streams, image_paths, tumvi_rig(seq_dir), require_poses)


class TUMVI(EuRoC):
    """TUM-VI data: ``root`` is one sequence (holding ``mav0``) or a folder of them.

    Args:
        root: dataset folder.
        sequences: names (sub-folder names) to load; all when ``None``.
        require_poses: a sequence without usable ground truth is an error.
    """

    name = "tumvi"
    label = "TUM-VI"

    @staticmethod
    def load_sequence(seq_dir: Path, name: str, require_poses: bool) -> Sequence:
        return load_tumvi_sequence(seq_dir, name, require_poses)
