"""ONNX export: the visual encoder as its own graph, so a runtime can skip it.

``vsvio export`` writes, into one folder:

=======================  ================================================================
file                     graph (batch 1, fp32 unless stated)
=======================  ================================================================
``visual_encoder.onnx``  ``previous``, ``current`` ``(1, 3, h, w)`` uint8 frames →
                         ``feature (1, v_dim)`` (normalised inside, as in training)
``step.onnx``            ``imu (1, 11, 6)``, ``feature (1, v_dim)`` (zeros for a skipped
                         frame), ``h``, ``c`` ``(layers, 1, hidden)`` → ``pose (1, 6)``,
                         ``p_visual (1,)`` (the policy's probability for this gap), ``h_out``,
                         ``c_out``
``policy.onnx``          ``imu``, ``h`` → ``logits (1, 2)``: the decision *before* the
                         encoder, for learned selections (fixed schedules need only the
                         two graphs above)
(correction)             under ``model.policy_correction`` both graphs above also take
                         ``correction (1, 6)``, the last visual gap's pose with vision minus
                         without (the runtime gets it from a second ``step.onnx`` run with
                         zeros at each visual gap)
``vsvio_onnx.json``      what the folder is (``"format": "vsvio-onnx"``): the model config,
                         the preset, the checkpoint's ``meta`` (its sensor setup), the
                         opset and the graphs' I/O names
``visual_encoder_int8``  with ``--int8``: the encoder statically quantised
``.onnx``                (:mod:`vsvio.export_int8`); the manifest's ``int8`` says what was
                         quantised and on which calibration frames
=======================  ================================================================

Such a folder goes wherever a checkpoint does when the onnx engine runs it
(:func:`vsvio.engine.source.load_source`): :func:`load_export` opens it as an
:class:`ExportedModel`.

The policy needs only the IMU and the previous state, but the step graph needs the visual
feature, so a runtime that must decide before running the encoder cannot get the
probability from ``step.onnx`` without running it twice (onnxruntime computes every output
of a graph). The small ``policy.onnx`` saves that.

The graphs come from ``torch.onnx.export`` (the torch.export-based exporter, which needs
``onnxscript``). The example inputs are distinct tensors on purpose: the exporter treats
one tensor passed twice as one input.
"""

from __future__ import annotations

import io
import json
import logging
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import torch
from torch import nn

from vsvio.conventions import IMU_WINDOW
from vsvio.data.preprocess import normalize
from vsvio.errors import VSVIOError
from vsvio.model.config import ModelConfig
from vsvio.model.policy import vision_probability
from vsvio.model.vio import CORRECTION_DIM, VIO
from vsvio.model.zoo import EXPORT_MANIFEST

logger = logging.getLogger(__name__)

ENCODER_FILE, STEP_FILE, POLICY_FILE = "visual_encoder.onnx", "step.onnx", "policy.onnx"
MANIFEST_FILE = EXPORT_MANIFEST
INT8_ENCODER_FILE = "visual_encoder_int8.onnx"  # with --int8 (vsvio.export_int8)
OPSET = 18
_INSTALL_HINT = 'pip install -e ".[export]" from a clone (onnx, onnxruntime, onnxscript)'


class ExportError(VSVIOError):
    """ONNX export or an ONNX runtime cannot run: a missing package or a bad folder."""


def require_onnx(runtime_only: bool = False) -> None:
    """Raise :class:`ExportError` naming what to install when the ONNX packages are missing."""
    names = ("onnxruntime",) if runtime_only else ("onnx", "onnxruntime", "onnxscript")
    missing = []
    for name in names:
        try:
            __import__(name)
        except ImportError:
            missing.append(name)
    if missing:
        raise ExportError(f"{', '.join(missing)} not installed; run: {_INSTALL_HINT}")


class EncoderGraph(nn.Module):
    """``previous``, ``current`` uint8 ``(B, 3, h, w)`` → ``feature (B, v_dim)``."""

    def __init__(self, model: VIO) -> None:
        super().__init__()
        self.model = model

    def forward(self, previous: torch.Tensor, current: torch.Tensor) -> torch.Tensor:
        return self.model.encode(normalize(previous), normalize(current))


class StepGraph(nn.Module):
    """Everything but the encoder for one gap: the policy's probability and
    :meth:`VIO.update <vsvio.model.vio.VIO.update>`."""

    def __init__(self, model: VIO) -> None:
        super().__init__()
        self.model = model

    def forward(self, imu, feature, h, c, correction=None):
        windows = imu[:, None]  # (1, 1, 11, 6): one gap
        inertial = self.model.inertial_feature(windows)
        p_visual = vision_probability(self.model.policy_logits(inertial[:, 0], h, correction))
        pose, (h_out, c_out) = self.model.update(feature[:, None], inertial, windows, (h, c))
        return pose[:, 0], p_visual, h_out, c_out


class PolicyGraph(nn.Module):
    """``imu (B, 11, 6)``, ``h (layers, B, hidden)`` (and ``correction (B, 6)`` under
    ``policy_correction``) → policy ``logits (B, 2)``."""

    def __init__(self, model: VIO) -> None:
        super().__init__()
        self.model = model

    def forward(self, imu, h, correction=None):
        inertial = self.model.inertial_feature(imu[:, None])[:, 0]
        return self.model.policy_logits(inertial, h, correction)


def _example_inputs(model: VIO) -> dict[str, tuple[torch.Tensor, ...]]:
    cfg = model.config
    gen = torch.Generator().manual_seed(0)
    h, w = cfg.image_size
    frames = torch.randint(0, 256, (2, 1, 3, h, w), generator=gen, dtype=torch.uint8)
    imu = torch.randn(1, IMU_WINDOW, 6, generator=gen)
    state = torch.randn(2, cfg.lstm_layers, 1, cfg.lstm_hidden, generator=gen) * 0.1
    feature = torch.randn(1, cfg.v_dim, generator=gen) * 0.1
    extra = ()
    if cfg.policy_correction:
        extra = (torch.randn(1, CORRECTION_DIM, generator=gen) * 0.01,)
    return {
        "encoder": (frames[0], frames[1]),
        "step": (imu, feature, state[0], state[1], *extra),
        "policy": (imu.clone(), state[0].clone(), *(e.clone() for e in extra)),
    }


GRAPHS: dict[str, tuple[type[nn.Module], str, list[str], list[str]]] = {
    "encoder": (EncoderGraph, ENCODER_FILE, ["previous", "current"], ["feature"]),
    "step": (StepGraph, STEP_FILE, ["imu", "feature", "h", "c"],
             ["pose", "p_visual", "h_out", "c_out"]),
    "policy": (PolicyGraph, POLICY_FILE, ["imu", "h"], ["logits"]),
}  # fmt: skip
#: The graphs that take the last correction as a further input under ``policy_correction``.
CORRECTION_INPUT, CORRECTION_GRAPHS = "correction", ("step", "policy")


def graph_inputs(key: str, config: ModelConfig) -> list[str]:
    """The input names of graph ``key`` for a model of ``config``."""
    inputs = GRAPHS[key][2]
    if config.policy_correction and key in CORRECTION_GRAPHS:
        return [*inputs, CORRECTION_INPUT]
    return list(inputs)


def export_graphs(model: VIO) -> dict[str, bytes]:
    """The three graphs as serialised ONNX models, keyed ``encoder``, ``step``, ``policy``.

    Raises:
        ExportError: the ONNX packages are missing.
    """
    require_onnx()
    import copy

    # An eval-mode copy in fp32 on the CPU: export must not touch the caller's model.
    model = copy.deepcopy(model).to("cpu", torch.float32).eval()
    examples = _example_inputs(model)
    out = {}
    # The exporter logs one warning per torchvision op it cannot register when torchvision
    # is absent (vsvio never needs it): four lines a graph, none of them about our model.
    registration = logging.getLogger("torch.onnx._internal.exporter._registration")
    level = registration.level
    registration.setLevel(logging.ERROR)
    try:
        with torch.no_grad(), warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the exporter's own deprecation chatter
            for key, (graph_cls, _, _, outputs) in GRAPHS.items():
                inputs = graph_inputs(key, model.config)
                program = torch.onnx.export(
                    graph_cls(model), examples[key], input_names=inputs, output_names=outputs,
                    opset_version=OPSET, dynamo=True, verbose=False,
                )  # fmt: skip
                buffer = io.BytesIO()
                program.save(buffer)
                out[key] = buffer.getvalue()
    finally:
        registration.setLevel(level)
    return out


def cache_root() -> Path:
    """Where exports are cached: ``$VSVIO_CACHE`` or ``~/.cache/vsvio``."""
    return Path(os.environ.get("VSVIO_CACHE", Path.home() / ".cache" / "vsvio"))


def model_digest(model: VIO) -> str:
    """A hash of everything an export depends on: the weights and buffers, the config, the
    opset and the torch and vsvio versions."""
    import hashlib

    from vsvio import __version__

    digest = hashlib.sha256()
    digest.update(json.dumps(model.config.to_dict(), sort_keys=True).encode())
    digest.update(f"opset {OPSET} torch {torch.__version__} vsvio {__version__}".encode())
    for name, tensor in sorted(model.state_dict().items()):
        digest.update(name.encode())
        digest.update(tensor.detach().to("cpu", torch.float32).contiguous().numpy().tobytes())
    return digest.hexdigest()[:20]


def cached_graphs(model: VIO) -> dict[str, bytes]:
    """:func:`export_graphs`, kept under :func:`cache_root` by :func:`model_digest`: a model
    exported once opens in a second the next time (an export takes seconds to tens of
    seconds). A cache that cannot be written only costs the export."""
    from vsvio.atomic import atomic_directory

    folder = cache_root() / "onnx" / model_digest(model)
    files = {key: folder / name for key, (_, name, _, _) in GRAPHS.items()}
    if all(path.is_file() for path in files.values()):
        return {key: path.read_bytes() for key, path in files.items()}
    graphs = export_graphs(model)
    try:
        with atomic_directory(folder, overwrite=True) as tmp:
            for key, data in graphs.items():
                (tmp / files[key].name).write_bytes(data)
    except OSError as exc:
        logger.info("could not cache the ONNX export in %s: %s", folder, exc)
    return graphs


def manifest(model: VIO, meta: dict | None = None, source: str | None = None) -> dict:
    """What a runtime needs besides the graphs (sizes, the I/O names), and what vsvio needs
    to run the folder as it ran the checkpoint: its ``meta`` (the sensor setup the model was
    trained with, which ``run`` and ``evaluate`` check data against) and where it came from."""
    from vsvio import __version__

    return {
        "format": "vsvio-onnx",
        "version": 1,
        "vsvio": __version__,
        "source": source,
        "preset": model.preset,
        "meta": json.loads(json.dumps(meta or {}, default=str)),  # plain JSON, whatever it held
        "model_config": model.config.to_dict(),
        "opset": OPSET,
        "graphs": {
            key: {"file": f, "inputs": graph_inputs(key, model.config), "outputs": o}
            for key, (_, f, _, o) in GRAPHS.items()
        },  # fmt: skip
    }


def export_onnx(
    model: VIO,
    out_dir: str | os.PathLike,
    overwrite: bool = False,
    int8: tuple[bytes, dict] | None = None,
    meta: dict | None = None,
    source: str | None = None,
) -> dict[str, Path]:
    """Write the graphs and the manifest into the folder ``out_dir`` (all or nothing).

    Args:
        model: the model to export.
        out_dir: the folder to write.
        overwrite: replace an existing folder.
        meta: the checkpoint's ``meta``, kept in the manifest (its sensor setup).
        source: the checkpoint it came from, for the record.
        int8: an int8 encoder and its record (:func:`vsvio.export_int8.int8_encoder`),
            written beside the fp32 graphs.

    Returns:
        ``{"encoder": path, "step": path, "policy": path, "manifest": path}`` (and
        ``"encoder_int8"``).

    Raises:
        ExportError: ``out_dir`` exists (without ``overwrite``), or ONNX is not installed.
    """
    from vsvio.atomic import atomic_directory

    out_dir = Path(out_dir)
    if out_dir.exists() and not overwrite:
        raise ExportError(f"{out_dir} exists; choose a new folder or pass --force")
    graphs = cached_graphs(model)
    info = manifest(model, meta=meta, source=source)
    paths = {key: out_dir / GRAPHS[key][1] for key in GRAPHS}
    with atomic_directory(out_dir, overwrite=overwrite) as tmp:
        tmp = Path(tmp)
        for key, data in graphs.items():
            (tmp / GRAPHS[key][1]).write_bytes(data)
        if int8 is not None:
            (tmp / INT8_ENCODER_FILE).write_bytes(int8[0])
            info["int8"] = {"file": INT8_ENCODER_FILE, **int8[1]}
            paths["encoder_int8"] = out_dir / INT8_ENCODER_FILE
        (tmp / MANIFEST_FILE).write_text(json.dumps(info, indent=2) + "\n")
    paths["manifest"] = out_dir / MANIFEST_FILE
    return paths


def read_export(folder: str | os.PathLike) -> tuple[dict, dict[str, bytes]]:
    """The manifest and the graphs of a folder written by :func:`export_onnx`.

    Raises:
        ExportError: a missing file or a manifest that is not vsvio's.
    """
    folder = Path(folder)
    path = folder / MANIFEST_FILE
    if not path.is_file():
        raise ExportError(f"{folder}: no {MANIFEST_FILE}; write the folder with vsvio export")
    try:
        info = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ExportError(f"{path}: not a readable JSON manifest ({exc})") from None
    if info.get("format") != "vsvio-onnx":
        raise ExportError(f"{path}: not a vsvio ONNX manifest")
    graphs = {}
    for key, (_, name, _, _) in GRAPHS.items():
        file = folder / name
        if not file.is_file():
            raise ExportError(f"{folder}: {name} is missing")
        graphs[key] = file.read_bytes()
    return info, graphs


@dataclass(frozen=True)
class ExportedModel:
    """An export folder, opened: what stands in for a :class:`VIO` where the onnx engine runs
    (:func:`vsvio.engine.build_engine`) and the model's size is read (FLOPs, image size).

    Attributes:
        folder: the folder.
        config: the exported model's config.
        preset: the preset it was built from.
        meta: the checkpoint's ``meta`` (``{}`` for a folder exported before it was kept).
        graphs: the serialised ``encoder``, ``step`` and ``policy`` graphs.
        int8: the manifest's record of its int8 encoder (``vsvio export --int8``), or
            ``None``.
        int8_encoder: that encoder's graph, or ``None``.
    """

    folder: Path
    config: ModelConfig
    preset: str
    meta: dict = field(default_factory=dict)
    graphs: dict[str, bytes] = field(default_factory=dict, repr=False)
    int8: dict | None = None
    int8_encoder: bytes | None = field(default=None, repr=False)


def load_export(folder: str | os.PathLike) -> ExportedModel:
    """Open a folder written by :func:`export_onnx`.

    Raises:
        ExportError: see :func:`read_export`, or a model config it cannot build.
    """
    from vsvio.errors import ModelError

    info, graphs = read_export(folder)
    try:
        config = ModelConfig.from_dict(info["model_config"])
    except (KeyError, TypeError, ModelError) as exc:
        raise ExportError(f"{Path(folder) / MANIFEST_FILE}: bad model_config ({exc})") from None
    meta = info.get("meta") if isinstance(info.get("meta"), dict) else {}
    int8, int8_encoder = info.get("int8") if isinstance(info.get("int8"), dict) else None, None
    if int8 is not None:
        path = Path(folder) / str(int8.get("file", INT8_ENCODER_FILE))
        if not path.is_file():
            raise ExportError(f"{folder}: {path.name} is missing (the manifest names it)")
        int8_encoder = path.read_bytes()
    preset = str(info.get("preset", "custom"))
    return ExportedModel(Path(folder), config, preset, meta, graphs, int8, int8_encoder)
