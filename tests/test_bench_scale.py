"""bench/scale/scale_analysis.py: which training pose files ``--train-poses`` names."""

from __future__ import annotations

from helpers.scripts import load_script


def _script():
    return load_script("bench/scale/scale_analysis.py")


def test_a_folder_names_its_pose_files_and_a_file_names_itself(tmp_path):
    folder = tmp_path / "poses"
    folder.mkdir()
    for name in ("01.txt", "00.txt", "notes.md"):
        (folder / name).write_text("")
    single = tmp_path / "other" / "07.txt"
    single.parent.mkdir()
    single.write_text("")

    files = _script().pose_files([folder, single])

    assert files == [folder / "00.txt", folder / "01.txt", single]
