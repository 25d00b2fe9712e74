"""``vsvio info``, ``import-original``, ``import-flownet``, ``models``, ``reconfigure``: model
commands."""

from __future__ import annotations

import json
from pathlib import Path

import typer
from rich.table import Table

from vsvio.cli._app import app, console, err_console

_USAGES = (1.0, 0.5, 0.2)


def model_summary(model) -> dict:
    """Parameters and FLOPs of a :class:`~vsvio.model.VIO` as a plain dict."""
    from vsvio.model.flops import BLIND_BRANCH, PARTS, flops_per_step, gflops_per_frame

    cfg = model.config
    params = model.parameter_counts()
    flops = flops_per_step(cfg, used_visual=True, policy=True)
    return {
        "preset": model.preset,
        "model_config": cfg.to_dict(),
        "parameters": params,
        "flops_convention": "FLOPs = 2 x MAC (torch.utils.flop_counter); LSTM counted by hand",
        "gflops_per_step": {
            part: flops[part] / 1e9
            for part in (*PARTS, BLIND_BRANCH, "total")
            if part != BLIND_BRANCH or flops[part]
        },  # fmt: skip
        "gflops_per_frame": {
            f"usage={u:g}": gflops_per_frame(cfg, u, policy=True) for u in _USAGES
        },
    }


def _meta_model(preset: str):
    import torch

    from vsvio.model import build_model

    # The meta device allocates nothing: `info --preset paper` is instant.
    return build_model(preset, device=torch.device("meta"))


@app.command()
def info(
    preset: str = typer.Option(None, "--preset", help="Model preset: paper or tiny."),
    checkpoint: Path = typer.Option(
        None, "--checkpoint", help="A vsvio checkpoint (.pt), shipped model or export folder."
    ),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object on stdout."),
) -> None:
    """Parameter count and per-part FLOPs of a model preset or checkpoint."""
    from vsvio.errors import ModelError

    if (preset is None) == (checkpoint is None):
        raise ModelError("give exactly one of --preset (paper, tiny) or --checkpoint CKPT")
    if checkpoint is not None:
        from vsvio.model.zoo import is_export_folder

        if is_export_folder(checkpoint):  # its sizes are in the manifest: count on a skeleton
            import torch

            from vsvio.export import load_export
            from vsvio.model import build_model

            exported = load_export(checkpoint)
            model = build_model(exported.config, device=torch.device("meta"))
            model.preset = exported.preset
            meta = exported.meta
        else:
            from vsvio.model import load_checkpoint

            model, ckpt = load_checkpoint(checkpoint)
            meta = ckpt.get("meta", {})
        summary = model_summary(model)
        summary["checkpoint"] = str(checkpoint)
        summary["meta"] = meta
    else:
        summary = model_summary(_meta_model(preset))
    if as_json:
        typer.echo(json.dumps(summary, indent=2, default=str))
        return
    table = Table(title=f"vsvio model '{summary['preset']}'", caption=summary["flops_convention"])
    table.add_column("part")
    table.add_column("parameters", justify="right")
    table.add_column("GFLOPs / step", justify="right")
    for part, gflops in summary["gflops_per_step"].items():
        if part == "total":
            table.add_section()
        table.add_row(part, f"{summary['parameters'][part]:,}", f"{gflops:.4f}")
    console.print(table)
    per_frame = ", ".join(f"{k}: {v:.3f}" for k, v in summary["gflops_per_frame"].items())
    console.print(f"GFLOPs per frame (usage·encoder + rest): {per_frame}", highlight=False)
    cfg = summary["model_config"]
    console.print(
        f"input {cfg['image_size'][0]}x{cfg['image_size'][1]}, width {cfg['visual_width']:g}, "
        f"v_dim {cfg['v_dim']}, i_dim {cfg['i_dim']}, fusion {cfg['fusion']}, "
        f"LSTM {cfg['lstm_layers']}x{cfg['lstm_hidden']}",
        highlight=False,
    )


@app.command("import-original")
def import_original_cmd(
    path: Path = typer.Argument(..., help="Original Visual-Selective-VIO .model file."),
    out: Path = typer.Option(..., "--out", help="vsvio checkpoint to write (.pt)."),
) -> None:
    """Convert a published Visual-Selective-VIO checkpoint into a vsvio one (paper preset)."""
    from vsvio.model import import_original

    model, target = import_original(path, out)
    total = model.parameter_counts()["total"]
    console.print(f"wrote {target} (paper preset, {total:,} parameters)", highlight=False)


@app.command("reconfigure")
def reconfigure_cmd(
    checkpoint: str = typer.Argument(..., help="Checkpoint file or shipped model name."),
    out: Path = typer.Option(..., "--out", help="Checkpoint to write (.pt)."),
    set_: list[str] = typer.Option(
        ..., "--set", help="A model option that owns no weights, model.a=b (repeatable)."
    ),
) -> None:
    """Copy a trained model with options that own no weights changed, e.g.
    model.inertial_with_vision=false."""
    from vsvio.model.reconfigure import reconfigure_checkpoint

    target = reconfigure_checkpoint(checkpoint, out, list(set_))
    console.print(f"wrote {target} ({' '.join(set_)})", highlight=False)


@app.command("import-flownet")
def import_flownet_cmd(
    path: Path = typer.Argument(..., help="flownets_bn_EPE2.459.pth.tar (FlowNet-S, BN)."),
    out: Path = typer.Option(..., "--out", help="vsvio checkpoint to write (.pt)."),
    preset: str = typer.Option(
        "paper", "--preset", help="Model preset: paper for FlowNet-S, or a pretrain-flow run's."
    ),
    seed: int = typer.Option(0, "--seed", help="Seed for the layers FlowNet does not cover."),
) -> None:
    """A fresh model whose visual encoder starts from FlowNet-S weights (as the paper did)."""
    import torch

    from vsvio.model import build_model, load_flownet, save_checkpoint

    torch.manual_seed(seed)
    model = build_model(preset)
    report = load_flownet(path, model)
    save_checkpoint(out, model, meta={"flownet": str(path), "seed": seed})
    err_console.print(
        f"FlowNet-S: {len(report.matched)} keys matched, {len(report.missing)} missing "
        f"({', '.join(report.missing[:4])}{', …' if len(report.missing) > 4 else ''}), "
        f"{len(report.ignored)} ignored",
        highlight=False,
    )
    console.print(f"wrote {out} ({preset} preset)", highlight=False)


@app.command("models")
def models_cmd(
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object on stdout."),
) -> None:
    """The shipped pretrained models: use a name wherever a checkpoint path goes."""
    from vsvio.model.zoo import shipped_models

    models = shipped_models()
    if as_json:
        typer.echo(json.dumps({n: {"kind": m.kind, **m.info} for n, m in models.items()}, indent=2))
        return
    if not models:
        console.print("this install ships no pretrained models", highlight=False)
        return
    # One shared "trained on" goes under the table, so that the table fits 80 columns.
    trained_on = {str(m.info.get("trained_on", "")) for m in models.values()}
    shared = len(trained_on) == 1
    columns = ["name", "preset, image", "selection", "usage %", "t_rel %"]
    table = Table(title="shipped models", caption="t_rel: the reference test drives (see notes)")
    for column in columns if shared else [*columns, "trained on"]:
        table.add_column(column, justify="right" if column.endswith("%") else "left",
                         no_wrap=column != "trained on")  # fmt: skip
    for name, model in models.items():
        info = model.info
        size = info.get("image_size")
        preset = str(info.get("preset", ""))
        row = [
            name,
            f"{preset} {size[0]}x{size[1]}" if size else preset,
            str(info.get("selection") or f"({model.kind})"),
            _number(info.get("usage")),
            _number(info.get("t_rel")),
        ]
        table.add_row(*row if shared else [*row, str(info.get("trained_on", ""))])
    console.print(table)
    if shared and trained_on != {""}:
        console.print(f"all trained on {trained_on.pop()}", highlight=False)
    notes = {m.info.get("notes") for m in models.values()} - {None, ""}
    for note in sorted(notes):
        console.print(note, highlight=False)


def _number(value) -> str:
    return "" if value is None else f"{float(value):.1f}"
