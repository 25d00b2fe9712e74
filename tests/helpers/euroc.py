"""EuRoC and TUM-VI fixtures for the tests, written by code."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

from vsvio.data.asl_export import export_asl


def write_euroc(root, sequence, t_bs_cam=None, with_gt=True, **options):
    """``export_asl(sequence, root, …)`` with the camera at the body (identity ``T_BS``)
    unless ``t_bs_cam`` says otherwise, as the tests' hand-made rigs assume."""
    t_bs = np.eye(4) if t_bs_cam is None else t_bs_cam
    return export_asl(sequence, root, t_bs_cam=t_bs, with_gt=with_gt, **options)


# IMU → camera of a made-up rig, worked out on paper: camera z = IMU x, camera x = −IMU y,
# camera y = −IMU z; the IMU sits 0.1 m ahead of the camera along its z.
T_CAM_IMU = np.array([[0, -1, 0, 0], [0, 0, -1, 0], [1, 0, 0, 0.1], [0, 0, 0, 1.0]])


def write_tumvi(root: Path, frames: int = 8, hole: tuple[float, float] | None = None) -> Path:
    """A small TUM-VI export: 16-bit frames, 200 Hz IMU, 120 Hz mocap of the IMU."""
    mav = root / "mav0"
    (mav / "cam0/data").mkdir(parents=True)
    t0 = 1_520_000_000_000_000_000
    lines = ["#timestamp [ns],filename"]
    for k in range(frames):
        ns = t0 + k * 50_000_000
        pixels = (np.arange(64).reshape(8, 8) * 1000 + k * 256).astype(np.uint16)
        Image.fromarray(pixels).save(mav / "cam0/data" / f"{ns}.png")
        lines.append(f"{ns},{ns}.png")
    (mav / "cam0/data.csv").write_text("\n".join(lines) + "\n")
    (mav / "imu0").mkdir()
    t_imu = np.arange(-10, frames * 10 + 10) * 5_000_000
    rows = ["#timestamp [ns],w_RS_S_x,w_RS_S_y,w_RS_S_z,a_RS_S_x,a_RS_S_y,a_RS_S_z"]
    rows += [f"{t0 + t},0.1,0.2,0.3,1.0,2.0,9.81" for t in t_imu]
    (mav / "imu0/data.csv").write_text("\n".join(rows) + "\n")
    (mav / "mocap0").mkdir()
    rows = ["#timestamp [ns],p_RS_R_x [m],p_RS_R_y [m],p_RS_R_z [m],q_RS_w,q_RS_x,q_RS_y,q_RS_z"]
    for j in range(-3, int(frames * 0.05 * 120) + 3):
        t = j / 120
        if hole and hole[0] < t < hole[1]:
            continue
        rows.append(f"{t0 + round(t * 1e9)},{t:.12f},0,0,1,0,0,0")  # 1 m/s along x
    (mav / "mocap0/data.csv").write_text("\n".join(rows) + "\n")
    (root / "dso").mkdir()
    matrix = "\n".join(f"  - [{', '.join(str(v) for v in row)}]" for row in T_CAM_IMU)
    (root / "dso/camchain.yaml").write_text(
        f"cam0:\n  T_cam_imu:\n{matrix}\n  camera_model: pinhole\n"
        "  distortion_model: equidistant\n  intrinsics: [190.9, 190.8, 254.9, 256.9]\n"
        "  resolution: [512, 512]\n  rostopic: /cam0/image_raw\n"
    )
    return root
