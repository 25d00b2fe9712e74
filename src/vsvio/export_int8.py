"""An int8 visual encoder: static quantisation of ``visual_encoder.onnx``, calibrated on real
frame pairs.

Only the encoder graph is quantised (onnxruntime's ``quantize_static``): its convolutions and
its linear head, with per-channel int8 weights and uint8 activations whose ranges come from
calibration pairs (MinMax). The policy, the inertial encoder, the LSTM and the regressor stay
fp32: they are small, and the decision to run vision must not move.

The calibration pairs are read from a dataset in the KITTI layout (``ROOT[:SEQ,SEQ]``) and
preprocessed exactly as the engine does (``resize_uint8`` of each frame, the normalisation
inside the graph), spread evenly over the drives. Choose drives the model will not be tested
on.

The graph is rewritten into onnxruntime's quantised operators (``QLinearConv``, the
``QOperator`` format) rather than Quantize/Dequantize pairs around fp32 ones (``QDQ``): on the
AVX2 EPYC the two ran the paper encoder at the same speed (1759 against 1761 ms interleaved
on one thread of a heavily shared machine, ``bench/int8/encoder_paper.json``), and
QOperator is what the session runs without a fusion pass.

A quantised encoder is cached beside the fp32 export (:func:`vsvio.export.cached_graphs`),
keyed by the model's digest and a hash of the calibration pairs themselves, so the same model
calibrated on other frames gets another entry, and ``--dtype int8`` without
``--calibration`` finds the one that ``vsvio export --int8`` made.
"""

from __future__ import annotations

import hashlib
import json
import logging
import tempfile
import time
from collections import Counter
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from vsvio.export import (
    INT8_ENCODER_FILE,
    ExportError,
    cache_root,
    cached_graphs,
    model_digest,
    require_onnx,
)

logger = logging.getLogger(__name__)

#: Calibration pairs taken from the calibration drives, evenly spread.
CALIBRATION_PAIRS = 100
#: How the graph is quantised (see the module docstring).
QUANT_FORMAT = "QOperator"
CALIBRATION_METHOD = "MinMax"


def parse_calibration(spec: str) -> tuple[Path, list[str] | None]:
    """``ROOT[:SEQ,SEQ]`` → ``(root, sequences or None for all)``.

    Raises:
        ExportError: an empty spec or a root that is not a folder.
    """
    root, _, seqs = str(spec).partition(":")
    names = [s.strip() for s in seqs.split(",") if s.strip()] or None
    if not root:
        raise ExportError(f"--calibration {spec!r}: give ROOT or ROOT:SEQ,SEQ")
    if not Path(root).is_dir():
        raise ExportError(f"--calibration {root}: not a folder (a dataset in the KITTI layout)")
    return Path(root), names


def calibration_pairs(
    spec: str, image_size: tuple[int, int], count: int = CALIBRATION_PAIRS
) -> tuple[list[tuple[np.ndarray, np.ndarray]], dict]:
    """Frame pairs for calibration, as the engine sees them, and what they were.

    Returns:
        ``count`` (or fewer, on short drives) pairs of ``(1, 3, h, w)`` uint8 frames
        ``(previous, current)``, and ``{"root", "sequences", "pairs", "gaps"}`` (each gap
        ``SEQ:k``, the pair of frames ``k-1`` and ``k``).

    Raises:
        ExportError: unreadable data, or drives without images.
    """
    from vsvio.data.preprocess import resize_uint8
    from vsvio.data.registry import build_dataset
    from vsvio.errors import VSVIOError

    root, names = parse_calibration(spec)
    try:
        data = build_dataset("kitti", root, names)
    except VSVIOError as exc:
        raise ExportError(f"--calibration {spec}: {exc}") from None
    gaps = [(s, k) for s in data.sequences.values() if s.has_images for k in range(1, len(s))]
    if not gaps:
        raise ExportError(f"--calibration {spec}: no drive with images")
    picks = np.linspace(0, len(gaps) - 1, min(count, len(gaps))).round().astype(int)
    pairs = []
    for i in picks:
        seq, k = gaps[i]
        frames = [resize_uint8(seq.load_image(j), image_size).numpy()[None] for j in (k - 1, k)]
        pairs.append((frames[0], frames[1]))
    info = {
        "root": str(root.resolve()),
        "sequences": sorted({gaps[i][0].name for i in picks}),
        "pairs": len(pairs),
        "gaps": [f"{gaps[i][0].name}:{gaps[i][1]}" for i in picks],  # SEQ:k = frames k-1, k
    }
    return pairs, info


@contextmanager
def _quiet_quantiser():
    """The quantiser warns on the root logger about every input it leaves alone (the uint8
    frames) and prints their whole type: nothing about the model."""
    root = logging.getLogger()
    level = root.level
    root.setLevel(logging.ERROR)
    try:
        yield
    finally:
        root.setLevel(level)


def quantise_encoder(
    encoder: bytes, pairs: list[tuple[np.ndarray, np.ndarray]], quant_format: str = QUANT_FORMAT
) -> tuple[bytes, dict]:
    """Statically quantise a serialised fp32 encoder graph.

    Args:
        encoder: ``visual_encoder.onnx`` bytes.
        pairs: calibration pairs (:func:`calibration_pairs`).
        quant_format: ``QOperator`` or ``QDQ``.

    Returns:
        The int8 graph's bytes and ``{"format", "weights", "activations", "method",
        "quantised_ops", "fp32_ops"}`` (node counts by type).
    """
    require_onnx()
    import onnx
    from onnxruntime.quantization import (
        CalibrationDataReader,
        CalibrationMethod,
        QuantFormat,
        QuantType,
        quantize_static,
    )
    from onnxruntime.quantization.shape_inference import quant_pre_process

    class Reader(CalibrationDataReader):
        def __init__(self) -> None:
            self.feeds = iter({"previous": p, "current": c} for p, c in pairs)

        def get_next(self):
            return next(self.feeds, None)

    with tempfile.TemporaryDirectory() as tmp, _quiet_quantiser():
        raw, pre, out = (Path(tmp) / name for name in ("fp32.onnx", "pre.onnx", "int8.onnx"))
        raw.write_bytes(encoder)
        # Shape inference and onnxruntime's graph fusions first: BatchNorm folds into the
        # convolutions, so that each quantised conv is followed by no fp32 op.
        quant_pre_process(str(raw), str(pre))
        quantize_static(
            str(pre), str(out), Reader(), quant_format=getattr(QuantFormat, quant_format),
            activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8, per_channel=True,
            calibrate_method=getattr(CalibrationMethod, CALIBRATION_METHOD),
        )  # fmt: skip
        data = out.read_bytes()
    ops = Counter(node.op_type for node in onnx.load_from_string(data).graph.node)
    quantised = {op: n for op, n in sorted(ops.items()) if _is_int8(op)}
    info = {
        "graph": "encoder",
        "format": quant_format,
        "weights": "int8 per channel",
        "activations": "uint8 per tensor",
        "method": CALIBRATION_METHOD,
        "quantised_ops": quantised,
        "fp32_ops": {op: n for op, n in sorted(ops.items()) if op not in quantised},
        "fp32_graphs": ["step", "policy"],
    }
    return data, info


def _is_int8(op: str) -> bool:
    return op.startswith(("QLinear", "QGemm", "ConvInteger", "MatMulInteger")) or op in (
        "QuantizeLinear", "DequantizeLinear", "DynamicQuantizeLinear",
    )  # fmt: skip


def _int8_root(model) -> Path:
    return cache_root() / "onnx" / model_digest(model) / "int8"


def int8_encoder(model, calibration: str | None = None) -> tuple[bytes, dict]:
    """The int8 encoder of ``model``: calibrated on ``calibration`` (cached), or, without
    one, the newest cached by an earlier ``vsvio export --int8`` of the same model.

    Returns:
        The graph's bytes and its record (:func:`quantise_encoder` info plus
        ``"calibration"``).

    Raises:
        ExportError: no calibration and no earlier int8 export of this model, or bad data.
    """
    from vsvio.atomic import atomic_directory

    root = _int8_root(model)
    if calibration is None:
        found = sorted(root.glob(f"*/{INT8_ENCODER_FILE}"), key=lambda p: p.stat().st_mtime)
        if not found:
            raise ExportError(
                "--dtype int8: this model has no int8 export; run vsvio export --int8 "
                "--calibration ROOT[:SEQS] on its checkpoint first, or pass --calibration"
            )
        folder = found[-1].parent
        record = json.loads((folder / "int8.json").read_text())
        logger.info("int8 encoder calibrated on %s", record["calibration"])
        return found[-1].read_bytes(), record
    pairs, calib = calibration_pairs(calibration, tuple(model.config.image_size))
    digest = hashlib.sha256(f"{QUANT_FORMAT} {CALIBRATION_METHOD}".encode())
    for previous, current in pairs:
        digest.update(previous.tobytes())
        digest.update(current.tobytes())
    folder = root / digest.hexdigest()[:16]
    if (folder / INT8_ENCODER_FILE).is_file() and (folder / "int8.json").is_file():
        (folder / INT8_ENCODER_FILE).touch()  # the newest: what a plain --dtype int8 takes
        return (folder / INT8_ENCODER_FILE).read_bytes(), json.loads(
            (folder / "int8.json").read_text()
        )
    tick = time.perf_counter()
    data, record = quantise_encoder(cached_graphs(model)["encoder"], pairs)
    record["calibration"] = calib
    logger.info("quantised the encoder in %.1f s", time.perf_counter() - tick)
    try:
        with atomic_directory(folder, overwrite=True) as tmp:
            (tmp / INT8_ENCODER_FILE).write_bytes(data)
            (tmp / "int8.json").write_text(json.dumps(record, indent=2) + "\n")
    except OSError as exc:
        logger.info("could not cache the int8 encoder in %s: %s", folder, exc)
    return data, record
