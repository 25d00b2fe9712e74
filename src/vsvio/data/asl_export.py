"""Write a sequence as one EuRoC sequence in ASL format (``vsvio export-asl``).

The inverse of :class:`vsvio.data.euroc.EuRoC` for one sequence: ``mav0/cam0`` (PNG frames
named by their nanosecond stamps, ``data.csv``, ``sensor.yaml`` with the camera's ``T_BS``),
``mav0/imu0`` (the IMU at the frame-grid times, 10 samples a frame gap, in the axes the
sequence stores) and, with ground truth, ``mav0/state_groundtruth_estimate0`` (the body's, i.e.
the IMU's, pose). Reading the folder back with ``--dataset euroc`` gives the same frames, IMU
and camera poses. It lets a simulated drive stand in for a EuRoC recording, so that the EuRoC
path (``--dataset euroc``, ``import-asl``, ``--imu-frame vehicle``) runs with nothing
downloaded, and it makes EuRoC fixtures for the tests.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

import numpy as np

from vsvio.data.euroc import GT_FOLDER
from vsvio.data.frame_grid import frame_grid
from vsvio.data.sequence import Sequence
from vsvio.errors import DataError

logger = logging.getLogger(__name__)


def _yaml_matrix(mat: np.ndarray) -> str:
    values = ", ".join(f"{v:.12g}" for v in np.asarray(mat, dtype=np.float64).reshape(-1))
    return f"T_BS:\n  cols: 4\n  rows: 4\n  data: [{values}]\n"


def default_t_bs_cam(sequence: Sequence) -> np.ndarray:
    """Camera → body (IMU) for ``sequence``: the inverse of its ``calib.txt`` ``T_cam_imu``
    when it has one, else the camera axes in KITTI's vehicle frame (x forward, y left, z up),
    where a KITTI-layout IMU without that line is taken to be."""
    from vsvio.data.extrinsics import CALIB_KEY, as_transform
    from vsvio.geometry import invert
    from vsvio.sim.extrinsics import R_IMU_CAM  # the camera axes in the vehicle frame

    if CALIB_KEY in sequence.calib:
        return invert(as_transform(sequence.calib[CALIB_KEY], f"sequence {sequence.name}"))
    t_bs = np.eye(4)
    t_bs[:3, :3] = R_IMU_CAM
    return t_bs


def export_asl(
    sequence: Sequence,
    root: str | os.PathLike,
    t_bs_cam: np.ndarray | None = None,
    with_gt: bool | None = None,
    grey: bool = True,
    start_ns: int = 1_400_000_000_000_000_000,
    intrinsics: tuple[float, float, float, float] | None = None,
    overwrite: bool = False,
) -> Path:
    """Write ``sequence`` as one ASL-format EuRoC sequence at ``root`` (atomically).

    The IMU is written at the frame-grid times (10 per gap) in the IMU (body) frame, so
    reading it back returns the same IMU; the ground truth is the body pose
    ``T_WB = P_cam · inv(T_BS)`` at the frame times, so reading it back returns the same
    camera poses.

    Args:
        sequence: the source, with images; poses needed when ``with_gt``.
        root: the sequence folder to create (it will hold ``mav0``).
        t_bs_cam: ``(4, 4)`` camera → body; :func:`default_t_bs_cam` when ``None``.
        with_gt: write ``state_groundtruth_estimate0`` (``None``: when the sequence has
            poses).
        grey: store 8-bit grey PNGs as the real cam0 does (``False`` keeps RGB).
        start_ns: nanosecond timestamp of ``sequence.timestamps == 0``.
        intrinsics: ``(fu, fv, cu, cv)``; from ``calib["P2"]``/``calib["K"]`` when ``None``.
        overwrite: replace an existing ``root``.

    Returns:
        ``root``.
    """
    from PIL import Image

    from vsvio.atomic import atomic_directory
    from vsvio.geometry import invert

    root = Path(root)
    with_gt = sequence.poses is not None if with_gt is None else with_gt
    if with_gt and sequence.poses is None:
        raise DataError(f"sequence {sequence.name}: has no poses to write as ground truth")
    if not sequence.has_images:
        raise DataError(f"sequence {sequence.name}: has no images to export")
    if root.exists() and not overwrite:
        raise DataError(f"{root}: already exists; pass --force to replace it")
    t_bs = default_t_bs_cam(sequence) if t_bs_cam is None else np.asarray(t_bs_cam, np.float64)
    frame_ns = start_ns + np.round(sequence.timestamps * 1e9).astype(np.int64)
    if intrinsics is None:
        k = sequence.calib.get("K", sequence.calib.get("P2"))
        intrinsics = (1.0, 1.0, 0.0, 0.0) if k is None else (k[0, 0], k[1, 1], k[0, 2], k[1, 2])

    with atomic_directory(root, overwrite=overwrite) as tmp:
        cam_dir = tmp / "mav0" / "cam0"
        (cam_dir / "data").mkdir(parents=True)
        lines = ["#timestamp [ns],filename"]
        height = width = 0
        for i, ns in enumerate(frame_ns):
            image = sequence.load_image(i)
            height, width = image.shape[:2]
            pil = Image.fromarray(image)
            (pil.convert("L") if grey else pil).save(cam_dir / "data" / f"{ns}.png")
            lines.append(f"{ns},{ns}.png")
        (cam_dir / "data.csv").write_text("\n".join(lines) + "\n")
        fu, fv, cu, cv = (float(v) for v in intrinsics)
        (cam_dir / "sensor.yaml").write_text(
            "%YAML:1.0\nsensor_type: camera\ncomment: written by vsvio\n"
            + _yaml_matrix(t_bs)
            + f"rate_hz: {1.0 / float(np.median(np.diff(sequence.timestamps))):.6g}\n"
            + f"resolution: [{width}, {height}]\ncamera_model: pinhole\n"
            + f"intrinsics: [{fu:.9g}, {fv:.9g}, {cu:.9g}, {cv:.9g}]\n"
            + "distortion_model: radial-tangential\ndistortion_coefficients: [0, 0, 0, 0]\n"
        )

        imu_dir = tmp / "mav0" / "imu0"
        imu_dir.mkdir()
        imu_ns = frame_grid(frame_ns)
        rows = [
            "#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],"
            "a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]"
        ]
        for ns, (ax, ay, az, wx, wy, wz) in zip(imu_ns, sequence.imu, strict=True):
            rows.append(f"{ns},{wx:.17g},{wy:.17g},{wz:.17g},{ax:.17g},{ay:.17g},{az:.17g}")
        (imu_dir / "data.csv").write_text("\n".join(rows) + "\n")
        (imu_dir / "sensor.yaml").write_text(
            "%YAML:1.0\nsensor_type: imu\ncomment: written by vsvio\n" + _yaml_matrix(np.eye(4))
        )

        if with_gt:
            from scipy.spatial.transform import Rotation

            gt_dir = tmp / "mav0" / GT_FOLDER
            gt_dir.mkdir()
            body = sequence.poses @ invert(t_bs)
            quat = Rotation.from_matrix(body[:, :3, :3]).as_quat()[:, [3, 0, 1, 2]]
            pos = body[:, :3, 3]
            vel = np.gradient(pos, sequence.timestamps, axis=0)
            rows = [
                "#timestamp,p_RS_R_x [m],p_RS_R_y [m],p_RS_R_z [m],q_RS_w [],q_RS_x [],"
                "q_RS_y [],q_RS_z [],v_RS_R_x [m s^-1],v_RS_R_y [m s^-1],v_RS_R_z [m s^-1],"
                "b_w_RS_S_x [rad s^-1],b_w_RS_S_y [rad s^-1],b_w_RS_S_z [rad s^-1],"
                "b_a_RS_S_x [m s^-2],b_a_RS_S_y [m s^-2],b_a_RS_S_z [m s^-2]"
            ]
            for ns, p, q, v in zip(frame_ns, pos, quat, vel, strict=True):
                numbers = ",".join(f"{x:.17g}" for x in (*p, *q, *v))
                rows.append(f"{ns},{numbers},0,0,0,0,0,0")
            (gt_dir / "data.csv").write_text("\n".join(rows) + "\n")
            (gt_dir / "sensor.yaml").write_text(
                "%YAML:1.0\nsensor_type: visual-inertial\ncomment: written by vsvio\n"
                + _yaml_matrix(np.eye(4))
            )
    logger.info("wrote EuRoC sequence %s (%d frames) at %s", sequence.name, len(sequence), root)
    return root
