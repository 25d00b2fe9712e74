"""read_text: the one reader of a dataset's small text files."""

import pytest

from vsvio.data.text_io import read_text
from vsvio.errors import DataError


def test_reads_utf8_and_names_the_file_and_its_role(tmp_path):
    path = tmp_path / "calib.txt"
    path.write_text("P0: 1 2 3\n", encoding="utf-8")
    assert read_text(path, "calibration") == "P0: 1 2 3\n"
    with pytest.raises(DataError, match=r"missing\.txt: calibration file is missing"):
        read_text(tmp_path / "missing.txt", "calibration")
    (tmp_path / "latin1.txt").write_bytes("caf\xe9".encode("latin-1"))
    with pytest.raises(DataError, match=r"latin1\.txt: cannot read timestamps \(not UTF-8"):
        read_text(tmp_path / "latin1.txt", "timestamps")
    with pytest.raises(DataError, match="cannot read csv"):
        read_text(tmp_path, "csv")  # a folder
