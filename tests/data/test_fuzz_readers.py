"""Fuzzing every file reader: whatever the bytes, the only exception is a VSVIOError.

Each reader gets arbitrary bytes, arbitrary text, and text built from the format's own
pieces (numbers, separators, keys, near-misses), so that examples reach past the first
check into the parsing behind it. A reader may accept an input or refuse it with a
:class:`~vsvio.errors.VSVIOError`; anything else (a ``ValueError`` from numpy, a
``UnicodeDecodeError``, an ``IndexError``) is a bug that a user would see as a traceback.
"""

from __future__ import annotations

import io
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import scipy.io
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vsvio.data.euroc import (
    EuRoC,
    _read_csv_numbers,
    _read_frames,
    read_sensor_yaml,
    sensor_extrinsic,
)
from vsvio.data.image_files import check_files, check_headers, list_frames
from vsvio.data.imu_io import read_imu_mat
from vsvio.data.kitti import read_calib, read_times
from vsvio.data.sequence import read_image
from vsvio.errors import VSVIOError
from vsvio.trajectory_io import read_kitti, read_tum

# VSVIO_FUZZ_EXAMPLES=5000 for a long hunt; the suite runs 150 examples a reader
FUZZ = settings(
    max_examples=int(os.environ.get("VSVIO_FUZZ_EXAMPLES", "150")),
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)

NUMBER = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-(10**20), 10**20).map(str),
    st.sampled_from(["0", "1", "-1", "1e308", "1e999", "nan", "-inf", "0x10", "1,5", "", "٣"]),
)
TOKEN = st.one_of(NUMBER, st.text(max_size=6))
SEPARATOR = st.sampled_from([" ", "  ", "\t", ",", ", ", ":", ": "])


@st.composite
def rows(draw, width: st.SearchStrategy[int], token=TOKEN, prefix=None) -> str:
    """Lines of tokens, most with the format's width, some broken."""
    lines = []
    for _ in range(draw(st.integers(0, 8))):
        n = draw(width)
        sep = draw(SEPARATOR)
        head = [draw(prefix)] if prefix is not None else []
        lines.append(sep.join(head + [draw(token) for _ in range(n)]))
    return draw(st.sampled_from(["\n", "\r\n", "\n\n"])).join(lines)


def raw_bytes() -> st.SearchStrategy[bytes]:
    return st.one_of(
        st.binary(max_size=300),
        st.text(max_size=300).map(lambda t: t.encode("utf-8", "surrogatepass")),
        st.text(max_size=100).map(lambda t: t.encode("utf-16")),
    )


def content(structured: st.SearchStrategy[str]) -> st.SearchStrategy[bytes]:
    return st.one_of(raw_bytes(), structured.map(str.encode))


def only_vsvio_errors(reader: Callable[[Path], object], data: bytes, name: str) -> None:
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / name
        path.write_bytes(data)
        try:
            reader(path)
        except VSVIOError:
            pass


@FUZZ
@given(content(rows(st.sampled_from([12, 12, 13, 11]))))
def test_kitti_poses(data: bytes) -> None:
    only_vsvio_errors(read_kitti, data, "00.txt")


@FUZZ
@given(content(rows(st.sampled_from([8, 8, 7]))))
def test_tum_poses(data: bytes) -> None:
    only_vsvio_errors(read_tum, data, "pred.tum")


@FUZZ
@given(
    content(
        rows(
            st.sampled_from([12, 12, 11]),
            prefix=st.sampled_from(["P0:", "P2:", "Tr:", "P2", ":", "", "P2:P3:"]),
        )
    )
)
def test_calib_txt(data: bytes) -> None:
    only_vsvio_errors(read_calib, data, "calib.txt")


@FUZZ
@given(content(rows(st.sampled_from([1, 1, 1, 2]))))
def test_times_txt(data: bytes) -> None:
    only_vsvio_errors(read_times, data, "times.txt")


def _mat_bytes(value: object, key: str) -> bytes:
    buf = io.BytesIO()
    scipy.io.savemat(buf, {key: value})
    return buf.getvalue()


def _filled(shape: tuple[int, int], dtype: type) -> np.ndarray:
    with np.errstate(invalid="ignore"):  # nan → int8 is one of the inputs, on purpose
        return np.resize(np.array([np.nan, 1.0, -np.inf, 9.81]), shape).astype(dtype)


MAT_VALUES = st.one_of(
    st.tuples(
        st.tuples(st.integers(0, 25), st.integers(0, 8)),
        st.sampled_from([np.float64, np.float32, np.int8, np.complex128]),
    ).map(lambda v: _filled(*v)),
    st.text(max_size=10),
    st.lists(st.floats(), max_size=12).map(np.array),
    st.just({"nested": np.ones(3)}),
)


@FUZZ
@given(
    st.one_of(
        raw_bytes(),
        st.tuples(MAT_VALUES, st.sampled_from(["imu_data_interp", "imu", "x"])).map(
            lambda v: _mat_bytes(*v)
        ),
        st.tuples(MAT_VALUES, st.integers(0, 400)).map(
            lambda v: _mat_bytes(v[0], "imu_data_interp")[: v[1]]  # truncated
        ),
    )
)
def test_imu_mat(data: bytes) -> None:
    only_vsvio_errors(read_imu_mat, data, "00.mat")


@FUZZ
@given(content(rows(st.sampled_from([7, 7, 17, 3]))))
def test_euroc_csv_numbers(data: bytes) -> None:
    only_vsvio_errors(lambda p: _read_csv_numbers(p, 7), data, "data.csv")


@FUZZ
@given(
    content(
        st.one_of(
            st.lists(
                st.tuples(st.integers(0, 5), st.sampled_from(["0.png", "1.png", "5.png", "x", ""])),
                max_size=6,
            ).map(lambda r: "#timestamp,filename\n" + "\n".join(f"{a},{b}" for a, b in r)),
            rows(st.sampled_from([2, 2, 3]), token=st.sampled_from(["0", "1", "1.png", " "])),
        )
    )
)
def test_euroc_camera_list(data: bytes) -> None:
    with tempfile.TemporaryDirectory() as folder:
        cam = Path(folder) / "cam0"
        (cam / "data").mkdir(parents=True)
        for k in (0, 1, 5):
            (cam / "data" / f"{k}.png").write_bytes(b"")
        (cam / "data.csv").write_bytes(data)
        try:
            _read_frames(cam)
        except VSVIOError:
            pass


YAML_PIECES = st.sampled_from(
    [
        "%YAML:1.0\n",
        "T_BS:\n  cols: 4\n  rows: 4\n  data: [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]\n",
        "T_BS:\n  data: [1, 2, 3]\n",
        "T_BS: 5\n",
        "T_BS:\n  data: [.nan, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15]\n",
        "T_BS: [1, 2]\n",
        "intrinsics: [458.6, 457.2, 367.2, 248.3]\n",
        "intrinsics: [1, 2]\n",
        "intrinsics: oops\n",
        "intrinsics: {a: 1}\n",
        "- a list\n",
        "key: [unclosed\n",
        "&a [*a]\n",
        "\t tab: bad\n",
    ]
)


@FUZZ
@given(content(st.lists(YAML_PIECES, max_size=4).map("".join)))
def test_euroc_sensor_yaml(data: bytes) -> None:
    only_vsvio_errors(read_sensor_yaml, data, "sensor.yaml")
    only_vsvio_errors(sensor_extrinsic, data, "sensor.yaml")


@FUZZ
@given(content(st.lists(YAML_PIECES, max_size=4).map("".join)))
def test_euroc_sequence_with_a_fuzzed_camera_yaml(data: bytes) -> None:
    """The intrinsics and extrinsics of ``cam0/sensor.yaml`` as the loader reads them."""
    with tempfile.TemporaryDirectory() as folder:
        root = _tiny_euroc(Path(folder) / "S")
        (root / "mav0/cam0/sensor.yaml").write_bytes(data)
        try:
            EuRoC(root)
        except VSVIOError:
            pass


def _tiny_euroc(root: Path) -> Path:
    from PIL import Image

    cam = root / "mav0/cam0"
    (cam / "data").mkdir(parents=True)
    frames = 10**18 + np.arange(3) * 50_000_000
    lines = ["#timestamp [ns],filename"]
    for ns in frames:
        Image.fromarray(np.zeros((4, 6), np.uint8)).save(cam / "data" / f"{ns}.png")
        lines.append(f"{ns},{ns}.png")
    (cam / "data.csv").write_text("\n".join(lines) + "\n")
    (root / "mav0/imu0").mkdir()
    imu = [f"{10**18 + k * 5_000_000},0,0,0,0,0,9.81" for k in range(25)]
    (root / "mav0/imu0/data.csv").write_text("#t,w,w,w,a,a,a\n" + "\n".join(imu) + "\n")
    return root


FILE_NAME = st.one_of(
    st.integers(0, 12).map(lambda k: f"{k:06d}.png"),
    st.integers(0, 12).map(lambda k: f"{k}.png"),
    st.integers(0, 12).map(lambda k: f"{k:06d}.PNG"),
    st.sampled_from(["copy.png", "000001 (1).png", ".hidden", "x.jpg", "000000.png.bak", "-1.png"]),
    st.text(
        st.characters(blacklist_characters="/\x00", blacklist_categories=["Cs"]),
        min_size=1,
        max_size=12,
    ),
)


@FUZZ
@given(st.lists(FILE_NAME, max_size=10, unique=True))
def test_image_listing(names: list[str]) -> None:
    with tempfile.TemporaryDirectory() as folder:
        image_dir = Path(folder) / "image_2"
        image_dir.mkdir()
        made = []
        for name in names:
            if name in (".", ".."):
                continue
            try:
                (image_dir / name).write_bytes(b"")
            except OSError:  # a name the file system refuses (too long, …) is no input
                continue
            made.append(name)
        try:
            frames = list_frames(image_dir)
        except VSVIOError:
            return
        # accepted: exactly the numbered files 0…N-1, in order
        assert [int(p.stem) for p in frames] == list(range(len(frames)))
        assert len(frames) == len([n for n in made if not n.startswith(".")])


def _png_bytes() -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.arange(48, dtype=np.uint8).reshape(4, 4, 3)).save(buf, format="PNG")
    return buf.getvalue()


PNG = _png_bytes()


@FUZZ
@given(
    st.one_of(
        raw_bytes(),
        st.integers(0, len(PNG)).map(lambda n: PNG[:n]),  # truncated
        st.tuples(st.integers(0, len(PNG) - 1), st.integers(0, 255)).map(
            lambda v: PNG[: v[0]] + bytes([v[1]]) + PNG[v[0] + 1 :]  # one byte flipped
        ),
    )
)
def test_image_files(data: bytes) -> None:
    only_vsvio_errors(read_image, data, "000000.png")
    only_vsvio_errors(lambda p: check_headers([p, p]), data, "000000.png")
    only_vsvio_errors(lambda p: check_files([p]), data, "000000.png")


@pytest.mark.parametrize(
    "reader", [read_kitti, read_tum, read_calib, read_times, read_imu_mat, read_sensor_yaml]
)
def test_a_missing_file_or_a_folder_is_a_vsvio_error(reader, tmp_path: Path) -> None:
    for path in (tmp_path / "absent", tmp_path):
        with pytest.raises(VSVIOError):
            reader(path)
