"""What a folder looks like, for the hint in a "not a dataset" error.

A user who points ``--data`` at EuRoC without ``--dataset euroc``, or at one KITTI sequence
folder instead of the dataset root, should be told what to type, not only that the layout
is wrong. Only the folder names are looked at; nothing is read.
"""

from __future__ import annotations

from pathlib import Path


def layout_hint(root: str | Path, expected: str) -> str:
    """``"; it looks like …: give …"`` for a folder that is not an ``expected`` dataset, or
    ``""`` when it looks like nothing vsvio knows.

    Args:
        root: the folder given as ``--data``.
        expected: the dataset name it was read as (``kitti``, ``euroc``, ``tumvi``).
    """
    root = Path(root)
    if not root.is_dir():
        return ""
    # one recording (ROOT/mav0) or a folder of them (ROOT/NAME/mav0); no deeper walk
    mav0 = [p / "mav0" for p in [root, *_folders(root)] if (p / "mav0").is_dir()]
    if mav0 and expected == "kitti":
        if any((m / "mocap0").is_dir() for m in mav0):  # TUM-VI's motion capture
            return "; it looks like TUM-VI data (mav0/ with mocap0/): add --dataset tumvi"
        return "; it looks like EuRoC data (mav0/): add --dataset euroc"
    if (root / "image_2").is_dir() or (root / "times.txt").is_file():
        if root.parent.name == "sequences":
            return (
                f"; it looks like one KITTI sequence folder: give the dataset root, "
                f"--data {root.parent.parent} (and the sequence name {root.name})"
            )
        return "; it looks like one KITTI sequence folder: vsvio reads ROOT/sequences/NN/"
    if expected != "kitti" and ((root / "sequences").is_dir() or (root / "imus").is_dir()):
        return "; it looks like a KITTI-layout dataset (sequences/): add --dataset kitti"
    return ""


def _folders(root: Path) -> list[Path]:
    try:
        return [p for p in root.iterdir() if p.is_dir()]
    except OSError:
        return []
