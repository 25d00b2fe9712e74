"""bench/curves/learning_curve.py: the linked dataset root and the points read back."""

from __future__ import annotations

from pathlib import Path

from helpers.scripts import load_script


def _script():
    return load_script("bench/curves/learning_curve.py")


def _points(tmp_path: Path, lines: list[str]) -> list[dict]:
    """``read_points`` of a ``train.log`` holding ``lines`` as the trainer logs them."""
    prefix = "2026-12-18 00:00:00,000 INFO vsvio.train.trainer: "
    log = tmp_path / "train.log"
    log.write_text("\n".join(prefix + line for line in lines))
    return _script().read_points(log)


def _root(path: Path, names: list[str]) -> Path:
    for name in names:
        (path / "sequences" / name / "image_2").mkdir(parents=True)
        (path / "poses").mkdir(exist_ok=True)
        (path / "imus").mkdir(exist_ok=True)
        (path / "poses" / f"{name}.txt").write_text(name)
        (path / "imus" / f"{name}.mat").write_text(name)
    return path


def test_the_test_drives_are_renamed_after_the_training_worlds(tmp_path):
    train = _root(tmp_path / "train", ["00", "01", "02"])
    test = _root(tmp_path / "test", ["00", "01"])
    names = _script().link_root(tmp_path / "out", train, ["00", "01"], test, [])
    assert names == ["03", "04"]  # after every training-root sequence, 02 included
    out = tmp_path / "out"
    assert sorted(p.name for p in (out / "sequences").iterdir()) == ["00", "01", "03", "04"]
    assert (out / "poses" / "04.txt").read_text() == "01"  # test drive 01, renamed
    assert (out / "sequences" / "03").resolve() == (test / "sequences" / "00").resolve()


def test_test_drives_in_the_training_root_keep_their_names(tmp_path):
    root = _root(tmp_path / "ksim", ["00", "01", "06", "09"])
    names = _script().link_root(tmp_path / "out", root, ["00", "01"], root, ["06", "09"])
    assert names == ["06", "09"]
    assert (tmp_path / "out" / "imus" / "09.mat").read_text() == "09"


def test_extra_training_worlds_are_numbered_after_every_drive_linked(tmp_path):
    train = _root(tmp_path / "train", ["00", "01", "02"])
    test = _root(tmp_path / "test", ["00"])
    extra = _root(tmp_path / "extra", ["00", "01"])
    script, out = _script(), tmp_path / "out"
    taken = ["00", "01", *script.link_root(out, train, ["00", "01"], test, [])]
    assert script.link_extra(out, extra, taken) == ["04", "05"]  # after test drive 03
    assert (out / "poses" / "05.txt").read_text() == "01"
    assert (out / "sequences" / "04").resolve() == (extra / "sequences" / "00").resolve()


def test_a_curve_from_a_warmup_keeps_that_stage_and_overrides_nothing(tmp_path):
    from omegaconf import OmegaConf

    from vsvio.config import load_config

    base = OmegaConf.create(OmegaConf.to_container(load_config("tiny", [])))
    script = _script()
    plain = script.curve_stages(base.copy(), 60, 5e-4, False, {"data.stride": 1})
    assert [s.name for s in plain.train.stages] == ["joint"]
    assert plain.train.selection_override == "full" and plain.data.stride == 1
    warm = script.curve_stages(base.copy(), 60, 5e-4, True, {})
    assert [s.name for s in warm.train.stages] == ["warmup", "joint"]
    assert warm.train.stages[0].selection == base.train.stages[0].selection  # as trained
    assert warm.train.stages[1].selection == "full" and warm.train.selection_override is None
    # the config the curve writes is one the trainer accepts
    load_config(_save(warm, tmp_path / "curve.yaml"), [])


def test_a_curve_continues_a_warmup_or_another_curve_as_each_was_trained(tmp_path):
    import torch

    from vsvio.model.checkpoint import checkpoint_dict
    from vsvio.model.vio import build_model

    script, model = _script(), build_model("tiny")
    for first, expected in (("warmup", True), ("joint", False)):
        run_config = {"train": {"stages": [{"name": first}, {"name": "joint"}]}}
        path = tmp_path / f"{first}.pt"
        torch.save(checkpoint_dict(model, {"run_config": run_config}), path)
        assert script.began_with_warmup(path) is expected


def _save(cfg, path: Path) -> str:
    from omegaconf import OmegaConf

    OmegaConf.save(cfg, path)
    return str(path)


def test_points_come_from_the_validated_epochs_a_resumed_one_replacing_its_first_try(tmp_path):
    rows = _points(tmp_path, [
        "9200 training windows, 1150 steps per epoch, 1 process(es), device cpu, amp None",
        "epoch 1/60 [joint] loss 0.00537 (t 0.00462, angle 4.43e-06) usage 100.0% T 5.000 "
        "lr 0.0005 | val t_rel 9.59% r_rel 6.81 t_rmse 0.0688 m usage 100.0% | 480 s, 19 windows/s",
        "epoch 2/60 [joint] loss 0.00138 (t 0.00097, angle 1.1e-06) usage 100.0% T 5.000 "
        "lr 0.0005 | val t_rel 9.09% r_rel 4.70 t_rmse 0.0624 m usage 100.0% | 462 s, 19 windows/s",
        "epoch 2/60 [joint] loss 0.00130 (t 0.00090, angle 1.1e-06) usage 100.0% T 5.000 "
        "lr 0.0005 | val t_rel 8.50% r_rel 4.70 t_rmse 0.0600 m usage 100.0% | 462 s, 19 windows/s",
    ])  # fmt: skip
    assert [(r["epoch"], r["steps"], r["t_rel"]) for r in rows] == [(1, 1150, 9.59), (2, 2300, 8.5)]


def test_a_curve_from_a_warmup_counts_only_its_own_steps(tmp_path):
    rows = _points(tmp_path, [
        "starting from W/warmup.pt at epoch 4 (stage warmup): its weights and optimiser "
        "replace the train.flownet start",
        "14545 training windows, 1818 steps per epoch, 1 process(es), device cpu, amp None",
        "epoch 5/64 [joint] loss 0.00511 (t 0.00447, angle 3.36e-06) usage 100.0% T 5.000 "
        "lr 0.0005 | val t_rel 17.15% r_rel 6.49 t_rmse 0.1717 m usage 100.0% | 731 s",
    ])  # fmt: skip
    assert [(r["epoch"], r["steps"]) for r in rows] == [(5, 1818)]


def test_a_curve_of_averaged_weights_keeps_the_raw_weights_beside(tmp_path):
    rows = _points(tmp_path, [
        "9200 training windows, 1150 steps per epoch, 1 process(es), device cpu, amp None",
        "epoch 1/60 [joint] loss 0.00537 (t 0.00462, angle 4.43e-06) usage 100.0% T 5.000 "
        "lr 0.0005 | val t_rel 7.10% r_rel 6.81 t_rmse 0.0588 m usage 100.0% (raw weights: "
        "t_rel 9.59% t_rmse 0.0688 m) | 480 s, 19 windows/s",
    ])  # fmt: skip
    (row,) = rows
    assert (row["t_rel"], row["raw_t_rel"], row["raw_t_rmse"]) == (7.10, 9.59, 0.0688)
