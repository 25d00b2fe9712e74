"""One DDP worker for test_trainer.py, launched by ``torchrun --nproc_per_node=2``.

Usage: ``ddp_worker.py CONFIG_YAML RUN_DIR PARAMS_DIR``. Every rank trains through the
library (as ``vsvio train`` does) and then writes its final parameters to
``PARAMS_DIR/rank<R>.pt`` so that the test can compare them. Rank ``R > 0`` is given
``RUN_DIR-rank<R>`` as its run folder, so the test can prove that it wrote nothing there.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import torch

from vsvio.config import load_run_config
from vsvio.train import train


def main() -> None:
    config, run_dir, params_dir = (Path(a) for a in sys.argv[1:4])
    rank = int(os.environ["RANK"])
    if rank > 0:
        run_dir = run_dir.with_name(f"{run_dir.name}-rank{rank}")
    cfg = load_run_config(config)
    result = train(cfg, run_dir)
    # parameters only: BatchNorm running statistics are per-rank between DDP's broadcasts
    params = {k: v.detach().cpu() for k, v in result.model.named_parameters()}
    params_dir.mkdir(parents=True, exist_ok=True)
    torch.save({"params": params, "steps": result.state.global_step}, params_dir / f"rank{rank}.pt")


if __name__ == "__main__":
    main()
