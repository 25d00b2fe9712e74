"""The strict frame listing and header check: every misnamed frame is named, none is skipped."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from vsvio.data.image_files import check_headers, image_header, list_frames
from vsvio.data.kitti import KITTIOdometry
from vsvio.errors import DataError


def frames_folder(tmp_path: Path, names: list[str]) -> Path:
    folder = tmp_path / "image_2"
    folder.mkdir()
    for name in names:
        (folder / name).write_bytes(b"")  # the listing looks at names only
    return folder


def test_listing_is_in_frame_order(tmp_path: Path) -> None:
    names = [f"{i:06d}.png" for i in range(12)]
    folder = frames_folder(tmp_path, [*reversed(names), ".DS_Store"])
    assert [p.name for p in list_frames(folder)] == names


def test_any_single_width_and_spelling_is_accepted(tmp_path: Path) -> None:
    folder = frames_folder(tmp_path, [f"{i:03d}.PNG" for i in range(4)])
    assert [p.name for p in list_frames(folder)] == ["000.PNG", "001.PNG", "002.PNG", "003.PNG"]


@pytest.mark.parametrize(
    ("names", "named", "problem"),
    [
        # 000003.png renamed 000099.png: the count is the same, the pairing is not
        ([*(f"{i:06d}.png" for i in (0, 1, 2, 99, 4, 5))], "000003.png", "frame 3 is missing"),
        ([*(f"{i:06d}.png" for i in range(1, 5))], "000000.png", "frame 0 is missing"),
        (["0.png", "1.png", "9.png", "10.png"], "10.png", "different width"),
        ([*(f"{i:06d}.png" for i in range(5)), "9.png"], "9.png", "different width"),
        ([*(f"{i:06d}.png" for i in range(5)), "copy.png"], "copy.png", "not a frame file"),
        ([*(f"{i:06d}.png" for i in range(5)), "000002 (1).png"], "000002 (1).png", "not a"),
        (["000000.png", "000001.PNG", "000002.png"], "000001.PNG", "suffix differs"),
        (["000000.png", "000001.jpg"], "000001.jpg", "not a frame file"),
        (["000000.png", "notes.txt"], "notes.txt", "not a frame file"),
    ],
)
def test_a_misnamed_frame_is_named(tmp_path: Path, names, named: str, problem: str) -> None:
    folder = frames_folder(tmp_path, names)
    with pytest.raises(DataError, match=problem) as info:
        list_frames(folder)
    assert str(folder / named) in str(info.value)


def test_empty_or_missing_folder(tmp_path: Path) -> None:
    with pytest.raises(DataError, match="no PNG images"):
        list_frames(frames_folder(tmp_path, []))
    with pytest.raises(DataError, match="image folder is missing"):
        list_frames(tmp_path / "nope")


def save(path: Path, shape: tuple[int, ...]) -> None:
    Image.fromarray(np.zeros(shape, dtype=np.uint8)).save(path)


def test_headers_must_agree(tmp_path: Path) -> None:
    paths = [tmp_path / f"{i}.png" for i in range(3)]
    for p in paths:
        save(p, (8, 12, 3))
    assert check_headers(paths) == (8, 12, "RGB") == image_header(paths[0])
    save(paths[2], (8, 10, 3))
    with pytest.raises(DataError, match=r"2.png: 10×8 RGB, but 0.png is 12×8 RGB"):
        check_headers(paths)
    save(paths[2], (8, 12))  # grey among colour frames
    with pytest.raises(DataError, match=r"2.png: 12×8 L, but 0.png is 12×8 RGB"):
        check_headers(paths)
    paths[1].write_bytes(b"not a png")
    with pytest.raises(DataError, match="1.png: cannot read image header"):
        check_headers(paths)


def test_the_loader_refuses_a_renamed_frame(kitti_root: Path) -> None:
    image_dir = kitti_root / "sequences/00/image_2"
    (image_dir / "000003.png").rename(image_dir / "000099.png")
    with pytest.raises(DataError, match="000003.png: frame 3 is missing, but 000099.png"):
        KITTIOdometry(kitti_root, sequences=["00"])


def test_the_loader_refuses_a_frame_of_another_size(kitti_root: Path) -> None:
    save(kitti_root / "sequences/01/image_2/000005.png", (24, 41, 3))
    with pytest.raises(DataError, match="01/image_2/000005.png: 41×24 RGB"):
        KITTIOdometry(kitti_root)
