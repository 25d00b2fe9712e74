"""Synthetic weights in the published layouts of ``../shared/data/layouts`` (each tensor its own
constant), for the importers' tests."""

from __future__ import annotations

import torch


def read_layout(path):
    """``key shape [dtype]`` lines → ``{key: (shape, dtype)}`` (comments and totals skipped)."""
    layout = {}
    for line in path.read_text().splitlines():
        parts = line.replace("\t", " ").split(" ", 1)
        if line.startswith("#") or len(parts) < 2 or "[" not in parts[1]:
            continue
        shape_text, _, rest = parts[1].strip().partition("]")
        if line.startswith("n_keys") or line.startswith("non-BN"):
            continue
        shape = [int(v) for v in shape_text.strip("[ ").split(",") if v.strip()]
        dtype = torch.int64 if "int64" in rest or parts[0].endswith("num_batches_tracked") else (
            torch.float32
        )  # fmt: skip
        layout[parts[0]] = (shape, dtype)
    return layout


def synthetic(layout) -> dict[str, torch.Tensor]:
    """Each tensor filled with its own constant (its index + 1)."""
    return {
        key: torch.full(shape, float(i + 1)).to(dtype)
        for i, (key, (shape, dtype)) in enumerate(layout.items())
    }
