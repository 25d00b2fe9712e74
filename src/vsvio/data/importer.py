"""A recording (ROS bag, EuRoC or TUM-VI folder) → one sequence of the KITTI layout.

The recipe is the same for every source, so that the same data gives the same files:

1. read the streams (:func:`vsvio.data.bag.read_bag` or
   :func:`vsvio.data.euroc.read_asl_streams`) and the rig (extrinsic, intrinsics);
2. choose the frames: ``start``/``duration``, then ``frame_rate``
   (:func:`vsvio.data.streams.select_frames`);
3. align: the IMU onto the frame grid and the ground truth onto the frames
   (:func:`vsvio.data.streams.align`, the code the EuRoC loader uses);
4. optionally turn the IMU into the vehicle convention (:mod:`vsvio.data.extrinsics`);
5. write ``sequences/NN/{image_2, times.txt, calib.txt, import.yaml}``, ``poses/NN.txt``
   (camera poses, the first one the identity, as KITTI's) and ``imus/NN.mat``.

``times.txt`` counts seconds from the first frame; ``import.yaml`` records the source, the
absolute time of frame 0 and everything the alignment reported.
"""

from __future__ import annotations

import logging
import os
import re
import shutil
from collections.abc import Callable, Iterable, Iterator
from dataclasses import asdict, dataclass, field
from enum import Enum
from pathlib import Path

import numpy as np

from vsvio.data.extrinsics import ImuFrame, Rig, imu_to_vehicle, parse_imu_frame, read_rig_yaml
from vsvio.data.kitti import sequence_paths
from vsvio.data.streams import NS, SensorStreams, align, select_frames
from vsvio.errors import DataError

logger = logging.getLogger(__name__)

PNG_LEVEL = 1  # as the simulator: fast encoding, slightly larger files
NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")
ASL_DATASETS = ("euroc", "tumvi")


class GtFrame(str, Enum):
    """Which frame a bag's ground-truth poses track."""

    IMU = "imu"
    CAMERA = "camera"


@dataclass
class ImportReport:
    """What one import did; ``to_dict`` is what ``--json`` prints and ``import.yaml`` keeps."""

    source: str
    kind: str
    sequence: str
    out: str
    frames: int
    frames_in_source: int
    duration_s: float
    frame_period_s: float
    imu_period_s: float
    start_ns: int
    has_gt: bool
    imu_frame: str
    t_cam_imu: list[list[float]] | None
    topics: dict[str, str] = field(default_factory=dict)
    dropped_frames: list[dict] = field(default_factory=list)
    imu_gaps: list[dict] = field(default_factory=list)
    clock_jumps: list[dict] = field(default_factory=list)
    duplicate_stamps: dict[str, int] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    def to_dict(self) -> dict:
        return asdict(self)


def import_bag(
    bag: str | os.PathLike,
    out: str | os.PathLike,
    image_topic: str,
    imu_topic: str,
    gt_topic: str | None = None,
    *,
    sequence_id: str = "00",
    frame_rate: float | None = None,
    start: float | None = None,
    duration: float | None = None,
    calib: str | os.PathLike | None = None,
    gt_frame: str = "imu",
    imu_frame: str = "imu",
    stamps: str = "header",
    force: bool = False,
) -> ImportReport:
    """Import one ROS 1 / ROS 2 bag as sequence ``sequence_id`` of the KITTI layout at ``out``.

    Args:
        bag: a ``.bag`` file, a ROS 2 bag folder, or a ``.db3`` / ``.mcap`` file.
        out: dataset root to write into.
        image_topic: ``sensor_msgs/Image`` or ``CompressedImage`` topic.
        imu_topic: ``sensor_msgs/Imu`` topic.
        gt_topic: optional pose topic (``PoseStamped``, ``TransformStamped``,
            ``PoseWithCovarianceStamped``, ``Odometry``).
        sequence_id: the sequence name, e.g. ``"00"``.
        frame_rate: subsample the camera to this rate (Hz).
        start: seconds after the first frame to start at.
        duration: seconds to keep.
        calib: a Kalibr ``camchain-imucam.yaml`` or ASL ``sensor.yaml`` giving ``T_cam_imu``
            (and the intrinsics).
        gt_frame: ``"imu"``: the ground truth is the IMU's pose (camera pose =
            ``P · inv(T_cam_imu)``); ``"camera"``: it is the camera's.
        imu_frame: ``"imu"`` keeps the IMU axes; ``"vehicle"`` rotates into KITTI's
            convention (needs ``calib``).
        stamps: ``"header"`` (sensor time) or ``"receive"`` (bag time).
        force: replace an existing sequence of that name.

    Raises:
        DataError: anything that cannot be read or aligned, in one line naming it.
    """
    from vsvio.data.bag import iter_images, read_bag

    _check_name(sequence_id)
    try:
        gt_frame = GtFrame(gt_frame)
    except ValueError:
        choices = ", ".join(f.value for f in GtFrame)
        raise DataError(f"--gt-frame {gt_frame!r}: choose one of {choices}") from None
    frame = parse_imu_frame(imu_frame)
    rig = Rig() if calib is None else read_rig_yaml(calib, image_topic)
    notes = []
    if gt_frame is GtFrame.CAMERA:
        rig.t_gt_cam = np.eye(4)
    elif gt_topic is not None and calib is None:
        notes.append("no --calib: the ground truth is taken as the camera's pose")
    if frame is ImuFrame.VEHICLE and rig.t_cam_imu is None:
        raise DataError(
            "--imu-frame vehicle needs the camera-IMU extrinsic: give --calib "
            "(a Kalibr camchain-imucam.yaml or an ASL sensor.yaml)"
        )
    _check_free(out, sequence_id, force)
    found = read_bag(bag, image_topic, imu_topic, gt_topic, stamps)

    def images(index: np.ndarray) -> Iterator[np.ndarray]:
        return iter_images(bag, image_topic, found.image_messages[index])

    topics = {t: found.topics[t] for t in (image_topic, imu_topic, gt_topic) if t is not None}
    return _convert(
        found.streams, rig, images, out, sequence_id, frame_rate, start, duration, frame, force,
        gt_required=gt_topic is not None,
        fields={
            "kind": "ros1" if Path(bag).suffix == ".bag" else "ros2",
            "topics": topics,
            "clock_jumps": [asdict(j) for j in found.clock_jumps],
            "duplicate_stamps": dict(found.duplicates),
            "notes": notes,
        },
    )  # fmt: skip


def import_asl(
    seq_dir: str | os.PathLike,
    out: str | os.PathLike,
    dataset: str = "euroc",
    *,
    sequence_id: str = "00",
    frame_rate: float | None = None,
    start: float | None = None,
    duration: float | None = None,
    imu_frame: str = "imu",
    force: bool = False,
) -> ImportReport:
    """Import one EuRoC or TUM-VI sequence folder (holding ``mav0``) into the KITTI layout.

    The streams and the rig come from the dataset's own reader, so the result is what
    ``--dataset euroc`` / ``tumvi`` loads, cut to the frames chosen, and written exactly as
    :func:`import_bag` writes the same data recorded as a bag.
    """
    from vsvio.data.bag import pil_pixels
    from vsvio.data.euroc import GT_FOLDER, euroc_rig, read_asl_streams
    from vsvio.data.tumvi import GT_FOLDER as TUMVI_GT
    from vsvio.data.tumvi import tumvi_rig

    if dataset not in ASL_DATASETS:
        raise DataError(f"--dataset {dataset!r}: choose one of {', '.join(ASL_DATASETS)}")
    _check_name(sequence_id)
    frame = parse_imu_frame(imu_frame)
    seq_dir = Path(seq_dir)
    if not (seq_dir / "mav0").is_dir():
        raise DataError(f"{seq_dir}: not an ASL sequence (no mav0/ folder)")
    _check_free(out, sequence_id, force)
    streams, paths = read_asl_streams(seq_dir, GT_FOLDER if dataset == "euroc" else TUMVI_GT)
    rig = euroc_rig(seq_dir) if dataset == "euroc" else tumvi_rig(seq_dir)

    def images(index: np.ndarray) -> Iterator[np.ndarray]:
        from PIL import Image

        for i in index:
            try:
                with Image.open(paths[i]) as img:
                    img.load()
                    yield pil_pixels(img, str(paths[i]))
            except (OSError, SyntaxError, ValueError) as exc:
                raise DataError(f"{paths[i]}: cannot decode image ({exc})") from None

    return _convert(
        streams, rig, images, out, sequence_id, frame_rate, start, duration, frame, force,
        gt_required=False, fields={"kind": dataset},
    )  # fmt: skip


def _check_name(name: str) -> None:
    if not NAME_PATTERN.fullmatch(name or ""):
        raise DataError(f"--sequence-id {name!r}: use letters, digits, '_', '.' or '-' (e.g. 00)")


def _check_free(root: str | os.PathLike, name: str, force: bool) -> None:
    existing = [p for p in sequence_paths(root, name).values() if p.exists()]
    if existing and not force:
        raise DataError(
            f"{existing[0]}: sequence {name} already exists; pass --force to replace it"
        )


def _convert(
    streams: SensorStreams,
    rig: Rig,
    images: Callable[[np.ndarray], Iterable[np.ndarray]],
    out: str | os.PathLike,
    name: str,
    frame_rate: float | None,
    start: float | None,
    duration: float | None,
    frame: ImuFrame,
    force: bool,
    gt_required: bool,
    fields: dict,
) -> ImportReport:
    """Steps 2-5 of the recipe; ``fields`` go into the report as they are."""
    chosen = select_frames(streams.frame_ns, start, duration, frame_rate)
    aligned = align(streams.select_frames(chosen), require_poses=gt_required)
    index = chosen[aligned.index]
    imu, t_cam_imu = aligned.imu, rig.t_cam_imu
    if frame is ImuFrame.VEHICLE:
        if t_cam_imu is None:
            raise DataError(f"{streams.source}: --imu-frame vehicle needs T_cam_imu")
        imu, t_cam_imu = imu_to_vehicle(imu, t_cam_imu)
    poses = None
    if aligned.gt_poses is not None:
        cams = aligned.gt_poses @ rig.t_gt_cam
        poses = np.linalg.inv(cams[0]) @ cams  # KITTI's convention: frame 0 at the identity
        poses[0] = np.eye(4)  # exactly, not with rounding off the axes
    calib = Rig(t_cam_imu, rig.t_gt_cam, rig.camera_matrix).calib()
    times = (aligned.frame_ns - aligned.frame_ns[0]) * NS
    rep = aligned.report
    notes = list(fields.pop("notes", []))
    if rep.gt_dropped:
        notes.append(f"ground truth left out: {rep.gt_dropped}")
    report = ImportReport(
        source=streams.source,
        sequence=name,
        out=str(out),
        frames=len(index),
        frames_in_source=len(streams.frame_ns),
        duration_s=float(times[-1]),
        frame_period_s=rep.frame_period_s,
        imu_period_s=rep.imu_period_s,
        start_ns=int(aligned.frame_ns[0]),
        has_gt=poses is not None,
        imu_frame=frame.value,
        t_cam_imu=None if t_cam_imu is None else np.asarray(t_cam_imu).tolist(),
        dropped_frames=[asdict(g) for g in rep.dropped_frames],
        imu_gaps=[asdict(g) for g in rep.imu_gaps],
        notes=notes,
        **fields,
    )
    _write_sequence(out, name, images(index), times, imu, poses, calib, report, force)
    return report


def _write_sequence(
    root: str | os.PathLike,
    name: str,
    images: Iterable[np.ndarray],
    times: np.ndarray,
    imu: np.ndarray,
    poses: np.ndarray | None,
    calib: dict[str, np.ndarray],
    report: ImportReport,
    force: bool,
) -> None:
    """Write the KITTI-layout files of one sequence; nothing is left half-written."""
    import yaml
    from PIL import Image

    from vsvio.atomic import atomic_directory
    from vsvio.data.imu_io import write_imu_mat
    from vsvio.sim.writer import format_calib
    from vsvio.trajectory_io import write_kitti

    paths = sequence_paths(root, name)
    with atomic_directory(paths["sequence"], overwrite=force) as tmp:
        image_dir = tmp / "image_2"
        image_dir.mkdir()
        first: tuple[int, ...] | None = None
        written = 0
        for i, pixels in enumerate(images):
            if first is None:
                first = pixels.shape
            elif pixels.shape != first:
                raise DataError(
                    f"frame {i} is {_describe(pixels.shape)} but frame 0 is {_describe(first)}; "
                    "every frame of a sequence must have one size and colour mode"
                )
            Image.fromarray(pixels).save(image_dir / f"{i:06d}.png", compress_level=PNG_LEVEL)
            written += 1
        if written != len(times):
            raise DataError(f"sequence {name}: wrote {written} frames, expected {len(times)}")
        (tmp / "times.txt").write_text("".join(f"{t:.9f}\n" for t in times))
        if calib:  # calib.txt is optional in the layout: none beats an empty one
            (tmp / "calib.txt").write_text(format_calib(calib))
        (tmp / "import.yaml").write_text(yaml.safe_dump(report.to_dict(), sort_keys=False))
        # The old sequence goes before its poses/IMU are replaced, as the simulator does.
        if force and paths["sequence"].exists():
            shutil.rmtree(paths["sequence"])
        if poses is not None:
            write_kitti(paths["poses"], poses)
        elif paths["poses"].exists():
            paths["poses"].unlink()  # a replaced sequence must not keep stale ground truth
        write_imu_mat(paths["imu"], imu)
    logger.info("wrote sequence %s (%d frames) under %s", name, len(times), root)


def _describe(shape: tuple[int, ...]) -> str:
    kind = "grey" if len(shape) == 2 else "RGB"
    return f"{shape[0]}×{shape[1]} {kind}"
