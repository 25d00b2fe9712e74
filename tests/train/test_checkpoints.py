"""The run folder's checks (vsvio.train.checkpoints)."""

from __future__ import annotations

from vsvio.config import load_config, to_yaml
from vsvio.train.checkpoints import CONFIG_FILE, check_run_dir


def test_a_run_saved_before_a_new_option_still_resumes(tmp_path):
    cfg = load_config("tiny")
    saved = to_yaml(cfg)
    older = "".join(line for line in saved.splitlines(keepends=True)
                    if not line.strip().startswith("ema_decay:"))  # fmt: skip
    assert older != saved  # the option's line is gone, as in a folder written before it
    (tmp_path / CONFIG_FILE).write_text(older, encoding="utf-8")
    assert check_run_dir(tmp_path, cfg, resume=True) is None
    changed = load_config("tiny", ["train.seed=5"])
    assert "differs" in check_run_dir(tmp_path, changed, resume=True)
